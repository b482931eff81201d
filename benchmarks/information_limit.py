"""The information limit of payload identification on R1's disturbance test, beside the regulator's delays.

Set-up (issue 13, "Information"): the disturbance test's second impulse (0.5 N·s half-sine over 10 ms at
the pad, at t = 8 s, the pendulum at rest), the nominal LQG in the loop (or any design: ``--design``),
sensor noise the encoder quantum/√12, 0.5 mm and 5 mrad, vision one frame late. The expected response
is the noise-free linear closed loop (the real ``LQGController`` with its torque limit, on the discrete
linear arm of ``flexarm.plant.arm_model.ArmModel``), from rest at the excitation.

For each floating frequency f, T₃% is the time after the excitation from which the Cramér–Rao bound
allows 3 % at 3σ on f (σ_f / f ≤ 1 %), with the data from the excitation (or the gate) to T:

(a) model-free: the decay after the gate as a sum of the closed loop's damped modes in white noise,
    y_k = Σ_i 2 Re(r_i z_i^k) (+ real modes), with every pole z_i = exp((σ_i + jω_i) T_s) and every
    residue r_i ∈ C³ unknown; the modes modelled are those whose energy over the first 6 s after the gate
    exceeds ``--mode-energy`` (Σ_k |y_i,k / σ|², default 1: above the noise). The payload pole's ω
    gives f through the locus slope df/df_d (the lookup a model-free identifier uses). The gate opens
    ``--gate-s`` after the impulse (0.35 s, as in ``accuracy_floor.py``), or 0.15 s after the last
    saturated sample if later.
(b) model-based: the known arm and controller; the likelihood of y conditioned on the applied torque
    (open loop, eq. (1) of ``flexarm.adapt.estimator``); unknown: f, the impulse's size J and timing τ,
    the pendulum's state (φ, φ̇) at the excitation, with ``--extras`` also the EI, pad mass and hub
    inertia errors; data from the excitation.
(b') the estimator's own model: f and the whole state at the first sample after the excitation (what
    ``PayloadEstimator`` eliminates), also with the extras: the bound that ``PayloadEstimator`` can attain.

Beside them: the self-tuning regulator's swap delay on the same test (``--seeds`` seeds; its own nominal
design), the ratio delay / T₃%(a) and delay / T₃%(b); the estimator's measured error over the same seeds
on the nominal loop's record of length T₃%(b') (RMS error / mean Cramér–Rao σ, and the largest |error|),
and its cost: one whole estimate (ms), per model evaluation (µs), and the worst ``EstimateJob.advance(1)``
(one model evaluation; BLAS held to one thread, as the regulator's real-time wrapper does).

The issue's figures are printed for cross-checking (model-free 2.15/1.82/1.55/1.40/1.60 s and
model-based 1.28/1.03/0.87/0.73/0.60 s at 1.2/1.5/1.8/2.1/2.5 Hz).

Run: python benchmarks/information_limit.py [--frequencies 1.2,1.5,...] [--seeds 3] [--extras]
     [--design flexarm.control:nominal_design]           (about 1 minute on 2 cores)

Measured (nominal design, 2-core x86_64 VM, shared; at 1.2/1.5/1.8/2.1/2.5 Hz):

- check: this script's Fisher σ for one real sinusoid / Rife–Boorstyn CRB = 1.0005;
- (b) 1.28/1.03/0.85/0.58/0.48 s (1.2–1.55 periods); (b′) 1.30/1.03/0.87/0.73/0.62 s (1.54–1.56 periods).
  The issue's 1.28/1.03/0.87/0.73/0.60 s agree with (b′) within 0.02 s at all five and with (b) up to
  1.8 Hz; above 2 Hz knowing the arm at rest before the impulse (b) is worth 0.1–0.15 s more. With EI,
  pad mass and hub inertia also unknown (``--extras``): (b) 1.56–1.83 periods, (b′) 1.66–2.17 (issue:
  1.6–1.9);
- (a) 3.60/2.28/1.70/1.47/1.33 s (4.3–3.1 periods) against the issue's 2.15/1.82/1.55/1.40/1.60: within
  10 % at 1.8–2.1 Hz, 1.7× longer at 1.2 Hz, 17 % shorter at 2.5 Hz. Not from the gate (0.02–0.5 s: 3.57–3.73 s
  at 1.2 Hz), the modes kept (threshold 1–1000: 3.42–3.60 s), or the saturation (an unsaturated loop:
  3.73 s); at 1.2 Hz the payload mode is weak in the outputs (the same impulse leaves a 0.09 rad swing at
  1.2 Hz, 0.58 rad at 2.5 Hz). The issue's computation is not at hand to find the difference;
- the regulator's median swap delay was 1.3–1.9× T₃%(a) and 3.0–4.9× T₃%(b) when ESPRIT decided; with the
  payload estimate deciding (branch adapt, main 307ea37's robust designs, 3 seeds) it is 0.64–0.83× T₃%(a)
  and 1.47–2.17× T₃%(b) (1.2 Hz: 1.52–1.87 s against 1.07 s; 2.5 Hz: 1.08–1.10 s against 0.50 s, where the
  0.7 s record guard binds); (a) is now 2.43/1.75/1.70/1.53/1.45 s and (b) 1.07/0.80/0.67/0.58/0.50 s at
  1.2/1.5/1.8/2.1/2.5 Hz with the robust nominal design;
- the estimator on records of length T₃%(b′): σ ≈ 1 % as predicted, RMS error / σ 0.6–1.5 up to 2.1 Hz;
  at 2.2–2.5 Hz (0.62–0.70 s records) up to 2.3, largest error 3.5 %: at such short records the encoder
  quantum is not white noise (vision noise off: every seed −1.33 % at 2.5 Hz, 0.62 s; quantum off: mean
  −0.48 %), so the bounds, which take it as white (σ = q/√12) as the issue does, are optimistic there;
- cost: 23–36 ms of CPU per whole estimate (50–90 model evaluations of 0.36–0.42 ms), 60–110 ms with the
  extras; the worst step 1.2–1.6 ms of CPU (wall 5–11 ms on this VM under a load of 5–7: preemption, not
  work), measured when a step was a 1 ms time budget (``EstimateJob.step(1e-3)``, now ``advance(1)``: one
  model evaluation).
"""

