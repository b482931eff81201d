"""The linearised arm–payload model (physics.md §3.3) and its natural frequencies."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from ..errors import ParameterError
from ..params import Apparatus, Payload
from .model import PlantModel, assemble

__all__ = ["OUTPUT_NAMES", "SENSOR_OUTPUTS", "LinearPlant", "linearize", "natural_frequencies"]

OUTPUT_NAMES = ("theta", "y_pad", "psi_pad", "phi")
"""Outputs of the linear model: hub angle (rad), payload tangential position (m), payload yaw (rad),
pendulum angle (rad, logging only)."""

SENSOR_OUTPUTS = 3
"""The first three outputs are the ones a controller or identifier may use (physics.md §10 item 3)."""


@dataclass(frozen=True, eq=False)
class LinearPlant:
    """Continuous-time linear model dx/dt = A x + B u, y = C x + D u about rest.

    States are [q, q̇] with q = [theta, eta_1 … eta_n(, phi)]; phi is present only for a free pendulum.
    Inputs are [motor torque (N·m), tangential disturbance force at the pad CG (N)]. Outputs are
    ``OUTPUT_NAMES``; for a locked payload the pendulum row is zero (phi is held at the lock angle).

    Attributes
    ----------
    A : ndarray, shape (n_x, n_x)
    B : ndarray, shape (n_x, 2)
    C : ndarray, shape (4, n_x)
    D : ndarray, shape (4, 2)
    state_names, input_names, output_names : tuple of str
    model : PlantModel
        The assembled equations the model was linearised from.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    model: PlantModel

    @property
    def n_states(self) -> int:
        return self.A.shape[0]

    def to_control(self):
        """The model as a python-control ``StateSpace`` with named signals."""
        import control

        return control.ss(self.A, self.B, self.C, self.D, states=list(self.state_names),
                          inputs=list(self.input_names), outputs=list(self.output_names), name="flexarm")

    def poles(self) -> np.ndarray:
        """Eigenvalues of A, rad/s (complex), sorted by imaginary part then real part."""
        ev = np.linalg.eigvals(self.A)
        return ev[np.lexsort((ev.real, ev.imag))]


def _second_order_matrices(model: PlantModel) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[int]]:
    """(M, C, K, force vectors) of the linearisation about rest, and the kept coordinate indices."""
    payload = model.payload
    if payload.is_dynamic:
        keep = list(range(model.n_q))
        mass = model.mass_matrix(0.0)
        stiff = model.stiffness.copy()
        stiff[-1, -1] = model.gravity_moment
    else:
        keep = list(range(model.n_q - 1))
        mass = model.locked_mass_matrix(payload.lock_angle_rad)
        stiff = model.stiffness[:-1, :-1]
    damp = model.damping[np.ix_(keep, keep)]
    forces = np.zeros((len(keep), 2))
    forces[0, 0] = 1.0  # motor torque acts on theta
    forces[:, 1] = model.p_pad[keep]  # Q = (∂y_P/∂q)ᵀ F
    return mass, damp, stiff, forces, keep


def linearize(apparatus: Apparatus, payload: Payload, n_modes: int = 4) -> LinearPlant:
    """Linear model of ``apparatus`` carrying ``payload`` about rest (any hub angle; physics.md §3.3).

    Parameters
    ----------
    apparatus : Apparatus
    payload : Payload
        Rigid, locked (at its lock angle) or a free pendulum (linearised about phi = 0).
    n_modes : int, default 4
        Clamped–mass beam modes in the basis.

    Returns
    -------
    LinearPlant
    """
    model = assemble(apparatus, payload, n_modes)
    mass, damp, stiff, forces, keep = _second_order_matrices(model)
    n = len(keep)
    minv = np.linalg.inv(mass)
    a = np.zeros((2 * n, 2 * n))
    a[:n, n:] = np.eye(n)
    a[n:, :n] = -minv @ stiff
    a[n:, n:] = -minv @ damp
    b = np.zeros((2 * n, 2))
    b[n:] = minv @ forces
    c = np.zeros((4, 2 * n))
    c[0, 0] = 1.0
    c[1, :n] = model.p_pad[keep]
    c[2, :n] = model.g_yaw[keep]
    if payload.is_dynamic:
        c[3, n - 1] = 1.0
    q_names = ["theta", *[f"eta{i + 1}" for i in range(model.n_modes)], "phi"][:n]
    names = (*q_names, *[f"{s}_dot" for s in q_names])
    return LinearPlant(A=a, B=b, C=c, D=np.zeros((4, 2)), state_names=names,
                       input_names=("torque", "force"), output_names=OUTPUT_NAMES, model=model)


def natural_frequencies(apparatus: Apparatus, payload: Payload, hub: str = "free", n_modes: int = 4) -> np.ndarray:
    """Undamped natural frequencies of the arm with its payload, Hz, ascending, rigid-body mode excluded.

    Parameters
    ----------
    hub : {'free', 'clamped'}
        'free': the hub turns freely (inertia J_h, no motor stiffness; the rigid-body mode is dropped);
        'clamped': the hub angle is held fixed.
    """
    if hub not in ("free", "clamped"):
        raise ParameterError(f"hub must be 'free' or 'clamped', got {hub!r}")
    model = assemble(apparatus, payload, n_modes)
    mass, _, stiff, _, _ = _second_order_matrices(model)
    if hub == "clamped":
        mass, stiff = mass[1:, 1:], stiff[1:, 1:]
    lam = scipy.linalg.eigh(stiff, mass, eigvals_only=True)
    lam = np.sort(lam)
    if hub == "free":
        lam = lam[1:]  # theta is cyclic: exactly one zero eigenvalue
    return np.sqrt(np.clip(lam, 0.0, None)) / (2.0 * np.pi)
