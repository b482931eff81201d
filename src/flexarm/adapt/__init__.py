"""The adaptive logic: payload locus (Figure 4), critical region, lookup, the self-tuning regulator."""

from .locus import CriticalRegion, PayloadLocus, payload_locus

__all__ = ["CriticalRegion", "PayloadLocus", "payload_locus"]