from __future__ import annotations

import argparse
import importlib
import math
import statistics
import time
from collections.abc import Callable

import numpy as np
import scipy.linalg
from threadpoolctl import threadpool_limits

import flexarm as fa
from flexarm.adapt.estimator import PayloadEstimator
from flexarm.control import LQGController, closed_loop, nominal_design
from flexarm.control.design import LQGDesign
from flexarm.plant.arm_model import ArmModel

T_EXCITATION = 8.0
IMPULSE_N_S = fa.sim.scenarios.DISTURBANCE_IMPULSE_N_S
PULSE_S = 0.01
HORIZON_S = 6.0
ISSUE = {1.2: (2.15, 1.28), 1.5: (1.82, 1.03), 1.8: (1.55, 0.87), 2.1: (1.40, 0.73), 2.5: (1.60, 0.60)}


def noise_levels(arm: fa.Apparatus) -> np.ndarray:
    s = arm.sensors
    return np.array([2 * math.pi / s.encoder_counts_per_rev / math.sqrt(12), s.vision_position_noise_m,
                     s.vision_yaw_noise_rad])


def pulse_jump(model: ArmModel, f: float, extras, start_s: float, impulse_n_s: float) -> np.ndarray:
    """State increment at the end of the period [0, T_s) from a half-sine pad force starting at start_s.

    ∫ e^{A(T_s − s)} B_F F(s) ds by 24-point Gauss–Legendre over the pulse, shape (n_x,).
    """
    a_c, b_c, _ = model.continuous(f, extras)
    nodes, weights = np.polynomial.legendre.leggauss(24)
    s = start_s + 0.5 * PULSE_S * (nodes + 1.0)
    peak = math.pi * impulse_n_s / (2 * PULSE_S)
    out = np.zeros(model.n_states)
    for si, wi in zip(s, weights, strict=True):
        force = peak * math.sin(math.pi * (si - start_s) / PULSE_S)
        out[: a_c.shape[0]] += 0.5 * PULSE_S * wi * force * (scipy.linalg.expm(a_c * (model.dt - si)) @ b_c[:, 1])
    return out


