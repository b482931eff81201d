"""ESPRIT eigenvalue identification (the paper's Appendix A): batch and streaming.

- :func:`esprit`: batch identification of one window, returning a :class:`ModalFit`;
- :class:`ModalTracker`: the same on a sliding window, updated sample by sample;
- :func:`block_hankel`: the block-Hankel matrices of eqs. 3-4;
- :func:`load_data`: read a user's CSV, NPZ or MATLAB file into a :class:`DataSet`.
"""

from .batch import ModalFit, esprit
from .hankel import block_hankel
from .io import DataSet, load_data
from .tracker import ModalTracker

__all__ = ["DataSet", "ModalFit", "ModalTracker", "block_hankel", "esprit", "load_data"]
