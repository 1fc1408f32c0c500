"""Balance controllers: the paper's CoM-pendulum law (literal and posture-corrected), LQR, PFL, none."""

from acrobot_hil.control.base import Controller, VirtualInputs
from acrobot_hil.control.batch import BatchController, BatchLaw
from acrobot_hil.control.kapitza import KapitzaController, KapitzaLiteralController
from acrobot_hil.control.lqr import LqrController
from acrobot_hil.control.pfl import PflController
from acrobot_hil.control.registry import CONTROLLER_KINDS, CONTROLLERS, make_controller
from acrobot_hil.control.zero import ZeroController

__all__ = [
    "CONTROLLERS",
    "CONTROLLER_KINDS",
    "BatchController",
    "BatchLaw",
    "Controller",
    "KapitzaController",
    "KapitzaLiteralController",
    "LqrController",
    "PflController",
    "VirtualInputs",
    "ZeroController",
    "make_controller",
]
