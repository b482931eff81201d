"""The design model of the LQG (physics.md §6.1): the reduced, discretised linear model of the arm with a
given payload that the controllers are designed on (``DesignModel``, ``design_model``)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

import control

from .._threads import single_blas_thread
from ..errors import ParameterError
from ..params import Apparatus, Payload
from ..plant.linear import linearize

PHYSICAL_NAMES = ("theta", "y_pad", "psi_pad", "theta_dot", "y_pad_dot", "psi_pad_dot")


@dataclass(frozen=True, eq=False)
class DesignModel:
    """A discrete-time design model with named modal states and the vision delay chain.

    Attributes
    ----------
    A : ndarray, shape (n, n)
    B : ndarray, shape (n, 1)
        Motor torque input (N·m).
    G : ndarray, shape (n, n_w)
        Process-noise inputs, in the order of ``noise_names``: torque (N·m), tip force (N), pivot torque
        (N·m; free pendulum only), then one unit modal force per flexible mode (``flex1``, ``flex2``, …:
        the direction in which an error of the beam's stiffness acts on the modal equations).
    C : ndarray, shape (3, n)
        Measured outputs [hub angle, payload tangential position (delayed), payload yaw (delayed)].
    C_pad, C_phi : ndarray, shape (n,)
        Current (undelayed) payload tangential position and pendulum angle (zero row for a rigid payload),
        for the regulator weights.
    physical : ndarray, shape (6, n)
        Map from the state to [theta, y_pad, psi_pad] and their rates (the basis-independent coordinates
        used for bumpless swaps between designs).
    dt : float
    n_modal : int
        Number of modal (position + rate) states before the delay chain.
    rigid_gain : float
        Φ_r[theta]: hub angle per unit rigid-body modal coordinate (mass-normalised, so the rigid-body
        inertia is 1 / rigid_gain²).
    modal_frequencies_hz : ndarray
        Undamped frequencies of the retained modes (0 for the rigid-body mode).
    payload : Payload
    state_names, noise_names : tuple of str
    """

    A: np.ndarray
    B: np.ndarray
    G: np.ndarray
    C: np.ndarray
    C_pad: np.ndarray
    C_phi: np.ndarray
    physical: np.ndarray
    dt: float
    n_modal: int
    rigid_gain: float
    modal_frequencies_hz: np.ndarray
    payload: Payload
    state_names: tuple[str, ...]
    noise_names: tuple[str, ...]

    @property
    def n_states(self) -> int:
        return self.A.shape[0]

    @property
    def rigid_inertia(self) -> float:
        """Rigid-body inertia about the hub, kg·m²."""
        return 1.0 / self.rigid_gain**2

    def to_control(self):
        """The model as a discrete python-control ``StateSpace`` (inputs: torque, then the noise inputs)."""
        return control.ss(self.A, np.hstack([self.B, self.G]), self.C, 0, self.dt,
                          states=list(self.state_names), inputs=["torque", *[f"w_{n}" for n in self.noise_names]],
                          outputs=["theta", "y_pad", "psi_pad"])


@single_blas_thread
def design_model(apparatus: Apparatus, payload: Payload, *, n_flexible: int = 2, n_basis_modes: int = 6,
                 latency_frames: int | None = None) -> DesignModel:
    """The discrete design model of physics.md §6.2 (rigid payload) or §7 (free pendulum).

    Parameters
    ----------
    apparatus, payload : the arm and what it carries (a locked pendulum is designed as locked at its angle).
    n_flexible : int, default 2
        Flexible arm modes kept (hub free: 17.40 and 40.67 Hz in R1).
    n_basis_modes : int, default 6
        Beam modes of the linear model the truncation starts from.
    latency_frames : int, optional
        Vision latency in samples (default: ``apparatus.sensors.vision_latency_frames``).
    """
    if isinstance(n_flexible, bool) or not isinstance(n_flexible, int) or n_flexible < 0:
        raise ParameterError(f"n_flexible must be a non-negative integer, got {n_flexible!r}")
    lat = apparatus.sensors.vision_latency_frames if latency_frames is None else latency_frames
    if isinstance(lat, bool) or not isinstance(lat, int) or lat < 0:
        raise ParameterError(f"latency_frames must be a non-negative integer, got {lat!r}")
    lin = linearize(apparatus, payload, n_modes=max(n_basis_modes, n_flexible + 1))
    model = lin.model
    nq = lin.n_states // 2
    keep = list(range(nq))
    dyn = payload.is_dynamic
    # Second-order matrices of the linearisation (recovered from A: M⁻¹K and M⁻¹C; M from the model).
    mass = model.mass_matrix(0.0) if dyn else model.locked_mass_matrix(payload.lock_angle_rad)
    stiff = -mass @ lin.A[nq:, :nq]
    damp = -mass @ lin.A[nq:, nq:]
    lam, phi = scipy.linalg.eigh(0.5 * (stiff + stiff.T), 0.5 * (mass + mass.T))
    order = np.argsort(lam)
    lam, phi = lam[order], phi[:, order]
    n_keep = 1 + (1 if dyn else 0) + n_flexible
    lam, phi = np.clip(lam[:n_keep], 0.0, None), phi[:, :n_keep]
    lam[0] = 0.0  # the rigid-body mode
    # Each mode's sign, fixed by the model and not by LAPACK (eigh may return −φ, and does under another
    # OpenBLAS kernel; the gains of a design, and of a design file, are in this basis): the rigid-body mode
    # turns the hub positively; every other mode moves the pad positively, or, where its pad motion is nil,
    # has its largest coordinate positive.
    pad = np.asarray(model.p_pad[keep], dtype=float)
    for i in range(phi.shape[1]):
        along = pad @ phi[:, i]
        if i == 0:
            flip = phi[0, 0] < 0
        elif abs(along) > 1e-8 * np.linalg.norm(pad) * np.linalg.norm(phi[:, i]):
            flip = along < 0
        else:
            flip = phi[int(np.argmax(np.abs(phi[:, i]))), i] < 0
        if flip:
            phi[:, i] *= -1.0
    # Modal second-order system: η̈ + Φᵀ C Φ η̇ + Λ η = Φᵀ F w
    c_modal = phi.T @ damp @ phi
    forces = np.zeros((nq, 3))
    forces[0, 0] = 1.0  # motor or disturbance torque at the hub
    forces[:, 1] = model.p_pad[keep]  # tangential force at the pad CG
    if dyn:
        forces[-1, 2] = 1.0  # disturbance torque about the pendulum pivot
    f_modal = phi.T @ forces
    n = n_keep
    a_c = np.zeros((2 * n, 2 * n))
    a_c[:n, n:] = np.eye(n)
    a_c[n:, :n] = -np.diag(lam)
    a_c[n:, n:] = -c_modal
    n_rigid = 1 + (1 if dyn else 0)
    b_c = np.zeros((2 * n, 3 + n_flexible))
    b_c[n:, :3] = f_modal
    b_c[n + n_rigid:, 3:] = np.eye(n_flexible)  # unit modal forces on the flexible modes
    # Physical outputs of the modal state.
    out_q = np.zeros((4, nq))
    out_q[0, 0] = 1.0
    out_q[1] = model.p_pad[keep]
    out_q[2] = model.g_yaw[keep]
    if dyn:
        out_q[3, -1] = 1.0
    out_modal = out_q @ phi  # (4, n)
    dt = apparatus.timing.dt
    # ZOH discretisation of [A_c, B_c] in one matrix exponential.
    n_in = b_c.shape[1]
    aug = np.zeros((2 * n + n_in, 2 * n + n_in))
    aug[: 2 * n, : 2 * n] = a_c
    aug[: 2 * n, 2 * n:] = b_c
    e = scipy.linalg.expm(aug * dt)
    a_d, b_d = e[: 2 * n, : 2 * n], e[: 2 * n, 2 * n:]
    # Vision delay chain: 2 channels × lat stages appended after the modal states.
    nd = 2 * lat
    nx = 2 * n + nd
    a = np.zeros((nx, nx))
    a[: 2 * n, : 2 * n] = a_d
    c_vis = np.zeros((2, nx))
    c_vis[:, :n] = out_modal[1:3]
    if lat > 0:
        a[2 * n: 2 * n + 2, :] = c_vis  # first stage takes the current vision outputs
        for s in range(1, lat):
            i = 2 * n + 2 * s
            a[i: i + 2, i - 2: i] = np.eye(2)
    b = np.zeros((nx, 1))
    b[: 2 * n, 0] = b_d[:, 0]
    base = [0, 1, 2] if dyn else [0, 1]
    g = np.zeros((nx, len(base) + n_flexible))
    g[: 2 * n] = b_d[:, base + list(range(3, n_in))]
    c = np.zeros((3, nx))
    c[0, :n] = out_modal[0]
    if lat > 0:
        c[1:, nx - 2: nx] = np.eye(2)
    else:
        c[1:] = c_vis
    c_pad = np.zeros(nx)
    c_pad[:n] = out_modal[1]
    c_phi = np.zeros(nx)
    c_phi[:n] = out_modal[3]
    physical = np.zeros((6, nx))
    physical[:3, :n] = out_modal[:3]
    physical[3:, n: 2 * n] = out_modal[:3]
    mode_names = ["rigid", *(["pendulum"] if dyn else []), *[f"flex{i + 1}" for i in range(n_flexible)]]
    names = (*[f"q_{m}" for m in mode_names], *[f"qdot_{m}" for m in mode_names],
             *[f"vision_{ch}_lag{s + 1}" for s in range(lat) for ch in ("y_pad", "psi_pad")])
    return DesignModel(
        A=a, B=b, G=g, C=c, C_pad=c_pad, C_phi=c_phi, physical=physical, dt=dt, n_modal=2 * n,
        rigid_gain=float(out_modal[0, 0]), modal_frequencies_hz=np.sqrt(lam) / (2 * np.pi), payload=payload,
        state_names=names,
        noise_names=(*("torque", "force", "pivot")[: len(base)], *[f"flex{i + 1}" for i in range(n_flexible)]),
    )