def closed_loop_run(arm: fa.Apparatus, design: LQGDesign, f: float, n: int) -> dict:
    """Noise-free linear closed loop from rest at the excitation: plant states, outputs, applied torque."""
    model = ArmModel(arm)
    a, b, c, _, _ = model.discrete(f)
    ctrl = LQGController(design, torque_limit=arm.hub.torque_limit_n_m)
    ctrl.reset()
    x = np.zeros(model.n_states)
    xs, ys, us, xcl = np.empty((n, x.size)), np.empty((n, 3)), np.empty(n), []
    jump = pulse_jump(model, f, (0.0, 0.0, 0.0), 0.0, IMPULSE_N_S)
    for k in range(n):
        y = c @ x
        xcl.append(np.concatenate([x, ctrl.estimate, [ctrl.last_u] if design.rate_state else []]))
        u = ctrl.step(y, 0.0)
        xs[k], ys[k], us[k] = x, y, u
        x = a @ x + b * u + (jump if k == 0 else 0.0)
    return {"x": xs, "y": ys, "u": us, "x_cl": np.array(xcl), "model": model}


def open_loop_response(model: ArmModel, f: float, extras, x_start: np.ndarray, u: np.ndarray,
                       jump: np.ndarray) -> np.ndarray:
    """Outputs of the open-loop model from x_start at the excitation sample, torque u, pulse jump; (n, 3)."""
    a, b, c, _, _ = model.discrete(f, extras)
    x = x_start.copy()
    out = np.empty((u.size, 3))
    for k in range(u.size):
        out[k] = c @ x
        x = a @ x + b * u[k] + (jump if k == 0 else 0.0)
    return out


def t3_from_columns(cols: np.ndarray, weights: np.ndarray, f: float, start: int, dt: float,
                    scale_f: float = 1.0) -> tuple[float, np.ndarray]:
    """T₃% (s after the excitation) from sensitivities cols (n, 3, p), parameter 0 the frequency (Hz).

    Fisher F(T) = Σ_{k ≤ T} Σ_c (w_c ∂y_kc/∂p)(w_c ∂y_kc/∂p)ᵀ; σ_f(T) = scale_f √[F(T)⁻¹]_00.
    """
    g = cols * weights[None, :, None]
    n = g.shape[0]
    fisher = np.zeros((g.shape[2], g.shape[2]))
    sig = np.full(n, math.inf)
    for k in range(n):
        fisher += g[k].T @ g[k]
        if k >= start + 2:
            try:
                # Marginal variance of parameter 0: 1 / (F_00 − F_0r F_rr⁺ F_r0), rank-robust
                f_rr = fisher[1:, 1:]
                f_r0 = fisher[1:, 0]
                sol = np.linalg.lstsq(f_rr, f_r0, rcond=1e-13)[0] if f_rr.size else np.zeros(0)
                info = fisher[0, 0] - f_r0 @ sol
                sig[k] = scale_f / math.sqrt(info) if info > 0 else math.inf
            except np.linalg.LinAlgError:
                pass
    ok = np.nonzero(3 * sig / f <= 0.03)[0]
    return ((ok[0] * dt) if ok.size else math.nan), sig


