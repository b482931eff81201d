"""The adaptive logic: payload locus (Figure 4), critical region, lookup, the self-tuning regulator."""

from .locus import CriticalRegion, PayloadLocus, payload_locus
from .regulator import DEFAULT_DETECTORS, Detector, FitRecord, RegulatorSettings, SelfTuningRegulator

__all__ = [
    "DEFAULT_DETECTORS",
    "CriticalRegion",
    "Detector",
    "FitRecord",
    "PayloadLocus",
    "RegulatorSettings",
    "SelfTuningRegulator",
    "payload_locus",
]
