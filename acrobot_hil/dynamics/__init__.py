"""Acrobot physics: model constants, equations of motion, CoM kinematics, RK4."""

from acrobot_hil.dynamics.com import ComState, com_state, extended_com_radius
from acrobot_hil.dynamics.integrate import advance, rk4_step
from acrobot_hil.dynamics.model import (
    AcrobotModel,
    accelerations,
    bias,
    mass_matrix,
    tip_force_torques,
    tip_position,
    total_energy,
)
from acrobot_hil.dynamics.state import JointState

__all__ = [
    "AcrobotModel",
    "ComState",
    "JointState",
    "accelerations",
    "advance",
    "bias",
    "com_state",
    "extended_com_radius",
    "mass_matrix",
    "rk4_step",
    "tip_force_torques",
    "tip_position",
    "total_energy",
]
