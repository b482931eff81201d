"""The adaptive layer: payload locus (Figure 4), critical region, the loop's rooms, the self-tuning regulator.

Rooms, in Figure 3's order: ``frontend`` (the identifier's samples), ``gate`` (unmeasured disturbances),
``detector`` (ESPRIT's confirmation rule and the detectors), ``estimator`` and ``payload_fit`` (the
maximum-likelihood payload estimate in the loop; ``search``, ``estimate``), ``supervisor`` (the pure decision;
``strategies``: its settings, modes and strategies), ``handover`` (the one swap); ``regulator`` wires them,
``realtime`` runs the regulator within a budget per control period.
"""

from . import baselines
from .detector import DEFAULT_DETECTORS, Candidate, ConfirmationRule, Detector, Detectors, FitRecord, confirm
from .estimator import EstimateJob, PayloadEstimate, PayloadEstimator
from .frontend import FrontEnd, FrontEndSettings
from .gate import DisturbanceGate, GateSettings
from .handover import CandidateController, hand_over
from .locus import CriticalRegion, PayloadLocus, payload_locus
from .payload_fit import EstimateSettings, RollingPayloadFit
from .realtime import RealTime
from .regulator import HandOverSettings, RegulatorSettings, SelfTuningRegulator
from .supervisor import (
    Bank,
    Latch,
    Mode,
    ModelFree,
    Reidentify,
    SaturationFallback,
    SupervisorSettings,
    SupervisorState,
    decide,
    policy_named,
)

__all__ = [
    "DEFAULT_DETECTORS",
    "Bank",
    "Candidate",
    "CandidateController",
    "ConfirmationRule",
    "CriticalRegion",
    "Detector",
    "Detectors",
    "DisturbanceGate",
    "EstimateJob",
    "EstimateSettings",
    "FitRecord",
    "FrontEnd",
    "FrontEndSettings",
    "GateSettings",
    "HandOverSettings",
    "Latch",
    "Mode",
    "ModelFree",
    "PayloadEstimate",
    "PayloadEstimator",
    "PayloadLocus",
    "RealTime",
    "RegulatorSettings",
    "Reidentify",
    "RollingPayloadFit",
    "SaturationFallback",
    "SelfTuningRegulator",
    "SupervisorSettings",
    "SupervisorState",
    "baselines",
    "confirm",
    "decide",
    "hand_over",
    "payload_locus",
    "policy_named",
]
