"""The project's one definition of a continuous pole from a discrete eigenvalue, and of its damping ratio.

design.md's convention: discrete eigenvalues z, continuous s = ln z / dt (rad/s), damping ζ = −Re s / |s|.
"""

from __future__ import annotations

import numpy as np

__all__ = ["damping_ratio", "s_from_z"]


def s_from_z(z, dt: float) -> np.ndarray:
    """Continuous poles s = ln z / dt (rad/s, complex, the shape of ``z``).

    The principal branch, with two conventions at its edges: a real z gives Im s = 0 or +π/dt (never −π/dt,
    the sign of a zero imaginary part notwithstanding), and z = 0 (a pure delay) gives the very negative real
    s = ln(tiny) / dt, finite, rather than −∞.
    """
    z = np.asarray(z, dtype=complex)
    real = np.where(z.real == 0.0, np.finfo(float).tiny, z.real) + 0j      # +0 imaginary part, not -0
    return np.log(np.where(z.imag == 0.0, real, z)) / dt


def damping_ratio(s) -> np.ndarray:
    """ζ = −Re s / |s| (dimensionless, the shape of ``s``): 1 for a decaying real pole, 0 on the imaginary
    axis, negative for a growing pole; at |s| = 0 (a pole at the origin, which neither decays nor grows)
    ζ = 0."""
    s = np.asarray(s, dtype=complex)
    mag = np.abs(s)
    return np.divide(-s.real, mag, out=np.zeros(mag.shape), where=mag > 0.0)
