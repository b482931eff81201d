"""ESPRIT eigenvalue identification (the paper's Appendix A): batch and streaming.

- :func:`esprit`: batch identification of one window, returning a :class:`ModalFit`;
- :class:`ModalTracker`: the same on a sliding window, updated sample by sample;
- :func:`stabilisation_diagram`: the poles of every model order and which persist (a :class:`StabilisationDiagram`);
- :func:`block_hankel`: the block-Hankel matrices of eqs. 3-4;
- :func:`load_data`: read a user's CSV, NPZ or MATLAB file into a :class:`DataSet`.
"""

from .batch import ModalFit, esprit
from .diagram import StabilisationDiagram, mac, stabilisation_diagram
from .hankel import block_hankel
from .io import DataSet, load_data
from .tracker import ModalTracker

__all__ = ["DataSet", "ModalFit", "ModalTracker", "StabilisationDiagram", "block_hankel", "esprit", "load_data", "mac",
           "stabilisation_diagram"]
