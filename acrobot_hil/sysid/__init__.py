"""System identification: a safe excitation, the base-parameter regression, a validated fit.

The data path: experiment (``excitation``) → records → regression (``regressor``) → least squares (``fit``) →
validation (``validate``) → a plant section (``identify``).
"""

from acrobot_hil.config.sysid import ExcitationSettings
from acrobot_hil.sysid.excitation import MultisineExcitation
from acrobot_hil.sysid.fit import IdentificationError, Record
from acrobot_hil.sysid.identify import Identification, identify

__all__ = ["ExcitationSettings", "Identification", "IdentificationError", "MultisineExcitation", "Record", "identify"]
