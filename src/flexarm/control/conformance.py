"""A conformance check that any flexarm controller can be run through (cf. Gymnasium's env checker).

The protocol (see ``flexarm.control.controller``): ``dt`` (s), ``reset()``, ``step(y, r) -> float``.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import FlexarmError

__all__ = ["ConformanceError", "check_controller"]


class ConformanceError(FlexarmError, AssertionError):
    """A controller does not follow the flexarm controller protocol."""


def _trace(controller, ys: np.ndarray, rs: np.ndarray) -> np.ndarray:
    out = np.empty(len(ys))
    for k, (y, r) in enumerate(zip(ys, rs, strict=True)):
        u = controller.step(y.copy(), float(r))
        if not isinstance(u, int | float) or isinstance(u, bool):
            raise ConformanceError(f"step() must return a float torque, got {type(u).__name__} at sample {k}")
        if not math.isfinite(u):
            raise ConformanceError(f"step() returned a non-finite torque {u!r} at sample {k}")
        out[k] = u
    return out


def check_controller(controller, *, n_steps: int = 240, seed: int = 0) -> None:
    """Run ``controller`` through the protocol checks; raise ``ConformanceError`` on the first failure.

    Checks: a positive finite ``dt``; ``step`` returns a finite float for plausible measurements with
    noise, a set-point change and dropped vision samples (NaN); ``reset()`` restores the initial behaviour
    exactly; two runs on the same inputs give the same torques (deterministic).
    """
    dt = getattr(controller, "dt", None)
    if not isinstance(dt, int | float) or not dt > 0 or not math.isfinite(dt):
        raise ConformanceError(f"controller.dt must be a positive finite number, got {dt!r}")
    for name in ("reset", "step"):
        if not callable(getattr(controller, name, None)):
            raise ConformanceError(f"controller has no callable {name}()")
    rng = np.random.default_rng(seed)
    t = np.arange(n_steps) * dt
    ys = np.column_stack([0.01 * np.sin(3 * t), 0.01 * np.sin(3 * t) + 0.002 * np.cos(11 * t), 0.01 * np.sin(3 * t)])
    ys += rng.normal(scale=[2e-4, 5e-4, 5e-3], size=ys.shape)
    ys[n_steps // 3, 1:] = np.nan  # a dropped vision frame
    ys[n_steps // 3 + 7, 1:] = np.nan
    rs = np.where(t >= t[n_steps // 2], 0.05, 0.0)  # a set-point change
    controller.reset()
    first = _trace(controller, ys, rs)
    controller.reset()
    second = _trace(controller, ys, rs)
    if not np.array_equal(first, second):
        k = int(np.nonzero(first != second)[0][0])
        raise ConformanceError(f"reset() did not restore the initial behaviour (or the controller is not "
                               f"deterministic): torques differ first at sample {k}: {first[k]!r} vs {second[k]!r}")
    if not np.any(first != 0.0):
        raise ConformanceError("the controller returned zero torque throughout a run with excitation")
