"""One truth plant under a design (``flexarm.control.robustness``): the truth sampled as the controller sees it
(``discrete_truth``), the LQG as a discrete system (``controller_statespace``), their closed loop, and its
check (``check_plant``, ``PlantCheck``): spectral radius, least decay off the payload branch, the branch."""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from ..params import Apparatus, Payload
from ..plant.linear import linearize
from ..poles import s_from_z
from .design import LQGDesign

__all__ = ["PlantCheck", "check_plant", "controller_statespace", "discrete_truth"]


@functools.lru_cache(maxsize=4096)
def _sampled_arm(beam, hub, pad, pendulum, timing, payload: Payload, dt: float, n_modes: int):
    """The zero-order-hold sample of the linear arm (no sensors: their latency is a delay chain appended by
    ``discrete_truth``): (e, C, energy), e = expm([[A, B_u], [0, 0]] dt). Keyed by the sections the plant
    depends on, so that the plants of a set that differ only in latency share one matrix exponential."""
    lin = linearize(Apparatus(beam=beam, hub=hub, pad=pad, pendulum=pendulum, timing=timing), payload,
                    n_modes=n_modes)
    nt = lin.n_states
    aug = np.zeros((nt + 1, nt + 1))
    aug[:nt, :nt] = lin.A
    aug[:nt, nt] = lin.B[:, 0]
    e = scipy.linalg.expm(aug * dt)
    energy = None
    if payload.is_dynamic:
        model = lin.model
        stiff = model.stiffness.copy()
        stiff[-1, -1] = model.gravity_moment
        energy = (math.sqrt(model.gravity_moment), scipy.linalg.block_diag(stiff, model.mass_matrix(0.0)))
    return e, lin.C[:3].copy(), energy


