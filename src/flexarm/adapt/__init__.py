"""The adaptive layer: payload locus (Figure 4), critical region, the loop's rooms, the self-tuning regulator.

Rooms: ``frontend`` (the identifier's samples), ``gate`` (unmeasured disturbances), ``detector`` (ESPRIT's
confirmation rule), ``estimator`` and ``payload_fit`` (the maximum-likelihood payload estimate in the loop),
``regulator`` (the supervisor), ``handover`` (estimator state across a swap).
"""

from . import baselines
from .detector import DEFAULT_DETECTORS, Candidate, ConfirmationRule, Detector, FitRecord, confirm
from .estimator import EstimateJob, PayloadEstimate, PayloadEstimator
from .frontend import FrontEnd, FrontEndSettings
from .gate import DisturbanceGate, GateSettings
from .locus import CriticalRegion, PayloadLocus, payload_locus
from .payload_fit import EstimateSettings, RollingPayloadFit
from .regulator import Latch, Mode, RegulatorSettings, Reidentify, SelfTuningRegulator

__all__ = [
    "DEFAULT_DETECTORS",
    "Candidate",
    "ConfirmationRule",
    "CriticalRegion",
    "Detector",
    "DisturbanceGate",
    "EstimateJob",
    "EstimateSettings",
    "FitRecord",
    "FrontEnd",
    "FrontEndSettings",
    "GateSettings",
    "Latch",
    "Mode",
    "PayloadEstimate",
    "PayloadEstimator",
    "PayloadLocus",
    "RegulatorSettings",
    "Reidentify",
    "RollingPayloadFit",
    "SelfTuningRegulator",
    "baselines",
    "confirm",
    "payload_locus",
]
