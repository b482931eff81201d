"""The identifier's front end: from the loop's measurements to the samples that ESPRIT fits.

One sample per control period goes in (the measurements y = [hub angle, payload position, yaw] and the shaped
slew reference r_ref); one sample per ``decimation`` periods comes out:

- outputs: the tracking errors of the three sensors, e = y − [1, R_c, 1] · r_ref, each divided by its sensor
  noise level (``noise_scale``: no channel's units dominate the subspace);
- input (``use_reference_input``): the reference r_ref (the exogenous command), never the torque;
- a lost sensor frame (NaN) is held at its channel's last value for a gap of at most ``bridge_frames``
  control periods; a longer gap, or a sample the disturbance gate withholds, comes out as NaN (missing), and
  the tracker leaves out the Hankel columns that hold it;
- a causal Butterworth low-pass (``prefilter_hz``) and decimation: the arm modes at 17–20 Hz and above are
  removed before they can alias (physics.md §8), and the white sensor noise outside the pendulum band drops.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.signal

from ..errors import ParameterError
from ..params import Apparatus

__all__ = ["FrontEnd", "FrontEndSettings", "SosFilter"]


@dataclass(frozen=True)
class FrontEndSettings:
    """Settings of the identifier's front end (module notes).

    Attributes
    ----------
    decimation : int
        Identification rate = control rate / decimation.
    prefilter_hz : float or None
        Cut-off of the causal Butterworth low-pass applied before decimation (Hz; None: no filter).
    prefilter_order : int
        Order of that low-pass.
    noise_scale : tuple of 3 float
        Per-channel scaling of the identifier's outputs (rad, m, rad): about the sensor noise.
    use_reference_input : bool
        Give the identifier the shaped slew reference as its input (otherwise output-only).
    bridge_frames : int
        Longest gap of a channel's lost samples (control periods) bridged by holding its last value; 0: none.
    """

    decimation: int = 3
    prefilter_hz: float | None = 5.0
    prefilter_order: int = 4
    noise_scale: tuple[float, float, float] = (2e-4, 5e-4, 5e-3)
    use_reference_input: bool = True
    bridge_frames: int = 2

    def __post_init__(self) -> None:
        for name in ("decimation", "prefilter_order"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ParameterError(f"{name} must be a positive integer, got {v!r}")
        b = self.bridge_frames
        if isinstance(b, bool) or not isinstance(b, int) or b < 0:
            raise ParameterError(f"bridge_frames must be a non-negative integer, got {b!r}")
        if self.prefilter_hz is not None and not (math.isfinite(self.prefilter_hz) and self.prefilter_hz > 0):
            raise ParameterError(f"prefilter_hz must be > 0 or None, got {self.prefilter_hz!r}")
        if len(self.noise_scale) != 3 or not all(s > 0 for s in self.noise_scale):
            raise ParameterError(f"noise_scale must be three positive numbers, got {self.noise_scale!r}")

    @property
    def n_inputs(self) -> int:
        """Input channels given to the identifier (0 or 1)."""
        return 1 if self.use_reference_input else 0


class SosFilter:
    """Causal second-order-section filter, one sample at a time, several channels (direct form II T).

    Parameters
    ----------
    sos : ndarray, shape (n_sections, 6)
        As ``scipy.signal.butter(..., output='sos')`` returns.
    n_channels : int
    """

    def __init__(self, sos: np.ndarray, n_channels: int) -> None:
        self.sos = np.asarray(sos, dtype=float)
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


class FrontEnd:
    """The front end of the module notes, one control period at a time.

    Parameters
    ----------
    apparatus : Apparatus
        For the control period and the rigid-body gain R_c of the payload position.
    settings : FrontEndSettings
    """

    def __init__(self, apparatus: Apparatus, settings: FrontEndSettings) -> None:
        self.settings = settings
        dt = apparatus.timing.dt
        if settings.prefilter_hz is not None and settings.prefilter_hz >= 0.5 / dt:
            raise ParameterError(f"prefilter_hz must be below the control Nyquist {0.5 / dt:g} Hz, "
                                 f"got {settings.prefilter_hz!r}")
        sos = (scipy.signal.butter(settings.prefilter_order, settings.prefilter_hz, fs=1.0 / dt, output="sos")
               if settings.prefilter_hz is not None else np.array([[1.0, 0, 0, 1.0, 0, 0]]))
        self.n_inputs = settings.n_inputs
        self._filter = SosFilter(sos, 3 + self.n_inputs)
        self._scale = 1.0 / np.asarray(settings.noise_scale, dtype=float)
        r_c = apparatus.hub.radius_m + apparatus.beam.length_m + apparatus.pad.cg_offset_m
        self._ref_gain = np.array([1.0, r_c, 1.0])  # rigid-body outputs per radian of reference
        self._missing = (np.full(3, np.nan), np.full(self.n_inputs, np.nan))
        self.reset()

    def reset(self, *, filter_only: bool = False) -> None:
        """Forget the filter state (when the loop changes) and, unless ``filter_only``, the held samples."""
        self._filter.reset()
        if filter_only:
            return
        self._held = np.full(3 + self.n_inputs, np.nan)  # the last finite sample, per channel
        self._gap = np.zeros(3 + self.n_inputs, dtype=int)  # consecutive lost samples, per channel

    def __call__(self, k: int, y: np.ndarray, reference: float,
                 withheld: bool) -> tuple[np.ndarray, np.ndarray] | None:
        """The decimated sample (outputs (3,), inputs (n_inputs,)) of control period ``k``, or None between
        decimated samples; NaN where it is missing (a long gap) or ``withheld`` (gated)."""
        on_sample = k % self.settings.decimation == 0
        e = (y - self._ref_gain * reference) * self._scale
        x = np.append(e, reference * self._scale[0]) if self.n_inputs else e
        x = self._bridge(x)
        if not np.all(np.isfinite(x)):
            return self._missing if on_sample else None  # the filter holds its state, which stays finite
        xf = self._filter(x)
        if not on_sample:
            return None
        return self._missing if withheld else (xf[:3], xf[3:])

    def _bridge(self, x: np.ndarray) -> np.ndarray:
        ok = np.isfinite(x)
        self._gap = np.where(ok, 0, self._gap + 1)
        if ok.all():
            self._held = x
            return x
        bridged = ~ok & (self._gap <= self.settings.bridge_frames) & np.isfinite(self._held)
        x = np.where(bridged, self._held, x)
        self._held = np.where(np.isfinite(x), x, self._held)
        return x