@functools.lru_cache(maxsize=4096)
def discrete_truth(apparatus: Apparatus, payload: Payload, dt: float, *, n_modes: int = 6
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    """The truth as the controller sees it: (A, B, C, pendulum_energy), discrete at ``dt``.

    A (n, n), B (n,) the torque input, C (3, n) the measured [hub angle, payload position, payload yaw]
    with the apparatus's vision latency as a delay chain appended to the state. ``pendulum_energy`` is None
    without a free pendulum; with one, (E_phi, E) of shape (n_q,), (2 n_q, 2 n_q): the pendulum's gravity
    stiffness row and the energy matrix blkdiag(K, M) of the truth's [q, q̇], so that a mode shape v has the
    share |E_phi v|² / (v* E v) of its energy in the pendulum's own potential (``_branch_index``).
    """
    ap = apparatus
    e, c_lin, energy = _sampled_arm(ap.beam, ap.hub, ap.pad, ap.pendulum, ap.timing, payload, float(dt), n_modes)
    nt = e.shape[0] - 1
    lat = apparatus.sensors.vision_latency_frames
    n = nt + 2 * lat
    a = np.zeros((n, n))
    a[:nt, :nt] = e[:nt, :nt]
    b = np.zeros(n)
    b[:nt] = e[:nt, nt]
    c = np.zeros((3, n))
    c[0, :nt] = c_lin[0]
    if lat > 0:
        a[nt: nt + 2, :nt] = c_lin[1:3]
        for s in range(1, lat):
            i = nt + 2 * s
            a[i: i + 2, i - 2: i] = np.eye(2)
        c[1:, n - 2:] = np.eye(2)
    else:
        c[1:, :nt] = c_lin[1:3]
    for arr in (a, b, c):
        arr.setflags(write=False)
    return a, b, c, energy


def controller_statespace(design: LQGDesign) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The predictor LQG as a discrete system from the measurements y (3) to the torque u: (A_c, B_c, C_c).

    Without a rate state, xc = x̂: x̂+ = (A − B K − L C) x̂ + L y, u = −K x̂. With one (``r_rate``),
    xc = [x̂; u_{k−1}] and u_k = −K_x x̂ + (1 − k_u) u_{k−1} (``LQGController.step``).
    """
    m = design.model
    n = m.n_states
    kx = design.K[0, :n]
    if design.rate_state:
        ku = 1.0 - float(design.K[0, n])
        c_c = np.concatenate([-kx, [ku]])[None, :]
        a_c = np.zeros((n + 1, n + 1))
        a_c[:n, :n] = m.A - design.L @ m.C
        a_c[:n] += np.outer(m.B[:, 0], c_c[0])
        a_c[n] = c_c[0]
        b_c = np.vstack([design.L, np.zeros((1, 3))])
    else:
        c_c = -kx[None, :]
        a_c = m.A - design.L @ m.C + m.B @ c_c
        b_c = design.L.copy()
    return a_c, b_c, c_c


def _closed(a_p, b_p, c_p, a_c, b_c, c_c) -> np.ndarray:
    """[x_p; xc] of the loop u = C_c xc, y = C_p x_p."""
    n_p, n_c = a_p.shape[0], a_c.shape[0]
    a = np.zeros((n_p + n_c, n_p + n_c))
    a[:n_p, :n_p] = a_p
    a[:n_p, n_p:] = np.outer(b_p, c_c[0])
    a[n_p:, :n_p] = b_c @ c_p
    a[n_p:, n_p:] = a_c
    return a


@dataclass(frozen=True, eq=False)
class PlantCheck:
    """One plant of the set under the design.

    Attributes
    ----------
    point : dict             the plant's errors (``UncertaintySet.points``)
    payload : Payload
    spectral_radius : float  max |z| of the closed loop
    least_sigma : float      the largest Re s (1/s) of every pole except the payload branch
    least_sigma_hz : float   the frequency (Hz) of that pole
    branch : complex or None the payload branch's pole s (rad/s), for a free pendulum
    branch_in_region : bool or None
    other_in_region : bool   some pole other than the branch lies in the region (False without a region)
    poles : ndarray          the closed-loop poles s with Im s >= 0 and |s| < 2 pi · 30 Hz (rad/s), for figures
    """

    point: dict
    payload: Payload
    spectral_radius: float
    least_sigma: float
    least_sigma_hz: float
    branch: complex | None
    branch_in_region: bool | None
    other_in_region: bool
    poles: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0, dtype=complex))


def _branch_index(a: np.ndarray, z: np.ndarray, s: np.ndarray, energy: tuple) -> int:
    """The payload branch: of the poles 0 < Im s < 2 pi · 10 Hz, the one whose mode shape holds the largest
    share of its energy in the pendulum's own gravity potential, k_phi |phi|² / (q* K q + q̇* M q̇).

    (A share, not the participation |phi| / (|phi| + |y_P|): above its own frequency a short pendulum's bob
    stays put while the pad moves, so phi is large in every fast pad mode; its potential energy is not.)
    The mode shapes of those few poles only, by two steps of inverse iteration on the closed-loop matrix.
    """
    root_k, e = energy
    n = e.shape[0]
    cand = np.nonzero((s.imag > 0) & (s.imag < 2 * np.pi * 10.0))[0]
    eye = np.eye(a.shape[0])
    share = np.empty(cand.size)
    for k, i in enumerate(cand):
        shifted = a - (z[i] * (1 + 1e-10) + 1e-13) * eye
        v = np.ones(a.shape[0], dtype=complex)
        for _ in range(2):
            v = np.linalg.solve(shifted, v)
            v /= np.linalg.norm(v)
        q = v[:n]
        share[k] = (root_k * abs(q[n // 2 - 1])) ** 2 / max(float(np.real(q.conj() @ e @ q)), 1e-300)
    return int(cand[np.argmax(share)])


def check_plant(design: LQGDesign, truth: Apparatus, payload: Payload, *, n_modes: int = 6, region=None,
                point: dict | None = None, controller: tuple | None = None, poles: bool = False):
    """The closed loop of ``design`` with one truth plant (see ``robustness``): a ``PlantCheck``, or with
    ``poles`` the pair (``PlantCheck``, every closed-loop pole s, rad/s)."""
    dt = design.model.dt
    a_p, b_p, c_p, energy = discrete_truth(truth, payload, dt, n_modes=n_modes)
    a_c, b_c, c_c = controller_statespace(design) if controller is None else controller
    a = _closed(a_p, b_p, c_p, a_c, b_c, c_c)
    z = np.linalg.eigvals(a)
    zc = z.astype(complex)
    s = s_from_z(zc, dt)
    keep = np.ones(z.size, dtype=bool)
    branch = None
    b_in = None
    if energy is not None:
        i = _branch_index(a, zc, s, energy)
        branch = complex(s[i])
        keep[i] = False
        keep[np.argmin(np.abs(s - np.conj(s[i])))] = False  # its conjugate
        if region is not None:
            b_in = bool(region.contains(np.array([branch]))[0])
    j = int(np.argmax(np.where(keep, s.real, -np.inf)))
    other_in = bool(region is not None and np.any(region.contains(s[keep])))
    check = PlantCheck(point=dict(point or {}), payload=payload, spectral_radius=float(np.max(np.abs(z))),
                       least_sigma=float(s[j].real), least_sigma_hz=float(abs(s[j].imag) / (2 * np.pi)),
                       branch=branch, branch_in_region=b_in, other_in_region=other_in,
                       poles=s[(s.imag >= 0) & (np.abs(s) < 2 * np.pi * 30.0)])
    return (check, s) if poles else check


def _batched_checks(design: LQGDesign, truths: list[tuple[dict, Apparatus]], payload: Payload, n_modes: int,
                    controller: tuple) -> list[PlantCheck]:
    """``check_plant`` (without a region) on many plants at once: the closed loops of one size are stacked
    and solved by one batched eigen-decomposition, and the payload branch is found from the exact
    eigenvectors by ``_branch_index``'s energy share. Same checks, same order as ``truths``."""
    dt = design.model.dt
    a_c, b_c, c_c = controller
    loops = []
    for _, truth in truths:
        a_p, b_p, c_p, energy = discrete_truth(truth, payload, dt, n_modes=n_modes)
        loops.append((_closed(a_p, b_p, c_p, a_c, b_c, c_c), energy))
    out: list[PlantCheck | None] = [None] * len(loops)
    for size in sorted({a.shape[0] for a, _ in loops}):
        idx = [i for i, (a, _) in enumerate(loops) if a.shape[0] == size]
        stack = np.stack([loops[i][0] for i in idx])
        if payload.is_dynamic:
            zs, vs = np.linalg.eig(stack)
        else:
            zs, vs = np.linalg.eigvals(stack), None
        for k, i in enumerate(idx):
            z = zs[k].astype(complex)
            s = s_from_z(z, dt)
            keep = np.ones(z.size, dtype=bool)
            branch = None
            energy = loops[i][1]
            if energy is not None:
                root_k, e = energy
                n = e.shape[0]
                cand = np.nonzero((s.imag > 0) & (s.imag < 2 * np.pi * 10.0))[0]
                q = vs[k][:n, cand]
                pot = (root_k * np.abs(q[n // 2 - 1])) ** 2
                tot = np.maximum(np.real(np.einsum("ik,ij,jk->k", q.conj(), e, q)), 1e-300)
                ib = int(cand[np.argmax(pot / tot)])
                branch = complex(s[ib])
                keep[ib] = False
                keep[np.argmin(np.abs(s - np.conj(s[ib])))] = False  # its conjugate
            j = int(np.argmax(np.where(keep, s.real, -np.inf)))
            out[i] = PlantCheck(point=dict(truths[i][0]), payload=payload, spectral_radius=float(np.max(np.abs(z))),
                                least_sigma=float(s[j].real), least_sigma_hz=float(abs(s[j].imag) / (2 * np.pi)),
                                branch=branch, branch_in_region=None, other_in_region=False,
                                poles=s[(s.imag >= 0) & (np.abs(s) < 2 * np.pi * 30.0)])
    return out
