"""The controller type ``make_controller`` returns: the scalar interface plus a vectorised twin."""

from __future__ import annotations

import math
from abc import abstractmethod
from typing import Any

import numpy as np

from acrobot_hil.control.base import Controller
from acrobot_hil.dynamics.state import JointState

_TWO_PI = 2.0 * math.pi


class BatchController(Controller):
    """A :class:`Controller` that also evaluates its law on arrays of states (shape (N,) each)."""

    @abstractmethod
    def torque_batch(self, state: JointState, t: float) -> np.ndarray:
        """τ_a (N·m) for every state in ``state`` (a JointState of equal-shape arrays); same law as ``torque``."""


def wrap(angle: float) -> float:
    """Angle in [−π, π]: a link that turned a full revolution is back where it was."""
    return math.remainder(angle, _TWO_PI)


def wrap_array(angle: Any) -> np.ndarray:
    return np.asarray(np.remainder(np.asarray(angle, dtype=float) + math.pi, _TWO_PI) - math.pi)
