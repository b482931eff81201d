"""The classic adaptive schemes the self-tuning regulator is compared against, built from the same parts.

``RLSSelfTuningRegulator`` (``rls``): the regulator's front end, gate and confirmation rule with an RLS/ARX
identifier in place of ESPRIT. ``MultipleModelController`` (``multiple_model``): a bank of Kalman filters and
Bayes' rule on their innovations. Both swap to the controllers of the regulator's ``ControllerBank``. (The
nominal and oracle LQGs, the two non-adaptive references, are ``flexarm.control.LQGController``.)
"""

from .multiple_model import FilterBank, MultipleModelController, multiple_model_filters
from .rls import ArxFit, ArxTracker, RLSSelfTuningRegulator, RLSSettings

__all__ = ["ArxFit", "ArxTracker", "FilterBank", "MultipleModelController", "RLSSelfTuningRegulator", "RLSSettings",
           "multiple_model_filters"]