def model_based(arm, f, run, extras: bool, own: bool) -> float:
    """T₃% of (b) (own=False) or (b') (own=True)."""
    model = run["model"]
    dt = model.dt
    u = run["u"]
    names = [0.0, 0.0, 0.0]
    n_x = model.n_states
    nq = model.n_q
    zero = np.zeros(n_x)
    jump = pulse_jump(model, f, names, 0.0, IMPULSE_N_S)
    cols = []

    def resp(ff, ex, x_start, jmp):
        return open_loop_response(model, ff, ex, x_start, u, jmp)

    h = 1e-5 * f
    if own:
        # state at the first sample after the excitation, held fixed while f moves
        x1 = run["x"][1]
        uu = u[1:]
        a_fn = lambda ff, ex: open_loop_response(model, ff, ex, x1, uu, zero)  # noqa: E731
        cols.append((a_fn(f + h, names) - a_fn(f - h, names)) / (2 * h))
        if extras:
            for i in range(3):
                e1, e2 = list(names), list(names)
                e1[i], e2[i] = 1e-5, -1e-5
                cols.append((a_fn(f, tuple(e1)) - a_fn(f, tuple(e2))) / 2e-5)
        a, _, c, _, _ = model.discrete(f)
        obs = np.empty((uu.size, 3, n_x))
        o = c.copy()
        for k in range(uu.size):
            obs[k] = o
            o = o @ a
        cols = np.concatenate([np.stack(cols, axis=2), obs], axis=2)
        t3, _ = t3_from_columns(cols, 1 / noise_levels(arm), f, 0, dt)
        return t3 + dt  # the first sample after the excitation
    cols.append((resp(f + h, names, zero, pulse_jump(model, f + h, names, 0.0, IMPULSE_N_S))
                 - resp(f - h, names, zero, pulse_jump(model, f - h, names, 0.0, IMPULSE_N_S))) / (2 * h))
    cols.append(resp(f, names, zero, jump / IMPULSE_N_S) - resp(f, names, zero, zero))           # ∂/∂J
    d_tau = 1e-4
    cols.append((resp(f, names, zero, pulse_jump(model, f, names, d_tau, IMPULSE_N_S))
                 - resp(f, names, zero, pulse_jump(model, f, names, -d_tau, IMPULSE_N_S))) / (2 * d_tau))
    for i in (nq - 1, 2 * nq - 1):                                                              # φ, φ̇ at t_e
        e = np.zeros(n_x)
        e[i] = 1.0
        cols.append(resp(f, names, e, np.zeros(n_x)) - resp(f, names, zero, np.zeros(n_x)))
    if extras:
        for i in range(3):
            e1, e2 = list(names), list(names)
            e1[i], e2[i] = 1e-5, -1e-5
            cols.append((resp(f, tuple(e1), zero, pulse_jump(model, f, tuple(e1), 0.0, IMPULSE_N_S))
                         - resp(f, tuple(e2), zero, pulse_jump(model, f, tuple(e2), 0.0, IMPULSE_N_S))) / 2e-5)
    t3, _ = t3_from_columns(np.stack(cols, axis=2), 1 / noise_levels(arm), f, 0, dt)
    return t3


def payload_pole(design, arm, f) -> tuple[complex, object]:
    cl = closed_loop(design, arm, fa.Payload.pendulum(f), n_modes=4)
    part = cl.pendulum_participation()
    idx = np.nonzero((cl.s.imag > 0) & (cl.s.imag < 2 * np.pi * 10))[0]
    return complex(cl.s[idx[int(np.argmax(part[idx]))]]), cl


