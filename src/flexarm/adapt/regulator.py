"""The self-tuning regulator of the paper (§3, Figures 3 and 5): detect, look up, swap.

The nominal (rigid-payload) LQG runs. A ``ModalTracker`` identifies the closed-loop eigenvalues on a
sliding window of the closed-loop sensor data, with natural excitation only:

- outputs: the tracking errors of the three sensors, e = y − [1, R_c, 1] · r_ref, each divided by its
  sensor noise level (so that no channel's units dominate the subspace);
- input: the shaped slew reference r_ref (the exogenous command), never the torque;
- a causal low-pass prefilter (Butterworth, default 5 Hz) and decimation (default 3, to 20 Hz): the arm
  modes at 17–20 Hz and above are removed before they can alias (physics.md §8), and the pendulum band
  keeps its signal while the white sensor noise outside the band is dropped.

Unmeasured disturbances are gated out. The model behind ESPRIT, Y = Γ X + H U (eq. 5), holds for a
Hankel column only if every input acting during its M samples is in U; an impulse on the tip (or the
release of the pendulum) is an unmeasured input, and the few columns that straddle it would dominate the
subspace with a response the model cannot represent. Such events are seen in the innovations of the
running estimator (8–15 standard deviations on the hub angle for a 0.2 N·s impulse, against < 3.5 in
quiet operation): while the gate is shut the identifier is told the samples are missing, so the
straddling columns are left out, and the free response that follows is used as it is. One closure lasts
at most ``gate_max_s`` (0.3 s): innovations that stay large after that are the payload mode itself (a
released 45° swing under the rigid-payload estimator), and a gate held shut by them would keep the
identifier blind to exactly what it must see.

A lost sensor frame (NaN) is held at its channel's last value for the identifier when the gap is short
(``bridge_frames``, 2 control periods); a longer gap reaches the trackers as missing samples, and the Hankel
columns that hold one are left out. (Leaving out every column of an isolated lost frame costs the long
detector 1.25 s of columns, and at a 1 % frame loss it could not fit for most of its window.)

A pole that rises well above the noise (``ModalFit.snr`` >= ``min_snr``; optionally also the
identifier's own stabilisation flag, ``ModalFit.confident``) and lies in the critical region, in
``confirmations`` consecutive fits at a consistent frequency, is taken as the payload mode. A fit counts
only if new data have entered its window since the detector's previous fit: while the gate is shut the
window does not change, and refitting it is not a confirmation. When the fast
detector (8 block rows) decides, the pole is re-estimated by one fit of the last 6 s with 15 block rows
(``refine_window_s``), which has the aperture to resolve the frequency better. Its imaginary part is
looked up in the payload locus (Figure 4) to a floating frequency, and the bank controller nearest
to it is swapped in at a sample instant. Its estimator starts when the first candidate pole appears: from
the nominal estimate of ``shadow_history_s`` (2 s) earlier, mapped through the physical coordinates (hub
angle, payload position and yaw, and their rates), it is run over the loop's recorded measurements and
applied torques since then, and from then on in the background with the loop, so that at the swap it has
already estimated the pendulum's swing; the slew in progress carries over, and the
torque is blended from the old controller's to the new one's over ``blend_samples`` samples. Every
decision is an event with its time and evidence.

Each fit is spread over two control periods (``split_fits``): the window's subspace in the period of its
last sample, the rest in the next, so the decision comes one period (16.7 ms) after the window ends and no
step carries a whole fit of the long detector.

After the swap (``policy``): 'latch' keeps the identified controller (the detectors go on fitting, for
Figure 5, and decide nothing; only a fallback, below, ends it); 'reidentify' keeps watching and, if a
confirmed lightly damped pole appears in the critical region again with an SNR of at least
``revert_min_snr``, reverts to the nominal controller (the locus that the lookup uses belongs to it) and
identifies afresh. The bar is higher than for a detection because the bank loop's own, well-damped poles,
driven by sensor noise in quiet regulation, are fitted by the short windows as lightly damped poles in the
critical region at SNRs up to about 25, while a pendulum that escapes a wrong controller grows to SNRs in
the hundreds.

Under either policy a bank controller that drives the motor into its torque limit for most of
``fallback_window_s`` hands the loop back to the nominal controller (a 'fallback' event), and no swap
follows for ``fallback_hold_s`` (doubled at each further fallback). The bank designs are linear about the
hanging pendulum and damp it by moving the pad: a large tip impulse under them saturates the motor, the
saturated pad motion pumps the swing past 90°, and at 1.5–3 N·s on R1 it often goes over the top and the
loop chatters at the limit for good (19 of 84 runs of the bank controller of the true frequency,
``benchmarks/large_disturbance.py``). The nominal controller recovers from every one of those impulses
within 0.2–6.4 s.
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass

import numpy as np
import scipy.signal

from .._threads import one_blas_thread
from ..control.bank import ControllerBank
from ..control.controller import LQGController, SwitchingController, TorqueBlend, at_torque_limit
from ..control.design import LQGDesign, nominal_design
from ..errors import ParameterError
from ..ident import ModalFit, ModalTracker
from ..params import Apparatus
from .locus import PayloadLocus, payload_locus

__all__ = ["FitRecord", "RegulatorSettings", "SelfTuningRegulator"]

POLICIES = ("latch", "reidentify")


@dataclass(frozen=True)
class Detector:
    """One sliding-window identifier and its confirmation rule.

    Attributes
    ----------
    window_s : float
        Length of the identification window (s).
    block_rows : int
        ESPRIT block rows M (at the decimated rate).
    min_snr : float
        Smallest ``ModalFit.snr`` of a candidate pole.
    confirmations : int
        Consecutive fits that must show the critical pole before it is believed.
    confirm_tolerance : float
        Relative frequency spread allowed between consecutive confirming fits.
    first_fit_s : float or None
        After a start (or a swap) the detector fits as soon as it holds this much data, on the growing
        window, instead of waiting for a full window (None: wait). Never less than the block rows need.
    every : int or None
        A fit every ``every`` decimated samples (None: ``RegulatorSettings.every``).
    max_order : int or None
        Upper bound on the identifier's automatic order (``ModalTracker(max_order=…)``; None: the
        identifier's own bound). A fit's cost grows with its order, and noisy long windows select orders
        of 20 and more.
    """

    window_s: float
    block_rows: int
    min_snr: float
    confirmations: int
    confirm_tolerance: float
    first_fit_s: float | None = None
    every: int | None = None
    max_order: int | None = None

    def __post_init__(self) -> None:
        bad_every = isinstance(self.every, bool) or not isinstance(self.every, int) or self.every < 1
        if self.every is not None and bad_every:
            raise ParameterError(f"every must be a positive integer or None, got {self.every!r}")
        bad_order = isinstance(self.max_order, bool) or not isinstance(self.max_order, int) or self.max_order < 1
        if self.max_order is not None and bad_order:
            raise ParameterError(f"max_order must be a positive integer or None, got {self.max_order!r}")
        for name in ("block_rows", "confirmations"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ParameterError(f"{name} must be a positive integer, got {v!r}")
        if not self.window_s > 0:
            raise ParameterError(f"window_s must be > 0, got {self.window_s!r}")
        if not self.min_snr > 0:
            raise ParameterError(f"min_snr must be > 0, got {self.min_snr!r}")
        if not 0 < self.confirm_tolerance < 1:
            raise ParameterError(f"confirm_tolerance must be in (0, 1), got {self.confirm_tolerance!r}")
        if self.first_fit_s is not None and not 0 < self.first_fit_s <= self.window_s:
            raise ParameterError(f"first_fit_s must be in (0, window_s] or None, got {self.first_fit_s!r}")


DEFAULT_DETECTORS = (
    Detector(window_s=4.0, block_rows=8, min_snr=6.0, confirmations=4, confirm_tolerance=0.03, first_fit_s=2.0),
    Detector(window_s=8.0, block_rows=25, min_snr=4.0, confirmations=6, confirm_tolerance=0.05, every=4),
)
"""A fast detector for strong swings (the 45° drop: found during the slew; it fits from 2 s after a start,
so that a release soon after the start is not missed while its window fills) and a long, patient one with
25 block rows (1.25 s of aperture, for frequency resolution) over 8 s for the weak swing an impulse leaves
at low frequency, fitting every 0.2 s (its fits cost three times the fast detector's, and fall between the
fast detector's); both fed by the same prefiltered stream. Tuned on R1 with benchmarks/adaptive_accuracy.py
(figures in the README): 70/70 detections in the disturbance test, 70/70 in drop and slew, no false swap
in 140 runs, 7 of 70 frequencies off by more than 3 % (at most 4.4 %). The patient window was 6 s with 20
block rows: 80 rows of Hankel data on 101 columns, so that the 26 columns an impulse's gate removes left
too few to fit for about 5 s after every impulse (67/70 detections, 6.4 s delay at 1.2–1.6 Hz). The fast
detector's ``min_snr`` of 6 (5 gave 13 of 67 frequencies off by more than 3 %, 6 gives 7, for about 0.3 s
more delay). With ±10 % model errors and sensor noise varied (campaigns/default.toml): 65/70 detections,
no false swap in 70 locked runs; a patient ``min_snr`` of 3.5 (with the 6 s window) gave 1 false swap (a
noise pole at SNR 3.5–4), and capping the patient order at 16 (to make its fits cheaper) gave 7 in 70."""


@dataclass(frozen=True)
class RegulatorSettings:
    """Tuning of the self-tuning regulator (all optional; defaults tuned on R1).

    Attributes
    ----------
    detectors : tuple of Detector
        Sliding-window identifiers run side by side on the same data; the first to confirm a critical pole
        decides. Their windows are made to differ by an odd number of samples so that their fits fall on
        different control periods.
    decimation : int
        Identification rate = control rate / decimation.
    prefilter_hz : float or None
        Cut-off of the causal Butterworth low-pass applied before decimation (None: no filter).
    prefilter_order : int
    every : int
        A fit every ``every`` decimated samples (per detector, unless its ``Detector.every`` says otherwise).
    noise_scale : tuple of 3 float
        Per-channel scaling of the identifier's outputs (rad, m, rad): about the sensor noise.
    policy : {'latch', 'reidentify'}
    revert_min_snr : float
        With policy 'reidentify', the smallest ``ModalFit.snr`` of a critical pole that, after a swap, counts
        as the pendulum mode reappearing (the detectors' own ``min_snr`` still applies before a swap). On
        R1 with the detectors' thresholds (4–6), 22 of 30 correct swaps were reverted, 2–12 s after the
        swap, by poles at SNR 4–23 in quiet regulation; the pendulum that a wrong swap leaves unstable
        (``tests/adapt/test_regulator.py``) is confirmed at SNR 200–330.
    blend_samples : int
        Samples over which the torque is blended from the old controller to the new one.
    use_reference_input : bool
        Give the identifier the shaped slew reference as its input (otherwise output-only).
    freq_tol, damping_tol : float
        Tolerances of the identifier's stabilisation check (``flexarm.ident.esprit``): relative frequency
        and absolute damping. Damping is poorly determined from short noisy windows (identification.md),
        so the damping tolerance is looser than the identifier's default.
    require_stable : bool
        Require the identifier's own stabilisation flag (``ModalFit.stable``: the pole persists in models of
        higher order). With noisy short windows a real mode can fail that check while its frequency is
        already right; without it, each detector's ``min_snr`` and persistence across ``confirmations``
        consecutive fits carry the decision.
    order_rule : {'gap', 'stable'}
        The identifier's automatic order rule (``flexarm.ident.esprit``). The regulator keeps 'gap' (the
        last large singular-value drop), the rule it was tuned with: measured with
        ``benchmarks/adaptive_accuracy.py`` the 'stable' rule gives the same swaps, frequencies and decay
        rates on all 210 runs, but it fits the stabilisation models that ``require_stable=False`` skips,
        and the regulator's steps took about twice as long (``benchmarks/adaptive_speed.py``).
    disturbance_gate : float
        A sample whose innovation (of the active controller's estimator) exceeds this many running
        standard deviations on any channel marks an unmeasured disturbance (an impulse, a release).
    gate_hold_s : float
        The gate stays shut this long after the last exceedance.
    gate_max_s : float or None
        One closure of the gate lasts at most this long (``InnovationGate.max_s``; None: no limit).
    gate_saturation : bool
        Also gate the samples at which the torque is at its limit, and ``gate_hold_s`` after: a saturated
        loop is not the linear closed loop whose poles the locus describes (a hard impulse saturates the
        motor for a few hundred milliseconds, and ESPRIT would fit that transient as a growing mode).
    refine_window_s : float or None
        At a decision by a detector with fewer block rows than ``refine_block_rows``, the frequency is taken
        from one more fit, on this much data with ``refine_block_rows`` block rows (more aperture than the
        fast detector's short fits), if it shows the detected pole (within ``refine_tolerance``, relative);
        otherwise, and for the other detectors, from the median of the confirming fits. None: no refinement.
    refine_block_rows : int
    refine_tolerance : float
    innovation_time_constant_s : float
        Time constant of the running innovation variance (updated only while the gate is open).
    fallback_window_s : float or None
        After a swap, if the torque has been at its limit in at least ``fallback_fraction`` of the samples of
        the last ``fallback_window_s``, the nominal controller takes the loop back (see the module notes;
        None: never).
    fallback_fraction : float
    fallback_hold_s : float
        After a fallback, no swap for this long, doubled at each further fallback (2, 4, 8 s, ...): the swing
        that made the bank controller saturate may still be there, and a controller that keeps failing
        (a wrong bank design) is kept out longer each time. The doubling is forgotten once a bank controller
        has run ten holds' time without falling back. Re-identification takes about 2–3 s anyway, and the
        nominal controller hardly damps the swing meanwhile: on R1, after a 0.5–1 N·s impulse under a bank
        controller, the swing left from 2 s after it was 1.8–8.4° rms with a 2 s hold and 1.9–14.3° with a
        fixed 10 s one (0.3–2.6° with no fallback, whose swing first peaked at 31–104° instead of 19–61°).
    bridge_frames : int
        A channel's dropped samples (NaN) are bridged, for the identifier only, by holding its last value
        when the gap is at most this many control periods; longer gaps reach the trackers as missing
        samples, and every Hankel column that holds one is left out. An isolated lost vision frame would
        otherwise cost the long detector its 25 block rows' worth of columns (1.25 s): with a 1 % frame
        loss on R1 that left it too few columns to fit for most of its 8 s window (3 seeds at 1.2–2.3 Hz:
        low-frequency detections 9–11 s after the impulse instead of 3–6, one missed). The hold's error,
        through the 5 Hz prefilter, is a few per cent of the swing in one decimated sample. 0: no
        bridging.
    shadow_history_s : float
        When a candidate pole first appears, the candidate controller's estimator is run over this much of
        the loop's recorded measurements and applied torques (``LQGController.estimate_from``), starting
        from the nominal estimate of that time mapped through the physical coordinates, so that it has
        seen the swing grow rather than starting from a zero pendulum state (0: from the current estimate).
    split_fits : bool
        Spread each detector's fit over two control periods (``ModalTracker(split=True)``): the subspace
        of the window in the period of its last sample, the order, shift solve and poles in the next,
        where no fit falls (with ``decimation`` > 1). The decision comes one control period later; the
        worst step holds half a fit.
    blas_threads : int or None
        BLAS threads while a step fits or feeds the trackers (``threadpoolctl``; None: leave the process's setting). The
        matrices of a fit are small (at most about 100 x 100): handing them to a pool of BLAS threads
        costs more than it saves, and on a loaded machine a thread that is not scheduled at once stalls
        the step (measured on 2 cores with OpenBLAS's default of 2 threads: worst step 100 ms instead of
        1 ms). The limit is process-wide while it holds, i.e. during the identification part of those steps.
    """

    detectors: tuple[Detector, ...] = DEFAULT_DETECTORS
    decimation: int = 3
    prefilter_hz: float | None = 5.0
    prefilter_order: int = 4
    every: int = 2
    noise_scale: tuple[float, float, float] = (2e-4, 5e-4, 5e-3)
    policy: str = "latch"
    revert_min_snr: float = 50.0
    blend_samples: int = 5
    use_reference_input: bool = True
    freq_tol: float = 0.02
    damping_tol: float = 0.03
    require_stable: bool = False
    order_rule: str = "gap"
    disturbance_gate: float = 6.0
    gate_hold_s: float = 0.15
    gate_max_s: float | None = 0.3
    gate_saturation: bool = True
    innovation_time_constant_s: float = 3.0
    refine_window_s: float | None = 6.0
    refine_block_rows: int = 15
    refine_tolerance: float = 0.1
    shadow_history_s: float = 2.0
    bridge_frames: int = 2
    fallback_window_s: float | None = 0.2
    fallback_fraction: float = 0.5
    fallback_hold_s: float = 2.0
    split_fits: bool = True
    blas_threads: int | None = 1

    def __post_init__(self) -> None:
        if self.policy not in POLICIES:
            raise ParameterError(f"policy must be one of {POLICIES}, got {self.policy!r}")
        if self.order_rule not in ("gap", "stable"):
            raise ParameterError(f"order_rule must be 'gap' or 'stable', got {self.order_rule!r}")
        if self.blas_threads is not None and (isinstance(self.blas_threads, bool)
                                              or not isinstance(self.blas_threads, int) or self.blas_threads < 1):
            raise ParameterError(f"blas_threads must be a positive integer or None, got {self.blas_threads!r}")
        for name in ("decimation", "prefilter_order", "every", "blend_samples", "refine_block_rows"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ParameterError(f"{name} must be a positive integer, got {v!r}")
        if self.fallback_window_s is not None and not (math.isfinite(self.fallback_window_s)
                                                       and self.fallback_window_s > 0):
            raise ParameterError(f"fallback_window_s must be > 0 or None, got {self.fallback_window_s!r}")
        if not (math.isfinite(self.fallback_hold_s) and self.fallback_hold_s >= 0):
            raise ParameterError(f"fallback_hold_s must be >= 0, got {self.fallback_hold_s!r}")
        if not 0 < self.fallback_fraction <= 1:
            raise ParameterError(f"fallback_fraction must be in (0, 1], got {self.fallback_fraction!r}")
        b = self.bridge_frames
        if isinstance(b, bool) or not isinstance(b, int) or b < 0:
            raise ParameterError(f"bridge_frames must be a non-negative integer, got {b!r}")
        if not self.detectors or not all(isinstance(d, Detector) for d in self.detectors):
            raise ParameterError(f"detectors must be a non-empty tuple of Detector, got {self.detectors!r}")
        if self.prefilter_hz is not None and not self.prefilter_hz > 0:
            raise ParameterError(f"prefilter_hz must be > 0 or None, got {self.prefilter_hz!r}")
        if self.refine_window_s is not None and not self.refine_window_s > 0:
            raise ParameterError(f"refine_window_s must be > 0 or None, got {self.refine_window_s!r}")
        if not (math.isfinite(self.shadow_history_s) and self.shadow_history_s >= 0):
            raise ParameterError(f"shadow_history_s must be >= 0, got {self.shadow_history_s!r}")
        if not (math.isfinite(self.revert_min_snr) and self.revert_min_snr > 0):
            raise ParameterError(f"revert_min_snr must be > 0, got {self.revert_min_snr!r}")
        if not 0 < self.refine_tolerance < 1:
            raise ParameterError(f"refine_tolerance must be in (0, 1), got {self.refine_tolerance!r}")
        if len(self.noise_scale) != 3 or not all(s > 0 for s in self.noise_scale):
            raise ParameterError(f"noise_scale must be three positive numbers, got {self.noise_scale!r}")


@dataclass(frozen=True)
class FitRecord:
    """One identification: the time (s), the poles (s, rad/s), their damping, the identifier's ``confident``
    flags, which lie in the critical region, and which the regulator accepts as candidates (in the region,
    above its SNR threshold, and stable if it requires that; none after a latched swap)."""

    time_s: float
    s: np.ndarray
    damping: np.ndarray
    confident: np.ndarray
    in_region: np.ndarray
    order: int
    snr: np.ndarray
    candidate: np.ndarray
    detector: int = 0


class _SosFilter:
    """Causal second-order-section filter, one sample at a time, several channels (direct form II T)."""

    def __init__(self, sos: np.ndarray, n_channels: int) -> None:
        self.sos = sos
        self.n = n_channels
        self.reset()

    def reset(self) -> None:
        self.z = np.zeros((self.sos.shape[0], 2, self.n))

    def __call__(self, x: np.ndarray) -> np.ndarray:
        for i, (b0, b1, b2, _, a1, a2) in enumerate(self.sos):
            z = self.z[i]
            y = b0 * x + z[0]
            z[0] = b1 * x - a1 * y + z[1]
            z[1] = b2 * x - a2 * y
            x = y
        return x


class InnovationGate:
    """Marks unmeasured disturbances from a running estimator's innovations (see the module notes).

    A sample is gated when any channel's innovation exceeds ``gate`` running standard deviations, and for
    ``hold_s`` after the last exceedance; the running variance (time constant ``time_constant_s``) is
    learnt for half a second first and updated only while the gate is open.

    With ``max_s`` one closure lasts at most that long from its first exceedance: an impulse is over by
    then, and innovations that stay large are the unmodelled payload mode itself (a released pendulum
    swinging under the rigid-payload estimator), which is what the identifier must see. The gate then
    stays open until the innovations have been below the threshold for ``hold_s`` (re-armed).

    ``saturated`` marks samples at which the motor is at its torque limit: they are gated too, and for
    ``hold_s`` after, whatever the innovations (the innovation test and its running variance go on as
    without it).
    """

    def __init__(self, *, dt: float, gate: float, hold_s: float, time_constant_s: float,
                 max_s: float | None = None) -> None:
        if max_s is not None and not max_s > 0:
            raise ParameterError(f"max_s must be > 0 or None, got {max_s!r}")
        self.dt, self.gate, self.hold_s, self.time_constant_s, self.max_s = dt, gate, hold_s, time_constant_s, max_s
        self.reset()

    def reset(self) -> None:
        self._var: np.ndarray | None = None
        self._n = 0
        self._until = -math.inf
        self._start = -math.inf
        self._armed = True
        self._quiet_since = math.inf
        self._saturated_until = -math.inf

    def saturated(self, u: float, limit: float, t: float) -> None:
        """If the torque ``u`` is at ``limit``, gate every sample before ``t + hold_s``."""
        if at_torque_limit(u, limit):
            self._saturated_until = t + self.hold_s

    def __call__(self, nu: np.ndarray, t: float) -> tuple[bool, dict | None]:
        """(gated, a 'disturbance' event if one starts at time ``t``) for the innovation ``nu`` (NaN = dropped)."""
        gated, event = self._innovation(nu, t)
        return gated or t < self._saturated_until, event

    def check(self, nu: np.ndarray, t: float, events: list[dict]) -> bool:
        """``self(nu, t)``, appending the 'disturbance' event (if one starts) to ``events``: True if gated."""
        gated, event = self(nu, t)
        if event is not None:
            events.append(event)
        return gated

    def _innovation(self, nu: np.ndarray, t: float) -> tuple[bool, dict | None]:
        ok = np.isfinite(nu)
        if self._var is None:
            self._var = np.where(ok, nu * nu, 0.0)
            self._n = 1
            return False, None
        event = None
        warm = self._n * self.dt < 0.5  # half a second to learn the innovation level
        z2 = np.where(ok, nu * nu / np.maximum(self._var, 1e-300), 0.0)
        exceeds = not warm and np.max(z2) > self.gate**2
        if exceeds:
            self._quiet_since = math.inf
        elif self._quiet_since == math.inf:
            self._quiet_since = t  # the first quiet sample after an exceedance
        if t - self._quiet_since >= self.hold_s - 1e-12:
            self._armed = True
        if exceeds and self._armed:
            if t >= self._until:
                event = {"time_s": t, "kind": "disturbance", "innovation_sigma": float(np.sqrt(z2.max()))}
                self._start = t
            self._until = t + self.hold_s
            if self.max_s is not None and self._until > self._start + self.max_s:
                self._until = self._start + self.max_s
                self._armed = False  # the closure has lasted max_s: open, and wait for quiet innovations
        if t < self._until:
            return True, event
        if exceeds:
            return False, event  # disarmed and still exceeding: open, but do not learn this as noise
        alpha = 1.0 / max(1.0, min(self._n, self.time_constant_s / self.dt))
        self._var = np.where(ok, (1 - alpha) * self._var + alpha * nu * nu, self._var)
        self._n += 1
        return False, event


@dataclass
class _Candidate:
    time_s: float
    s: complex
    damping: float
    snr: float


class SelfTuningRegulator(SwitchingController):
    """The adaptive controller: nominal LQG + ESPRIT modal tracker + critical-region test + controller bank.

    Follows the controller protocol (``dt``, ``reset()``, ``step(y, r) -> torque``), so it runs inside
    ``flexarm.sim`` or in a user's own loop.

    Parameters
    ----------
    apparatus : Apparatus
        The arm the controllers are designed for (its control rate, sensors and torque limit).
    settings : RegulatorSettings, optional
    locus : PayloadLocus, optional
        Figure 4 for this apparatus (computed if not given; about 1 s).
    bank : ControllerBank, optional
        The bank of pendulum controllers (default grid 1.2–2.5 Hz by 0.1 Hz, designed on first use).
    nominal : LQGDesign, optional
        The rigid-payload design (default ``nominal_design(apparatus)``).
    slew_duration_s : float, default 3.0
    name : str, default 'adaptive'

    Attributes
    ----------
    events : list of dict
        Decisions so far (kind 'disturbance', 'detect', 'swap', 'revert', 'fallback'), each with ``time_s``
        and its evidence; ``drain_events()`` returns and clears the new ones.
    history : list of FitRecord
        Every identification (for Figure 5).
    active_name : str
        The controller in use.
    """

    def __init__(self, apparatus: Apparatus, *, settings: RegulatorSettings | None = None,
                 locus: PayloadLocus | None = None, bank: ControllerBank | None = None,
                 nominal: LQGDesign | None = None, slew_duration_s: float = 3.0, name: str = "adaptive") -> None:
        if not isinstance(apparatus, Apparatus):
            raise ParameterError(f"apparatus must be an Apparatus, got {type(apparatus).__name__}")
        self.apparatus = apparatus
        self.settings = RegulatorSettings() if settings is None else settings
        self.nominal_design = nominal_design(apparatus) if nominal is None else nominal
        self.locus = payload_locus(apparatus, design=self.nominal_design) if locus is None else locus
        self.bank = ControllerBank(apparatus) if bank is None else bank
        self.name = name
        self.dt = apparatus.timing.dt
        self.torque_limit = apparatus.hub.torque_limit_n_m
        self.slew_duration_s = float(slew_duration_s)
        st = self.settings
        self._id_dt = self.dt * st.decimation
        self._n_inputs = 1 if st.use_reference_input else 0
        self._trackers: list[ModalTracker] = []
        everies = [st.every if det.every is None else det.every for det in st.detectors]
        period = math.lcm(*everies)
        used: set[int] = set()  # residues (mod period) of the decimated samples at which some detector fits
        for det, every in zip(st.detectors, everies, strict=True):
            window, minimum = self._window_samples(det.window_s, det.block_rows, "window_s")
            first = (window if det.first_fit_s is None
                     else min(window, max(minimum, round(det.first_fit_s / self._id_dt))))
            # Fits of different detectors on different samples (the real-time budget of one step): shift the
            # first fit (and the window with it, when they coincide) until its residues are free.
            for _ in range(period):
                mine = {(first - 1 + j * every) % period for j in range(period // every)}
                if not mine & used:
                    break
                window, first = (window + 1, first + 1) if first == window else (window, first + 1)
            used |= {(first - 1 + j * every) % period for j in range(period // every)}
            self._trackers.append(ModalTracker(dt=self._id_dt, window=window, block_rows=det.block_rows, n_outputs=3,
                                               n_inputs=self._n_inputs, every=every, first_fit=first,
                                               max_order=det.max_order, freq_tol=st.freq_tol,
                                               damping_tol=st.damping_tol, stabilise=st.require_stable,
                                               split=st.split_fits, order_rule=st.order_rule))
        self._refiner: ModalTracker | None = None
        if st.refine_window_s is not None:
            window, minimum = self._window_samples(st.refine_window_s, st.refine_block_rows, "refine_window_s")
            self._refiner = ModalTracker(dt=self._id_dt, window=window, block_rows=st.refine_block_rows, n_outputs=3,
                                         n_inputs=self._n_inputs, every=None, first_fit=minimum,
                                         freq_tol=st.freq_tol, damping_tol=st.damping_tol, stabilise=False,
                                         order_rule=st.order_rule)
        if st.prefilter_hz is not None and st.prefilter_hz >= 0.5 / self.dt:
            raise ParameterError(f"prefilter_hz must be below the control Nyquist {0.5 / self.dt:g} Hz")
        sos = (scipy.signal.butter(st.prefilter_order, st.prefilter_hz, fs=1.0 / self.dt, output="sos")
               if st.prefilter_hz is not None else np.array([[1.0, 0, 0, 1.0, 0, 0]]))
        self._filter = _SosFilter(sos, 3 + self._n_inputs)
        self._scale = 1.0 / np.asarray(st.noise_scale, dtype=float)
        r_c = apparatus.hub.radius_m + apparatus.beam.length_m + apparatus.pad.cg_offset_m
        self._ref_gain = np.array([1.0, r_c, 1.0])  # rigid-body outputs per radian of reference
        self._n_history = round(st.shadow_history_s / self.dt)
        self._n_fallback = (0 if st.fallback_window_s is None
                            else max(1, round(st.fallback_window_s / self.dt)))
        self._at_limit = np.zeros(max(1, self._n_fallback), dtype=bool)  # of the last samples, since the swap
        n_x = self.nominal_design.model.n_states
        self._hist_x = np.zeros((self._n_history, n_x))  # the nominal's estimate before each step
        self._hist_y = np.zeros((self._n_history, 3))
        self._hist_u = np.zeros(self._n_history)
        self._disturbance_gate = InnovationGate(dt=self.dt, gate=st.disturbance_gate, hold_s=st.gate_hold_s,
                                                time_constant_s=st.innovation_time_constant_s,
                                                max_s=st.gate_max_s)
        self.reset()

    def _window_samples(self, window_s: float, block_rows: int, name: str) -> tuple[int, int]:
        """(identification samples in ``window_s``, the fewest that ``block_rows`` block rows need)."""
        window = round(window_s / self._id_dt)
        minimum = (self._n_inputs + 3) * block_rows + block_rows - 1
        if window < minimum:
            raise ParameterError(f"{name} = {window_s} s gives {window} identification samples, fewer than the "
                                 f"{minimum} that {block_rows} block rows need (identification at "
                                 f"{1.0 / self._id_dt:g} Hz: the control rate / decimation "
                                 f"{self.settings.decimation}); lengthen the window, lower the decimation or "
                                 "use fewer block rows")
        return window, minimum

    # -- protocol ------------------------------------------------------------------------------------------
    def reset(self) -> None:
        self._active = LQGController(self.nominal_design, torque_limit=self.torque_limit,
                                     slew_duration_s=self.slew_duration_s, name="nominal")
        self._blend = TorqueBlend()
        self._shadow: LQGController | None = None  # the candidate bank controller, run without acting
        self._shadow_f: float | None = None
        self._forget_loop()
        self._held = np.full(3 + self._n_inputs, np.nan)  # the identifier's last finite sample, per channel
        self._gap = np.zeros(3 + self._n_inputs, dtype=int)  # consecutive dropped samples, per channel
        self._k = 0
        self._candidates: list[list[_Candidate]] = [[] for _ in self._trackers]
        self.events: list[dict] = []
        self._undrained = 0
        self._disturbance_gate.reset()
        self._fed_t = 0.0  # time of the last sample given to the trackers
        self._hold_until = -math.inf  # no swap before this time (set by a fallback)
        self._n_fallbacks = 0  # fallbacks since the doubling of the hold was last forgotten
        self.history: list[FitRecord] = []
        self.swapped_frequency_hz: float | None = None
        self.t = 0.0

    def step(self, y: np.ndarray, r: float = 0.0) -> float:
        """Torque (N·m) for this sample from measurements y = [hub angle, payload position, yaw] and set point r."""
        record = self._n_history > 0 and self._active.name == "nominal"
        x_before = self._active.estimate if record else None
        y, u = self._active_torque(y, r)
        if record:
            i = self._n_recorded % self._n_history
            self._hist_x[i], self._hist_y[i], self._hist_u[i] = x_before, y, u
            self._n_recorded += 1
        if self._shadow is not None:
            self._shadow.step(y, r)
            self._shadow.correct_last_input(u)  # its estimator sees the torque really applied
        if self.settings.gate_saturation:
            self._disturbance_gate.saturated(u, self.torque_limit, (self._k + 1) * self.dt)
        if self._n_fallback and self._active.name != "nominal" and self._watch_saturation(u):
            pass  # fell back: this sample belongs to the old loop, and the trackers have just been reset
        elif self._k % self.settings.decimation == 0 or any(tr.pending for tr in self._trackers):
            with self._blas_limit():  # a sample for the trackers, or the second half of a fit
                self._identify(y, self._active.reference)
        else:
            self._identify(y, self._active.reference)
        self._k += 1
        self.t = self._k * self.dt
        return float(u)

    def _watch_saturation(self, u: float) -> bool:
        """Hand the loop back to the nominal controller if a bank controller keeps the motor at its limit
        (see ``RegulatorSettings.fallback_window_s``); True if it did."""
        st = self.settings
        self._at_limit[self._since_swap % self._n_fallback] = at_torque_limit(u, self.torque_limit)
        self._since_swap += 1
        last_hold = st.fallback_hold_s * 2.0 ** (self._n_fallbacks - 1)
        if self._n_fallbacks and self._since_swap * self.dt >= 10.0 * last_hold:
            self._n_fallbacks = 0  # this bank controller has done well for ten holds: forget the doubling
        if self._since_swap < self._n_fallback:
            return False
        fraction = float(np.mean(self._at_limit))
        if fraction < st.fallback_fraction:
            return False
        t = (self._k + 1) * self.dt
        hold = st.fallback_hold_s * 2.0 ** self._n_fallbacks
        self._n_fallbacks += 1
        self.events.append({"time_s": t, "kind": "fallback", "controller": "nominal",
                            "from_controller": self._active.name, "saturated_fraction": fraction,
                            "window_s": self._n_fallback * self.dt, "hold_s": hold})
        self._swap(self.nominal_design, "nominal")
        self.swapped_frequency_hz = None
        self._hold_until = t + hold
        return True

    # -- identification ------------------------------------------------------------------------------------
    def _blas_limit(self) -> contextlib.AbstractContextManager:
        return one_blas_thread(self.settings.blas_threads)

    def _identify(self, y: np.ndarray, reference: float) -> None:
        st = self.settings
        if self._complete_fits():
            return  # a swap: this sample belongs to the old loop
        gated = self._disturbance_gate.check(self._active.last_innovation, self._k * self.dt, self.events)
        e = (y - self._ref_gain * reference) * self._scale
        x = np.append(e, reference * self._scale[0]) if self._n_inputs else e
        x = self._bridge(x)
        if not np.all(np.isfinite(x)):
            # A gap longer than bridge_frames: hold the filter (its state stays finite) and tell the tracker
            # the sample is missing, so the Hankel columns that contain it are left out.
            if self._k % st.decimation == 0:
                self._feed(np.full(3, np.nan), np.full(self._n_inputs, np.nan))
            return
        xf = self._filter(x)
        if self._k % st.decimation == 0:
            if gated:
                self._feed(np.full(3, np.nan), np.full(self._n_inputs, np.nan))
            else:
                self._feed(xf[:3], xf[3:])

    def _bridge(self, x: np.ndarray) -> np.ndarray:
        """``x`` with the dropped channels of a short gap (``bridge_frames``) held at their last value."""
        ok = np.isfinite(x)
        self._gap = np.where(ok, 0, self._gap + 1)
        if ok.all():
            self._held = x
            return x
        bridged = ~ok & (self._gap <= self.settings.bridge_frames) & np.isfinite(self._held)
        x = np.where(bridged, self._held, x)
        self._held = np.where(np.isfinite(x), x, self._held)
        return x

    def _all_trackers(self) -> list[ModalTracker]:
        return self._trackers + ([self._refiner] if self._refiner is not None else [])

    def _feed(self, yk: np.ndarray, uk: np.ndarray) -> None:
        self._fed_t = self._k * self.dt
        if self._refiner is not None:
            self._refiner.update(yk, uk if self._n_inputs else None)  # fitted only at a decision
        for i, tracker in enumerate(self._trackers):
            fit = tracker.update(yk, uk if self._n_inputs else None)
            if fit is not None and self._take(i, fit):
                return  # this sample belongs to the old loop

    def _complete_fits(self) -> bool:
        """Finish the split fits prepared at the last identification sample; True if one led to a swap."""
        for i, tracker in enumerate(self._trackers):
            fit = tracker.complete() if tracker.pending else None
            if fit is not None and self._take(i, fit):
                return True
        return False

    def _take(self, i: int, fit: ModalFit) -> bool:
        """``_consider`` detector ``i``'s fit of the window fed last; True if it led to a swap, which resets
        every tracker (the other detectors' fits of this sample are then of the old loop's data)."""
        self._consider(i, fit, self._fed_t)
        return self._trackers[i].n_seen == 0

    def _consider(self, i: int, fit: ModalFit, t: float) -> None:
        """Take one fit, of the window ending at time ``t``, into detector ``i``'s confirmation.

        A fit of the same data as the detector's previous one (no valid column has entered its window since:
        every sample in between was gated or dropped) is no new evidence and is skipped.
        """
        added = self._trackers[i].columns_added
        if added == self._columns_seen[i]:
            return
        self._columns_seen[i] = added
        det = self.settings.detectors[i]
        candidates = self._candidates[i]
        inside = self.locus.region.contains(fit.s)
        ok = fit.confident if self.settings.require_stable else ~fit.near_nyquist
        nominal = self._active.name == "nominal"
        latched = not nominal and self.settings.policy == "latch"
        min_snr = det.min_snr if nominal else max(det.min_snr, self.settings.revert_min_snr)
        accepted = ok & (fit.snr >= min_snr) & (not latched)
        self.history.append(FitRecord(time_s=t, s=fit.s.copy(), damping=fit.damping.copy(),
                                      confident=fit.confident.copy(), in_region=inside.copy(), order=fit.order,
                                      snr=fit.snr.copy(), candidate=(accepted & inside).copy(), detector=i))
        if latched:
            return  # the fit is kept for Figure 5, and nothing is decided from it
        hits = np.nonzero(inside & accepted)[0]
        if hits.size == 0:
            candidates.clear()
            if not any(self._candidates):
                self._shadow = None
                self._shadow_f = None
            return
        j = hits[int(np.argmax(fit.snr[hits]))]
        cand = _Candidate(time_s=t, s=complex(fit.s[j]), damping=float(fit.damping[j]), snr=float(fit.snr[j]))
        if candidates:
            last = candidates[-1]
            if abs(cand.s.imag - last.s.imag) > det.confirm_tolerance * last.s.imag:
                candidates.clear()
        candidates.append(cand)
        if nominal:
            self._start_shadow(float(self.locus.lookup(cand.s)))
        if len(candidates) >= det.confirmations:
            self._decide(i, fit, t)

    def _decide(self, i: int, fit: ModalFit, t_window: float) -> None:
        nominal = self._active.name == "nominal"
        if nominal and self._k * self.dt < self._hold_until:
            return  # held after a fallback: the candidates stay, and a later confirmation decides
        cands = self._candidates[i][-self.settings.detectors[i].confirmations:]
        s_hat = complex(np.median([c.s.real for c in cands]), np.median([c.s.imag for c in cands]))
        refined = False
        if nominal and self.settings.detectors[i].block_rows < self.settings.refine_block_rows:
            s_hat, refined = self._refine(s_hat)  # the frequency matters only for a swap
        t = self._k * self.dt
        window_s = self._trackers[i].window * self._id_dt
        evidence = {
            "pole_re": s_hat.real, "pole_im": s_hat.imag, "damped_frequency_hz": s_hat.imag / (2 * math.pi),
            "damping": -s_hat.real / abs(s_hat), "snr": min(c.snr for c in cands),
            "window_start_s": t_window - window_s, "window_end_s": t_window, "order": fit.order,
            "confirming_fit_times_s": [c.time_s for c in cands], "detector": i, "refined": refined,
        }
        for c in self._candidates:
            c.clear()
        if nominal:
            f_hat = float(self.locus.lookup(s_hat))
            self.events.append({"time_s": t, "kind": "detect", "identified_frequency_hz": f_hat, **evidence})
            f_grid, design = self.bank.nearest(f_hat)
            shadow = self._shadow if self._shadow_f == f_grid else None
            self._swap(design, f"bank {f_grid:.1f} Hz", warm=shadow)
            self.swapped_frequency_hz = f_hat
            self.events.append({"time_s": t, "kind": "swap", "identified_frequency_hz": f_hat,
                                "grid_frequency_hz": f_grid, "controller": self._active.name})
        else:  # policy 'reidentify' (a latched regulator decides nothing after its swap)
            self.events.append({"time_s": t, "kind": "revert", "controller": "nominal", **evidence})
            self._swap(self.nominal_design, "nominal")
            self.swapped_frequency_hz = None

    def _refine(self, s_hat: complex) -> tuple[complex, bool]:
        """The detected pole from the refinement fit, if it shows it (see ``RegulatorSettings.refine_window_s``)."""
        if self._refiner is None:
            return s_hat, False
        fit = self._refiner.fit()
        if fit is None:
            return s_hat, False
        near = (self.locus.region.contains(fit.s)
                & (np.abs(fit.s.imag / s_hat.imag - 1.0) < self.settings.refine_tolerance))
        if not near.any():
            return s_hat, False
        j = np.nonzero(near)[0][int(np.argmax(fit.snr[near]))]
        return complex(fit.s[j]), True

    def _start_shadow(self, f_hat: float) -> None:
        """Run the bank controller nearest to ``f_hat`` in the background (estimator only) from now on.

        While a candidate is being confirmed, the candidate controller's estimator runs on the same
        measurements and applied torques, so that at the swap it already knows the pendulum's swing. It
        starts from the nominal estimate of ``shadow_history_s`` ago, mapped through the physical
        coordinates, and catches up over the recorded samples since (``LQGController.estimate_from``).
        """
        f_grid, design = self.bank.nearest(f_hat)
        if self._shadow is not None and self._shadow_f == f_grid:
            return
        shadow = LQGController(design, torque_limit=self.torque_limit, slew_duration_s=self.slew_duration_s,
                               name=f"bank {f_grid:.1f} Hz")
        shadow.set_tracking_state(self._active.tracking_state())
        n = min(self._n_recorded, self._n_history)
        if n:
            idx = (self._n_recorded - n + np.arange(n)) % self._n_history  # oldest first
            x0 = _map_estimate(self._active.design.model, self._hist_x[idx[0]], design.model)
            shadow.estimate_from(x0, self._hist_y[idx], self._hist_u[idx])
        else:
            shadow.set_estimate(_transfer_estimate(self._active, shadow))
        self._shadow, self._shadow_f = shadow, f_grid

    def _swap(self, design: LQGDesign, name: str, warm: LQGController | None = None) -> None:
        old = self._active
        if warm is not None:
            new = warm  # its estimator has been running on the loop's data since the first candidate
        else:
            new = LQGController(design, torque_limit=self.torque_limit, slew_duration_s=self.slew_duration_s,
                                name=name)
            new.set_tracking_state(old.tracking_state())
            new.set_estimate(_transfer_estimate(old, new))
        self._shadow, self._shadow_f = None, None
        self._blend.start(old, self.settings.blend_samples)
        self._active = new
        self._forget_loop()

    def _forget_loop(self) -> None:
        """Start the identification and the loop's bookkeeping afresh (at a reset, and at a swap: the windows,
        the prefilter and the recorded estimates hold data of the old loop)."""
        for tracker in self._all_trackers():
            tracker.reset()
        self._filter.reset()
        self._columns_seen = [-1] * len(self._trackers)  # columns_added of each detector's last fit
        self._n_recorded = 0  # samples recorded in the _hist_* rings since the start or the last swap
        self._at_limit[:] = False  # the fallback's window of torques at the limit, since the swap
        self._since_swap = 0


def _transfer_estimate(old: LQGController, new: LQGController) -> np.ndarray:
    """Map the old estimate to the new design's coordinates through the physical coordinates.

    The arm's modal coordinates of the new model are fitted (least squares) to the old estimate's hub
    angle, payload position and yaw and their rates; the new model's pendulum coordinates start at zero;
    the vision delay states (same meaning in every design) are copied.
    """
    return _map_estimate(old.design.model, old.estimate, new.design.model)


def _map_estimate(mo, x_old: np.ndarray, mn) -> np.ndarray:
    """``_transfer_estimate`` for an estimate ``x_old`` of design model ``mo``, into design model ``mn``."""
    phys = mo.physical @ x_old
    x = np.zeros(mn.n_states)
    names = mn.state_names[: mn.n_modal]
    arm = [i for i, nm in enumerate(names) if "pendulum" not in nm]
    sol, *_ = np.linalg.lstsq(mn.physical[:, arm], phys, rcond=None)
    x[arm] = sol
    nd_old, nd_new = mo.n_states - mo.n_modal, mn.n_states - mn.n_modal
    if nd_old == nd_new and nd_new > 0:
        x[mn.n_modal:] = x_old[mo.n_modal:]
    return x

