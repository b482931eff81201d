"""Linear closed-loop analysis: an LQG design against a linearised truth model (Figure 4, spillover).

The truth model is the continuous linearisation of ``flexarm.plant`` with ``n_modes`` beam modes, sampled
with a ZOH at the control rate, with the vision latency of the apparatus; the controller is the predictor
LQG (u_k = −K x̂_k). The closed-loop state is [x_truth, vision delay chain, x̂].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from ..params import Apparatus, Payload
from ..plant.linear import linearize
from ..poles import s_from_z
from .design import LQGDesign

__all__ = ["ClosedLoop", "closed_loop", "s_from_z"]


@dataclass(frozen=True, eq=False)
class ClosedLoop:
    """Discrete closed-loop matrix and its eigen-decomposition.

    Attributes
    ----------
    A : ndarray, shape (n, n)
    z : ndarray, shape (n,)          discrete eigenvalues
    s : ndarray, shape (n,)          ln z / dt, rad/s
    vectors : ndarray, shape (n, n)  right eigenvectors (columns)
    n_truth : int                    truth states (first in the closed-loop state)
    phi_index : int or None          index of the truth pendulum angle (None if locked or rigid)
    pad_index : ndarray              row vector of the truth payload position output
    dt : float
    """

    A: np.ndarray
    z: np.ndarray
    s: np.ndarray
    vectors: np.ndarray
    n_truth: int
    phi_index: int | None
    pad_row: np.ndarray
    dt: float

    @property
    def stable(self) -> bool:
        return bool(np.max(np.abs(self.z)) < 1.0)

    def pendulum_participation(self) -> np.ndarray:
        """|phi| / (|phi| + |y_P| / 1 m) of each eigenvector: near 1 for a pendulum-dominated mode."""
        if self.phi_index is None:
            return np.zeros(self.z.size)
        v = self.vectors[: self.n_truth]
        phi = np.abs(v[self.phi_index])
        pad = np.abs(self.pad_row @ v)
        return phi / (phi + pad + 1e-300)


def closed_loop(design: LQGDesign, apparatus: Apparatus, payload: Payload, *, n_modes: int = 6) -> ClosedLoop:
    """The closed loop of ``design`` with the linearised truth of ``apparatus`` carrying ``payload``."""
    lin = linearize(apparatus, payload, n_modes=n_modes)
    dt = design.model.dt
    nt = lin.n_states
    aug = np.zeros((nt + 1, nt + 1))
    aug[:nt, :nt] = lin.A
    aug[:nt, nt] = lin.B[:, 0]
    e = scipy.linalg.expm(aug * dt)
    ad, bd = e[:nt, :nt], e[:nt, nt]
    lat = apparatus.sensors.vision_latency_frames
    nd = 2 * lat
    m = design.model
    nc = m.n_states
    rate = design.rate_state
    n = nt + nd + nc + (1 if rate else 0)
    a = np.zeros((n, n))
    a[:nt, :nt] = ad
    # the torque as a function of the closed-loop state: u_k = −K_x x̂_k (+ (1 − K_u) u_{k−1})
    u_row = np.zeros(n)
    u_row[nt + nd: nt + nd + nc] = -design.K[0, :nc]
    if rate:
        u_row[n - 1] = 1.0 - design.K[0, nc]
    a[:nt, :] += np.outer(bd, u_row)
    c_vis = lin.C[1:3]
    # measured outputs as a function of the closed-loop state
    c_meas = np.zeros((3, n))
    c_meas[0, :nt] = lin.C[0]
    if lat > 0:
        a[nt: nt + 2, :nt] = c_vis
        for s in range(1, lat):
            i = nt + 2 * s
            a[i: i + 2, i - 2: i] = np.eye(2)
        c_meas[1:, nt + nd - 2: nt + nd] = np.eye(2)
    else:
        c_meas[1:, :nt] = c_vis
    ic = slice(nt + nd, nt + nd + nc)
    a[ic, ic] = m.A - design.L @ m.C
    a[ic, :] += np.outer(m.B[:, 0], u_row) + design.L @ c_meas
    if rate:
        a[n - 1, :] = u_row
    z, vec = np.linalg.eig(a)
    phi_index = (nt // 2 - 1) if payload.is_dynamic else None
    pad_row = np.zeros(nt)
    pad_row[:] = lin.C[1]
    return ClosedLoop(A=a, z=z, s=s_from_z(z, dt), vectors=vec, n_truth=nt, phi_index=phi_index,
                      pad_row=pad_row, dt=dt)
