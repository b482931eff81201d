"""The adaptive logic: payload locus (Figure 4), critical region, lookup, the payload estimator, the regulator."""

from .estimator import EstimateJob, PayloadEstimate, PayloadEstimator
from .locus import CriticalRegion, PayloadLocus, payload_locus
from .regulator import DEFAULT_DETECTORS, Detector, FitRecord, RegulatorSettings, SelfTuningRegulator

__all__ = [
    "DEFAULT_DETECTORS",
    "CriticalRegion",
    "Detector",
    "EstimateJob",
    "FitRecord",
    "PayloadEstimate",
    "PayloadEstimator",
    "PayloadLocus",
    "RegulatorSettings",
    "SelfTuningRegulator",
    "payload_locus",
]