def model_free(arm, design, f, run, gate_s: float, min_energy: float, hold_s: float = 0.15
               ) -> tuple[float, int, float]:
    """(T₃% of (a) in s after the excitation, modes modelled, gate time used)."""
    dt = arm.timing.dt
    s_pay, cl = payload_pole(design, arm, f)
    slope = (f * 1.002 - f * 0.998) / ((payload_pole(design, arm, f * 1.002)[0].imag
                                        - payload_pole(design, arm, f * 0.998)[0].imag) / (2 * np.pi))
    sat = np.nonzero(np.abs(run["u"]) >= arm.hub.torque_limit_n_m * (1 - 1e-9))[0]
    t_gate = max(gate_s, (sat[-1] + 1) * dt + hold_s if sat.size else 0.0)
    k_g = math.ceil(t_gate / dt - 1e-9)
    x_g = run["x_cl"][k_g]
    nt = cl.n_truth
    n_cl = cl.A.shape[0]
    lat = arm.sensors.vision_latency_frames
    c_meas = np.zeros((3, n_cl))
    lin = fa.plant.linearize(arm, fa.Payload.pendulum(f), n_modes=4)
    c_meas[0, :nt] = lin.C[0]
    c_meas[1:, nt + 2 * lat - 2: nt + 2 * lat] = np.eye(2)
    coef = np.linalg.solve(cl.vectors, x_g)
    res = (c_meas @ cl.vectors) * coef[None, :]          # residue of mode i on each channel, (3, n_cl)
    n = round(HORIZON_S / dt)
    m = np.arange(n)
    w = 1 / noise_levels(arm)
    check = np.real((res[None] * cl.z[None, None, :] ** m[:, None, None]).sum(axis=2))
    err = np.max(np.abs(check - run["y"][k_g: k_g + n]) * w)
    if err > 1e-6:
        raise RuntimeError(f"modal reconstruction of the decay off by {err:.2e} noise σ at {f} Hz")
    cols: list[np.ndarray] = []
    pay_index = int(np.argmin(np.abs(np.log(cl.z) / dt - s_pay)))
    kept = 0
    for i in range(n_cl):
        zi, ri = cl.z[i], res[:, i]
        if zi.imag < -1e-12:
            continue
        pair = zi.imag > 1e-12
        zk = zi ** m
        yi = (2 if pair else 1) * np.real(ri[None, :] * zk[:, None])
        if i != pay_index and np.sum((yi * w) ** 2) < min_energy:
            continue
        kept += 1
        k_dt = (m * dt)[:, None]
        block = []
        if pair:
            block.append(2 * np.real(ri[None, :] * zk[:, None] * k_dt * 1j))      # ∂/∂ω
            block.append(2 * np.real(ri[None, :] * zk[:, None] * k_dt))           # ∂/∂σ
            for ch in range(3):
                e = np.zeros((n, 3))
                e[:, ch] = 2 * np.real(zk)
                block.append(e)                                                    # ∂/∂Re r
                e = np.zeros((n, 3))
                e[:, ch] = -2 * np.imag(zk)
                block.append(e)                                                    # ∂/∂Im r
        else:
            block.append(np.real(ri[None, :] * zk[:, None] * k_dt))
            for ch in range(3):
                e = np.zeros((n, 3))
                e[:, ch] = np.real(zk)
                block.append(e)
        if i == pay_index:
            cols = block + cols
        else:
            cols.extend(block)
    # parameter 0 is the payload pole's ω (rad/s); σ_f = σ_ω / 2π · df/df_d
    t3, _ = t3_from_columns(np.stack(cols, axis=2), w, f, 0, dt, scale_f=slope / (2 * np.pi))
    return t_gate + t3, kept, t_gate


def regulator_delays(arm, f, seeds) -> list[float]:
    out = []
    for seed in seeds:
        r = fa.run("disturbance", apparatus=arm, controller="adaptive", payload=fa.Payload.pendulum(f),
                       seed=seed, duration_s=16.0)
        d = r.metrics.swap_delay_s
        out.append(float(d) if d is not None else math.nan)
    return out


