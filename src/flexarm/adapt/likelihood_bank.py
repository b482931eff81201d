"""A likelihood bank over the payload and the arm: Kalman predictors on a grid, the log-likelihood per node.

The model of each node p = (f, e_EI, e_pad, e_hub) is the known-arm linearisation of
``flexarm.plant.arm_model.ArmModel`` (the payload estimate's model (1), a free pendulum floating at f, the
relative errors of beam stiffness, pad mass and hub inertia), with the applied torque as the known input and
a Gaussian state-space noise model

    x_{k+1} = A(p) x_k + B(p) u_k + w_k,    w_k ~ N(0, Q(p)),    y_k = C x_k + v_k,   v_k ~ N(0, R)   (1)
    x_0 ~ N(0, P_0(p))

R = diag(σ²) the sensor noise (encoder quantum/√12, the vision noise), Q the process noise of generalised
forces held over a period (hub torque, beam, pendulum: a modelling allowance for what the linear node does
not represent, ``process_noise``), P_0 a broad prior on the state at the record's first sample (the state
that the excitation left: ``prior``). Conditioned on the applied torque, the likelihood does not depend on the
control law (a saturated transient is data like any other): the feedback only makes u a function of past y.

The exact log-likelihood of (1) is the Kalman predictor's innovation sum (the prediction-error
decomposition)

    ℓ(p) = −½ Σ_k [ e_kᵀ S_k⁻¹ e_k + log det S_k + m_k log 2π ],   e_k = y_k − C x̂_{k|k−1}        (2)

and its gains K_k and innovation covariances S_k do not depend on the data: they are precomputed per node
for the first ``n_transient`` samples (the Riccati recursion from P_0) and are the steady state (the DARE)
after that (an approximation only where the recursion has not converged). The data step per node is then
x̂ ← A x̂ + B u + K_k e (a compiled loop over the nodes, ``_bank_step``). A sample with a lost vision frame
uses the hub row alone (m_k = 1, gain K_k S_k e₁ / S_k,11); the gains after it are not re-derived (they
assume the frame arrived), a small loss of efficiency, not a bias.

Whitening: e_k S_k^{-1/2} is white under (1), so Σ e_kᵀ S_k⁻¹ e_k ~ χ²(Σ m_k): the bank's own test of the
model (``BankEstimate.reduced_chi2``, ≈ 1 when the node's model explains the record).

Refinement: the grid is a product of a frequency axis and a small arm design (the centre and the faces of
the ±``arm_step`` cube by default, 1 + 6 nodes; a full 3³ factorial with ``arm_design="factorial"``; the
nominal arm alone with ``"nominal"``). ``BankRun.grid_estimate`` fits a quadratic in (f, e) to ℓ around the
best node (no new model). The arm's parameters are identified far more sharply than any affordable node
spacing (σ ≈ 0.3–1 % from a 1.5 s record after an impulse, against nodes 10 % apart), so ``BankRun.estimate``
goes on from the best node by Gauss–Newton in (f, e_EI, e_pad, e_hub) on the stored record: each evaluation
builds the node model at p and its own Riccati gains (ℓ is then the exact log-likelihood of (1) at p), with
the sensitivities ∂x̂/∂p run beside the predictor (``_gn_pass``), a Gaussian prior on e (σ = ``arm_prior``,
the size of the set of arms considered) and step halving. Its information matrix (prior included) gives the
Cramér–Rao covariance, σ_f being the marginal σ with the arm's parameters as nuisance.

Not modelled: the pendulum's large-swing terms (the node is linear: swings of tens of degrees bias f low and
raise χ²) and a vision latency other than the apparatus's (a truth with 2 frames against a 1-frame bank
gives χ² 3–20). Cost and accuracy: ``benchmarks/likelihood_bank_cost.py``, ``benchmarks/bank_vs_estimator.py``.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import DataError, ParameterError
from ..params import Apparatus
from .bank_model import ARM_PARAMETERS, LikelihoodBank
from .bank_run import BankEstimate, BankRun

__all__ = ["ARM_PARAMETERS", "BankEstimate", "BankEstimator", "BankRun", "LikelihoodBank"]


def _bank_for(apparatus: Apparatus) -> LikelihoodBank:
    """One default bank per apparatus per process (its build is seconds of CPU)."""
    bank = _BANKS.get(apparatus)
    if bank is None:
        bank = _BANKS[apparatus] = LikelihoodBank(apparatus)
    return bank


_BANKS: dict[Apparatus, LikelihoodBank] = {}


class BankEstimator:
    """The bank behind ``PayloadEstimator``'s interface (``start`` → ``EstimateJob``, ``dt``), for the estimate
    room (``flexarm.adapt.payload_fit``, ``EstimateSettings.estimator = "bank"``).

    A cold job pushes the record through every node (one work unit per 15 samples), then searches; a warm
    one (``start_hz`` given, after an estimate that converged) starts Gauss–Newton at (``start_hz``, the last
    converged arm) without the grid. Work units are model evaluations (2–3 ms of CPU each with their
    Riccati gains: more than one of ``PayloadEstimator``'s). The result is a ``PayloadEstimate`` with
    ``names`` (frequency_hz, ei, pad_mass, hub_inertia), ``n_parameters`` 4 and no swing amplitude (NaN).

    Parameters
    ----------
    apparatus : Apparatus
    bank : LikelihoodBank, optional
        Default: one ``LikelihoodBank(apparatus)`` per apparatus, built once per process.
    latencies : tuple of int, optional
        Vision latencies (frames) to consider: one default bank each; a cold job runs the record through all
        and searches in the one whose best node has the highest ℓ (``latency_frames``: the latest choice;
        warm jobs stay in it).
    """

    names = ("frequency_hz", *ARM_PARAMETERS)

    def __init__(self, apparatus: Apparatus, bank: LikelihoodBank | None = None, *,
                 latencies: tuple[int, ...] | None = None) -> None:
        if bank is not None and not isinstance(bank, LikelihoodBank):
            raise ParameterError(f"bank must be a LikelihoodBank, got {type(bank).__name__}")
        if latencies is None:
            self.banks = [_bank_for(apparatus) if bank is None else bank]
        else:
            if bank is not None:
                raise ParameterError("give bank or latencies, not both")
            lat = tuple(latencies)
            if not lat or any(isinstance(v, bool) or not isinstance(v, int) or v < 0 for v in lat) \
                    or len(set(lat)) != len(lat):
                raise ParameterError(f"latencies must be distinct non-negative frame counts, got {latencies!r}")
            self.banks = [_bank_for(apparatus.replace(sensors={"vision_latency_frames": v})) for v in lat]
        self.bank = self.banks[0]
        self.dt = self.bank.model.dt
        self.band_hz = (float(self.bank.frequencies_hz[0]), float(self.bank.frequencies_hz[-1]))
        self._arm: tuple[float, float, float] | None = None
        self.latency_frames = self.bank.model.latency

    def start(self, y, u, *, start_hz: float | None = None):
        from .estimate import EstimateJob

        y = np.array(y, dtype=float)
        u = np.array(u, dtype=float)
        if y.ndim != 2 or y.shape[1] != 3 or u.shape != (y.shape[0],):
            raise DataError(f"y must have shape (n, 3) and u (n,), got {y.shape} and {u.shape}")
        return EstimateJob(self._work(y, u, start_hz))

    def _work(self, y, u, start_hz):
        warm = start_hz is not None and self._arm is not None
        banks = [self.bank] if warm else self.banks
        runs = [b.start(None if not warm else [0]) for b in banks]
        units = 0
        for run in runs:
            for k in range(y.shape[0]):
                run.push(y[k], float(u[k]))
                if not warm and k % 15 == 14:
                    units += 1
                    yield 1
        # the vision latency: the bank whose best node explains the record best (the same data, exact likelihoods)
        i = int(np.argmax([np.max(r.ll[r.nodes]) for r in runs]))
        run = runs[i]
        start = (float(start_hz), *self._arm) if warm else None
        est = yield from run.search(start)
        self.bank = banks[i]
        self.latency_frames = self.bank.model.latency
        if est.converged:
            self._arm = est.arm
        return self._as_payload_estimate(est, run.evaluations + units)

    def _as_payload_estimate(self, est: BankEstimate, evaluations: int):
        from .estimate import PayloadEstimate

        return PayloadEstimate(
            frequency_hz=est.frequency_hz, sigma_hz=est.sigma_hz, log_likelihood=est.log_likelihood, chi2=est.chi2,
            n_residuals=est.n_residuals, n_parameters=est.n_parameters, n_samples=est.n_samples,
            duration_s=est.n_samples * self.dt, band_hz=self.band_hz, at_band_edge=est.at_band_edge,
            converged=est.converged, evaluations=evaluations, names=self.names,
            values=(est.frequency_hz, *est.arm), sigmas=(est.sigma_hz, *est.arm_sigmas),
            pendulum_amplitude_rad=math.nan)
