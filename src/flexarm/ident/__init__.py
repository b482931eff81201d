"""ESPRIT eigenvalue identification (the paper's Appendix A): batch and streaming."""

from .batch import ModalFit, esprit
from .hankel import block_hankel
from .tracker import ModalTracker

__all__ = ["ModalFit", "ModalTracker", "block_hankel", "esprit"]