def estimator_check(arm, design, f, seeds, record_s: float, extras: bool) -> dict:
    est = PayloadEstimator(arm, design, extras=("ei", "pad_mass", "hub_inertia") if extras else ())
    errors, sigmas, times, cpu, worst, worst_cpu, evals = [], [], [], [], 0.0, 0.0, []
    for seed in seeds:
        r = fa.run("disturbance", apparatus=arm, controller=LQGController(design, torque_limit=arm.hub
                       .torque_limit_n_m), payload=fa.Payload.pendulum(f), seed=seed, duration_s=T_EXCITATION
                       + record_s + 0.1)
        s = r.signals
        k0 = int(np.searchsorted(s.t, T_EXCITATION + 1e-9))
        k1 = k0 + round(record_s / s.dt)
        y = np.column_stack([s["y_hub_angle_rad"], s["y_payload_position_m"], s["y_payload_yaw_rad"]])[k0:k1]
        u = np.array(s["torque_applied_n_m"][k0:k1])
        with threadpool_limits(1):
            t0, c0 = time.perf_counter(), time.thread_time()
            e = est.estimate(y, u)
            times.append(time.perf_counter() - t0)
            cpu.append(time.thread_time() - c0)
            job = est.start(y, u)
            while True:
                t1, c1 = time.perf_counter(), time.thread_time()
                done = job.advance(1)
                worst = max(worst, time.perf_counter() - t1)
                worst_cpu = max(worst_cpu, time.thread_time() - c1)
                if done is not None:
                    break
        errors.append(e.frequency_hz - f)
        sigmas.append(e.sigma_hz)
        evals.append(e.evaluations)
    err = np.asarray(errors)
    return {"rms_over_sigma": float(np.sqrt(np.mean(err**2)) / np.mean(sigmas)),
            "max_err_pct": float(np.max(np.abs(err)) / f * 100), "sigma_pct": float(np.mean(sigmas) / f * 100),
            "ms": 1e3 * statistics.median(times), "cpu_ms": 1e3 * statistics.median(cpu),
            "us_per_eval": 1e6 * statistics.median(cpu) / np.median(evals), "worst_step_ms": 1e3 * worst,
            "worst_step_cpu_ms": 1e3 * worst_cpu}


def sinusoid_check(dt: float = 1 / 60, n: int = 600, f: float = 1.5, amp: float = 1.0, sigma: float = 0.1) -> float:
    """Ratio of this script's Fisher σ_f for one real sinusoid in white noise to the textbook CRB.

    Rife & Boorstyn (1974): var(ω̂) ≥ 12 / (SNR N (N² − 1)) rad²/sample², SNR = A² / (2 σ²), phase and
    amplitude unknown. Should print 1.000.
    """
    m = np.arange(n)
    zk = np.exp(1j * 2 * np.pi * f * dt * m)
    r = amp / 2
    cols = [2 * np.real(r * zk * m * dt * 1j), 2 * np.real(zk), -2 * np.imag(zk)]
    c = np.stack([np.column_stack([col, np.zeros(n), np.zeros(n)]) for col in cols], axis=2)
    _, sig = t3_from_columns(c, np.array([1 / sigma, 1.0, 1.0]), f, 0, dt, scale_f=1 / (2 * np.pi))
    snr = amp**2 / (2 * sigma**2)
    crb = math.sqrt(12 / (snr * n * (n * n - 1))) / dt / (2 * np.pi)
    return float(sig[-1] / crb)


def resolve(spec: str) -> Callable[[fa.Apparatus], LQGDesign]:
    module, _, name = spec.partition(":")
    return getattr(importlib.import_module(module), name)


