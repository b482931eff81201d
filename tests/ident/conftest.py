"""Known discrete-time systems and the DaISy data (tests/data/daisy, shipped with the repository)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import scipy.io

DAISY = Path(__file__).resolve().parents[1] / "data" / "daisy"


@dataclass(frozen=True)
class Modal:
    """x_{k+1} = A x_k + B u_k, y_k = C x_k (eqs. 1-2), A block-diagonal with known modes."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    s: np.ndarray          # true continuous poles with Im s > 0 (one per mode), rad/s
    dt: float

    def simulate(self, n: int, u: np.ndarray | None = None, x0: np.ndarray | None = None) -> np.ndarray:
        """Noise-free outputs, shape (n, n_outputs)."""
        x = np.zeros(self.A.shape[0]) if x0 is None else np.array(x0, dtype=float)
        out = np.empty((n, self.C.shape[0]))
        for k in range(n):
            out[k] = self.C @ x
            x = self.A @ x + (self.B @ u[k] if u is not None else 0.0)
        return out


def make_modal(freq_hz, damping, *, dt: float, n_outputs: int, n_inputs: int, seed: int) -> Modal:
    """A real block-diagonal A whose 2x2 blocks have eigenvalues z = exp(s dt), s = -zeta w + j w sqrt(1-zeta^2)."""
    rng = np.random.default_rng(seed)
    w = 2 * np.pi * np.asarray(freq_hz, dtype=float)
    zeta = np.asarray(damping, dtype=float)
    s = -zeta * w + 1j * w * np.sqrt(1 - zeta**2)
    z = np.exp(s * dt)
    n = 2 * len(s)
    a = np.zeros((n, n))
    for i, zi in enumerate(z):
        a[2 * i:2 * i + 2, 2 * i:2 * i + 2] = [[zi.real, zi.imag], [-zi.imag, zi.real]]
    b = rng.standard_normal((n, n_inputs))
    c = rng.standard_normal((n_outputs, n))
    return Modal(a, b, c, s, dt)


@pytest.fixture
def daisy() -> Path:
    """The folder of the DaISy data sets (tests/data/daisy; its README gives sources and reference values)."""
    return DAISY


@pytest.fixture
def robot_arm() -> tuple[np.ndarray, np.ndarray]:
    """DaISy 96-009: (u, y), each shape (1024,): reaction torque and arm acceleration."""
    data = np.loadtxt(DAISY / "robot_arm.dat")
    return data[:, 0], data[:, 1]


@pytest.fixture(scope="session")
def subframe() -> tuple[np.ndarray, np.ndarray]:
    """DaISy 96-013 steel subframe: (u, y), shapes (8523, 2) shaker forces and (8523, 28) accelerations; 1024 Hz."""
    data = scipy.io.loadmat(DAISY / "flexible_structure_dat.mat")["flexible_structure_dat"]
    return data[:, :2], data[:, 2:]


@pytest.fixture(scope="session")
def cd_player() -> tuple[np.ndarray, np.ndarray]:
    """DaISy CD player arm: (u, y), each shape (2048, 2)."""
    data = scipy.io.loadmat(DAISY / "CD_player_arm_dat.mat")["CD_player_arm_dat"]
    return data[:, :2], data[:, 2:]


def max_pole_error(s_est: np.ndarray, s_true: np.ndarray) -> float:
    """max over true poles of min |s_est - s_true| / |s_true|: poles matched regardless of order."""
    if s_est.size == 0:
        return np.inf
    return float(max(np.min(np.abs(s_est - s0)) / abs(s0) for s0 in s_true))


@pytest.fixture
def modal():
    """The factory ``make_modal`` (fixtures are the importable channel under --import-mode=importlib)."""
    return make_modal


@pytest.fixture
def pole_error():
    """The helper ``max_pole_error``."""
    return max_pole_error
