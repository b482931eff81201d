"""Robust designs synthesised for an apparatus: multi-plant nonsmooth tuning of the LQG's gains (issue 19).

The design family is the observer-based controller of ``flexarm.control.design`` with its gains free:

    x̂_{k+1} = A x̂_k + B u_k + L (y_k − C x̂_k),     u_k = c_c xc_k                (design model A, B, C)

with xc = x̂ (or [x̂; u_{k−1}] for a rate-weighted design) and c_c = −K (or [−K_x, 1 − k_u]). The model, its
state basis and the delay chain stay those of the LQG the synthesis starts from; only K and L move. This
fixed-order structure is kept (rather than a free (A_c, B_c, C_c)) because the estimate keeps its physical
meaning: ``LQGController`` runs it unchanged, the bank's bumpless hand-over maps it between designs
(``DesignModel.physical``), the torque really applied still enters the estimator under saturation, and the
slew reference x_ref is still a state of the model.

The tuning is HIFOO/HANSO style (Burke, Henrion, Lewis, Overton, IFAC 2006; Lewis & Overton, Math. Prog.
2013): BFGS with a weak-Wolfe line search (``bfgs_weak_wolfe``) on a nonsmooth exact penalty

    F(θ) = f(θ) + μ max(0, max_j g_j(θ))

over a finite set of plants (the set's friction-free corners, the design point, and the worst plants found
so far), with analytic gradients: a simple eigenvalue λ of a closed-loop matrix A(θ) moves by
dλ = wᴴ dA v / (wᴴ v) (v, w its right and left eigenvectors), and every matrix here is affine in (c_c, L).

- f: for a bank design, Re s of the slowest pole that carries the swing on the design point (``PENDULAR_SHARE``,
  ``swing_decay_rate``: under a bank design the pendulum hybridises with the pad servo, so not the branch
  alone); for the nominal, the largest Re s of the loop (every pole's decay).
- g_j: every pole but the branch at σ ≤ −σ_req on every plant; the branch at σ ≤ −``branch_sigma``; the
  controller itself stable (|z| ≤ ``controller_radius``); the regulator stable under any saturation gain in
  [0.1, 1] (``saturation_radius`` ≤ ``saturation_limit``); the disk margin at the plant input no lower than
  ``min_disk_margin`` and the noise-driven rms torque no higher than ``max_noise_torque_n_m`` (both on the
  design point; default: the nominal's LQG start's own, and for a bank design the worst of the 'robust' LQG
  bank, ``bank_bounds``).

After each tuning round, a worst-case search over the continuous set (``worst_case_search``: L-BFGS-B in the
box of relative errors and friction, at each latency, started from the worst corners) looks for a plant that
violates the constraints; it joins the tuning set and the design is tuned again. A design is accepted only
when ``robustness`` passes it on the whole set (its corners, friction corners and random draws) and the
worst-case search finds no violating plant. If the tuned gains fail and the start passes, the largest step
from the start towards them that passes is taken (bisection), or else the start; otherwise ``synthesize``
raises ``SynthesisError`` with what failed and, where the cause is structural (a beam mode near the Nyquist
frequency, a torque limit), the key and the value that would work.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable, Sequence

import numpy as np

from .._threads import single_blas_thread
from ..errors import ParameterError
from ..params import Apparatus, Payload
from .arms import PLAUSIBLE_RANGES, first_pinned_mode_hz, plausible_arms
from .bfgs import BFGSResult, bfgs_weak_wolfe
from .design import LQGDesign, nominal_design, pendulum_design
from .gainfamily import PENDULAR_SHARE as PENDULAR_SHARE
from .gainfamily import _Family, design_from_gains, swing_decay_rate
from .penalty import BOUND_MARGIN as BOUND_MARGIN
from .penalty import _Problem
from .plantcheck import controller_statespace
from .robustness import RobustnessReport, disk_margins_at_input, noise_torque_rms, robustness
from .synthsettings import SynthesisError, SynthesisResult, SynthesisSettings
from .uncertainty import UncertaintySet, _point_text
from .worstcase import _tuning_points, structural_limits, worst_case_search

__all__ = [
    "PLAUSIBLE_RANGES",
    "BFGSResult",
    "SynthesisError",
    "SynthesisResult",
    "SynthesisSettings",
    "bank_bounds",
    "bfgs_weak_wolfe",
    "design_from_gains",
    "first_pinned_mode_hz",
    "plausible_arms",
    "structural_limits",
    "swing_decay_rate",
    "synthesize",
    "synthesize_bank",
    "worst_case_search",
]



@single_blas_thread
def synthesize(apparatus: Apparatus, uncertainty: UncertaintySet | None = None, *,
               payload_hz: float | Sequence[float] | None = None, settings: SynthesisSettings | None = None,
               start: LQGDesign | None = None, n_modes: int = 6,
               progress: Callable[[str], None] | None = None) -> SynthesisResult | tuple[SynthesisResult, ...]:
    """Verified robust designs for ``apparatus``: the LQG family, tuned over the uncertainty set.

    Parameters
    ----------
    apparatus : Apparatus
    uncertainty : UncertaintySet, optional
        The set the designs must hold on (default ``UncertaintySet()``: ±20 % on EI, pad, hub, bob; friction;
        latency 1–2 frames).
    payload_hz : float, sequence of float or None
        None: the nominal (rigid-payload) design. A floating frequency (Hz): the bank design for that
        pendulum. A sequence: one bank design per frequency (a tuple of results).
    settings : SynthesisSettings, optional
    start : LQGDesign, optional
        The design to start from (default: ``nominal_design`` / ``pendulum_design`` with the 'robust'
        recipe).
    n_modes : int, default 6
        Flexible beam modes of the truth plants.
    progress : callable str -> None, optional
        Called with one line per tuning round.

    Returns
    -------
    SynthesisResult (a tuple of them for a sequence of frequencies)

    Raises
    ------
    SynthesisError
        No design passes: the message has ``robustness``'s failures of the best design found and the
        structural limits found (``structural_limits``), naming the key and what would work.
    """
    if not isinstance(apparatus, Apparatus):
        raise ParameterError(f"apparatus must be an Apparatus, got {type(apparatus).__name__}")
    if payload_hz is not None and not np.isscalar(payload_hz):
        return tuple(synthesize(apparatus, uncertainty, payload_hz=float(f), settings=settings, n_modes=n_modes,
                                progress=progress) for f in payload_hz)
    st = SynthesisSettings() if settings is None else settings
    unc = UncertaintySet() if uncertainty is None else uncertainty
    t0 = time.perf_counter()
    say = progress or (lambda _line: None)
    if payload_hz is None:
        payload = Payload.rigid()
        check_payloads = (payload, *(Payload.pendulum(f) for f in (1.2, 1.5, 1.85, 2.2, 2.5)))
        name = "nominal"
        base = _start_or_refuse(lambda: nominal_design(apparatus), name) if start is None else start
    else:
        f = float(payload_hz)
        if not (math.isfinite(f) and f > 0):
            raise ParameterError(f"payload_hz must be a positive frequency (Hz), got {payload_hz!r}")
        apparatus.pendulum_length_for(f)
        payload = Payload.pendulum(f)
        check_payloads = (payload,)
        name = f"pendulum {f:.2f} Hz"
        base = _start_or_refuse(lambda: pendulum_design(apparatus, f), name) if start is None else start
    if abs(base.model.dt - apparatus.timing.dt) > 1e-12:
        raise ParameterError(f"start's sample period {base.model.dt!r} s differs from the apparatus's "
                             f"{apparatus.timing.dt!r} s")
    start_report = robustness(base, apparatus, check_payloads, uncertainty=unc, sigma_min=st.sigma_min,
                              n_modes=n_modes)
    if payload_hz is None:
        dm0 = disk_margins_at_input(base, apparatus, payload, n_modes=n_modes)[0]
        rms0 = noise_torque_rms(base, apparatus, payload, n_modes=n_modes)
    else:
        dm0, rms0 = bank_bounds(apparatus, n_modes=n_modes)
    dm_min = st.min_disk_margin if st.min_disk_margin is not None else dm0
    rms_max = st.max_noise_torque_n_m if st.max_noise_torque_n_m is not None else rms0
    if not (math.isfinite(dm_min) and dm_min > 0 and math.isfinite(rms_max)):
        dm_min, rms_max = (dm_min if math.isfinite(dm_min) and dm_min > 0 else 0.3,
                           rms_max if math.isfinite(rms_max) else 1.0)
    obj0 = swing_decay_rate(base, apparatus, payload, n_modes)
    if payload_hz is None and start_report.passed and _accept_start(start_report, dm_min, rms_max):
        # the nominal's job is to hold on the set; its swing damping is the bank's reference, not an objective
        slack, worst_pt = worst_case_search(base, apparatus, payload, unc, settings=st,
                                            n_starts=st.worst_case_starts, n_modes=n_modes)
        if slack > 0:
            line = f"{name}: the LQG start passes the set (worst-case slack {slack:+.3f}/s); kept untuned"
            say(line)
            return SynthesisResult(design=base, start=base, payload=payload, report=start_report,
                                   start_report=start_report, objective=obj0, start_objective=obj0, worst_case=(),
                                   worst_case_margin=float(slack), seconds=time.perf_counter() - t0, log=(line,))
    family = _Family(base)
    points = _tuning_points(apparatus, unc)
    found: list[dict] = []
    theta = np.zeros(family.p0.size)
    log = []
    label = f"{name} (synthesised)"
    best_design, slack = base, -math.inf

    def failures_of(design: LQGDesign) -> tuple[RobustnessReport, list[str]]:
        rep = robustness(design, apparatus, check_payloads, uncertainty=unc, sigma_min=st.sigma_min,
                         n_modes=n_modes)
        out = list(rep.failures)
        if rep.passed:
            if rep.disk_margin < dm_min * (1 - 1e-6):
                out.append(f"disk margin {rep.disk_margin:.3f} below the bound {dm_min:.3f}")
            if rep.torque_rms_n_m > rms_max * (1 + 1e-6):
                out.append(f"noise torque {rep.torque_rms_n_m:.4g} N·m above the bound {rms_max:.4g} N·m")
            if np.max(np.abs(np.linalg.eigvals(controller_statespace(design)[0]))) >= 1.0:
                out.append("the controller itself is unstable")
        return rep, out

    for attempt in range(2):
        for rnd in range(st.worst_case_rounds + 1):
            problem = _Problem(family, apparatus, payload, points + found, st, dm_min, rms_max, n_modes,
                               extra_payloads=check_payloads[1:])
            res = bfgs_weak_wolfe(problem.evaluate, theta, max_iter=st.max_iter)
            x = res.x
            _, obj, cons = problem.evaluate(x, detail=True)
            viol = max(c[0] for c in cons)
            design = family.design(x, label)
            slack, worst_pt = worst_case_search(design, apparatus, payload, unc, settings=st,
                                                n_starts=st.worst_case_starts, n_modes=n_modes)
            line = (f"{name}: round {rnd + 1}: F {res.f:+.4f}, branch/loop decay {-obj:.3f}/s "
                    f"(start {obj0:.3f}), worst violation {viol:+.4f} on {len(problem.plants)} plants "
                    f"({res.n_iter} iterations, {res.n_eval} evaluations; {res.message}); "
                    f"worst-case slack {slack:+.3f}/s at {_point_text(worst_pt)}")
            log.append(line)
            say(line)
            theta = x
            if viol <= 1e-3 and slack > 0:  # 1e-3/s of the tuning margin; the acceptance is robustness() below
                best_design = design
                break
            best_design = design
            if slack > 0:  # no new plant: another round would solve the same problem again
                break
            found.append(worst_pt)

        report, failures = failures_of(best_design)
        # plants of the whole set that the tuned design fails join the tuning set once (the worst-case search
        # is local: at 2.3 Hz with a 0.3 N·m noise bound it missed a draw where a 19 Hz beam mode decays at
        # 0.975/s)
        bad = sorted((c for c in report.checks if c.spectral_radius >= 1.0 or c.least_sigma > -st.sigma_min),
                     key=lambda c: c.least_sigma, reverse=True)[:4]
        if attempt > 0 or not bad:
            break
        for c in bad:
            if c.point not in found:
                found.append(c.point)
        log.append(f"{name}: the tuned design fails {len(bad)} plant(s) of the set (e.g. "
                   f"{_point_text(bad[0].point)}); they join the tuning set")
        say(log[-1])
    if not failures and slack <= 0:
        failures.append(f"the worst-case search found a failing plant inside the set (slack {slack:+.3f}/s)")
    if failures and start_report.passed and _accept_start(start_report, dm_min, rms_max):
        # the tuned gains fail: back along the segment from the verified start to them, to the largest step
        # that passes (1.4 Hz on R1: the tuning stalled at a saturation radius of 1.0004; 3.59/s against 1.21/s)
        lo, hi = 0.0, 1.0
        for _ in range(st.backtrack_halvings):
            mid = 0.5 * (lo + hi)
            if not failures_of(family.design(mid * theta, label))[1]:
                lo = mid
            else:
                hi = mid
        if lo > 0:
            cand = family.design(lo * theta, label)
            slack_b = worst_case_search(cand, apparatus, payload, unc, settings=st, n_starts=st.worst_case_starts,
                                        n_modes=n_modes)[0]
            if slack_b > 0:
                log.append(f"{name}: the tuned design failed ({'; '.join(failures)}); {lo:.4f} of its step from "
                           f"the start passes (worst-case slack {slack_b:+.3f}/s) and is kept")
                say(log[-1])
                best_design, slack = cand, slack_b
                report, failures = failures_of(cand)
    if failures and start_report.passed and _accept_start(start_report, dm_min, rms_max):
        # the tuned gains failed the whole set: the start is the verified design
        log.append(f"{name}: the tuned design failed ({'; '.join(failures)}); the start passes and is kept")
        say(log[-1])
        best_design, report, failures = base, start_report, []
        slack = worst_case_search(base, apparatus, payload, unc, settings=st, n_starts=st.worst_case_starts,
                                  n_modes=n_modes)[0]
        if slack <= 0:
            failures.append(f"the worst-case search found a failing plant inside the set (slack {slack:+.3f}/s)")
    if failures:
        why = structural_limits(apparatus, unc)
        raise SynthesisError(f"no {name} design passes the uncertainty set: " + "; ".join(failures)
                             + ("; " + "; ".join(why) if why else ""))
    return SynthesisResult(design=best_design, start=base, payload=payload, report=report, start_report=start_report,
                           objective=swing_decay_rate(best_design, apparatus, payload, n_modes), start_objective=obj0,
                           worst_case=tuple(found), worst_case_margin=float(slack),
                           seconds=time.perf_counter() - t0, log=tuple(log))


@functools.lru_cache(maxsize=64)
def _bank_bounds(apparatus: Apparatus, freqs: tuple[float, ...], n_modes: int) -> tuple[float, float]:
    dms, rmss = [], []
    for f in freqs:
        try:
            d = pendulum_design(apparatus, f)
        except (ValueError, np.linalg.LinAlgError):  # a Riccati solution that fails: no design to bound by
            continue
        p = Payload.pendulum(f)
        dms.append(disk_margins_at_input(d, apparatus, p, n_modes=n_modes)[0])
        rmss.append(noise_torque_rms(d, apparatus, p, n_modes=n_modes))
    if not dms:
        raise SynthesisError(f"the 'robust' LQG bank cannot be designed for this apparatus at any of "
                             f"{', '.join(f'{f:g}' for f in freqs)} Hz (the Riccati solutions fail)")
    return float(min(dms)), float(max(rmss))


@single_blas_thread
def bank_bounds(apparatus: Apparatus, frequencies_hz: Sequence[float] | None = None, *,
                n_modes: int = 6) -> tuple[float, float]:
    """(least disk margin, largest noise-driven rms torque N·m) of the 'robust' LQG bank (``pendulum_design``)
    over ``frequencies_hz`` (default ``DEFAULT_GRID_HZ``): the bounds a synthesised bank design must meet by
    default. R1: 0.347 (at 1.3 Hz) and 0.140 N·m (at 2.3 Hz). A frequency whose LQG cannot be designed (its
    Riccati solution fails) is left out; ``SynthesisError`` if every one fails."""
    from .bank import DEFAULT_GRID_HZ

    freqs = tuple(float(f) for f in (DEFAULT_GRID_HZ if frequencies_hz is None else frequencies_hz))
    if not freqs or any(not (math.isfinite(f) and f > 0) for f in freqs):
        raise ParameterError(f"frequencies_hz must be positive frequencies (Hz), got {frequencies_hz!r}")
    return _bank_bounds(apparatus, freqs, int(n_modes))


def _start_or_refuse(make: Callable[[], LQGDesign], name: str) -> LQGDesign:
    """The 'robust' LQG start, or ``SynthesisError`` when its Riccati solutions fail for this apparatus."""
    try:
        return make()
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise SynthesisError(f"the {name} LQG start (the 'robust' recipe) cannot be designed for this apparatus: "
                             f"its Riccati solution failed ({str(exc).splitlines()[0][:120]})") from None


def _accept_start(report: RobustnessReport, dm_min: float, rms_max: float) -> bool:
    return report.disk_margin >= dm_min * (1 - 1e-6) and report.torque_rms_n_m <= rms_max * (1 + 1e-6)



def _knot(args):
    apparatus, uncertainty, f, settings, n_modes = args
    try:
        return f, synthesize(apparatus, uncertainty, payload_hz=f, settings=settings, n_modes=n_modes), None
    except SynthesisError as exc:
        return f, None, str(exc)


def synthesize_bank(apparatus: Apparatus, uncertainty: UncertaintySet | None = None,
                    frequencies_hz: Sequence[float] | None = None, *, settings: SynthesisSettings | None = None,
                    n_modes: int = 6, jobs: int = 1,
                    progress: Callable[[int, int, str], None] | None = None) -> tuple[SynthesisResult, ...]:
    """``synthesize`` at every knot of a bank, in ``jobs`` processes; results in increasing frequency.

    Parameters
    ----------
    frequencies_hz : sequence of float, optional
        The knots (default ``flexarm.control.bank.DEFAULT_GRID_HZ``, 1.2–2.5 Hz every 0.1 Hz).
    jobs : int, default 1
        Worker processes (each with one BLAS thread).
    progress : callable (done, total, line), optional
        Called as each knot finishes.

    Raises
    ------
    SynthesisError
        Some knot has no design that passes: every such knot's reason, one per line.
    """
    from .bank import DEFAULT_GRID_HZ

    freqs = [float(f) for f in (DEFAULT_GRID_HZ if frequencies_hz is None else frequencies_hz)]
    if not freqs or any(not (math.isfinite(f) and f > 0) for f in freqs):
        raise ParameterError(f"frequencies_hz must be positive frequencies (Hz), got {frequencies_hz!r}")
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ParameterError(f"jobs must be a positive integer, got {jobs!r}")
    for f in freqs:
        apparatus.pendulum_length_for(f)
    tasks = [(apparatus, uncertainty, f, settings, n_modes) for f in freqs]
    done: dict[float, SynthesisResult] = {}
    errors: dict[float, str] = {}

    def collect(item):
        f, res, err = item
        if res is not None:
            done[f] = res
            line = f"{f:g} Hz: decay {res.start_objective:.2f} -> {res.objective:.2f}/s in {res.seconds:.0f} s"
        else:
            errors[f] = err
            line = f"{f:g} Hz: refused"
        if progress is not None:
            progress(len(done) + len(errors), len(freqs), line)

    if jobs == 1:
        for t in tasks:
            collect(_knot(t))
    else:
        import concurrent.futures
        import multiprocessing

        ctx = multiprocessing.get_context("spawn")
        with concurrent.futures.ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as pool:
            for item in pool.map(_knot, tasks):
                collect(item)
    if errors:
        raise SynthesisError("\n".join(errors[f] for f in sorted(errors)))
    return tuple(done[f] for f in sorted(done))