def main(argv: list[str] | None = None, *, design_factory: Callable[[fa.Apparatus], LQGDesign] = nominal_design
         ) -> list[dict]:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--frequencies", default="1.2,1.3,1.4,1.5,1.6,1.7,1.8,1.9,2.0,2.1,2.2,2.3,2.4,2.5")
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--extras", action="store_true", help="also EI, pad mass and hub inertia unknown")
    p.add_argument("--gate-s", type=float, default=0.35)
    p.add_argument("--mode-energy", type=float, default=1.0)
    p.add_argument("--design", default=None, help="module:callable(apparatus) -> LQGDesign")
    p.add_argument("--no-regulator", action="store_true", help="skip the adaptive runs")
    args = p.parse_args(argv)
    factory = resolve(args.design) if args.design else design_factory
    arm = fa.Apparatus.reference()
    design = factory(arm)
    freqs = [float(v) for v in args.frequencies.split(",")]
    seeds = range(args.seeds)
    n = round(HORIZON_S / arm.timing.dt) + 40
    rows = []
    print(f"design: {design.label or factory.__name__}; extras unknown: {args.extras}; gate {args.gate_s} s; "
          f"seeds {args.seeds}; check: Fisher σ / textbook CRB for one sinusoid = {sinusoid_check():.4f}")
    head = (f"{'f Hz':>5} | {'(a) s':>6} {'per':>5} {'modes':>5} | {'(b) s':>6} {'per':>5} | {'(b′) s':>6} "
            f"{'per':>5} | {'issue a/b':>10} | {'swap s':>14} {'/a':>5} {'/b':>5} | {'σ %':>5} {'rms/σ':>5} "
            f"{'max %':>5} {'est ms':>6} {'cpu':>5} {'µs/ev':>5} {'step':>5} {'cpu':>5}")
    print(head)
    print("-" * len(head))
    for f in freqs:
        run = closed_loop_run(arm, design, f, n)
        ta, kept, _ = model_free(arm, design, f, run, args.gate_s, args.mode_energy)
        tb = model_based(arm, f, run, args.extras, own=False)
        tbo = model_based(arm, f, run, args.extras, own=True)
        delays = [] if args.no_regulator else regulator_delays(arm, f, seeds)
        med = statistics.median(delays) if delays and not any(map(math.isnan, delays)) else math.nan
        chk = estimator_check(arm, design, f, seeds, tbo if math.isfinite(tbo) else 2.0, args.extras)
        issue = ISSUE.get(round(f, 2))
        row = {"f_hz": f, "model_free_s": ta, "model_based_s": tb, "estimator_model_s": tbo, "modes": kept,
               "swap_delays_s": delays, **chk}
        rows.append(row)
        dl = "/".join(f"{d:.2f}" for d in delays) if delays else "-"
        print(f"{f:5.2f} | {ta:6.2f} {ta * f:5.2f} {kept:5d} | {tb:6.2f} {tb * f:5.2f} | {tbo:6.2f} {tbo * f:5.2f} | "
              f"{(f'{issue[0]:.2f}/{issue[1]:.2f}' if issue else ''):>10} | {dl:>14} {med / ta:5.2f} {med / tb:5.2f} | "
              f"{chk['sigma_pct']:5.2f} {chk['rms_over_sigma']:5.2f} {chk['max_err_pct']:5.2f} {chk['ms']:6.1f} "
              f"{chk['cpu_ms']:5.1f} {chk['us_per_eval']:5.0f} {chk['worst_step_ms']:5.2f} "
              f"{chk['worst_step_cpu_ms']:5.2f}")
    print("(a) model-free, from the excitation (data from the gate); (b) model-based (f, J, τ, φ, φ̇"
          f"{', EI, M_p, J_h' if args.extras else ''}); (b′) the estimator's model (f + the whole state after the "
          "excitation); per = pendulum periods (T·f); swap = the regulator's delays per seed, /a and /b their "
          "median over T₃%; σ %, rms/σ, max %: the estimator on the nominal loop's record of length T₃%(b′) over "
          "the seeds (mean Cramér–Rao σ, RMS error / σ, largest error); est ms: one whole estimate, wall and "
          "thread CPU; µs/ev: CPU per model evaluation; step: worst EstimateJob.advance(1), wall and CPU, ms.")
    return rows


if __name__ == "__main__":
    main()
