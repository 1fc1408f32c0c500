"""The batch interface: a law evaluated on arrays of states, and the controller type ``make_controller`` returns.

:class:`BatchLaw` is what the batch integrator (``sim.batch``) needs: ``torque_batch`` and ``reset``. A
:class:`BatchController` is a scalar :class:`Controller` that is also a ``BatchLaw`` (every law of the
registry); a batch-only harness (``robustness.study.GroupedController``) is a ``BatchLaw`` and nothing more, so
it has no scalar ``torque`` to break.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from acrobot_hil.control.base import Controller
from acrobot_hil.dynamics.angles import wrap_angle_array, wrap_angle_exact
from acrobot_hil.dynamics.state import JointState

# The laws import their wrap from here; it is the one of ``dynamics.angles`` (floats: exact, arrays: floor mod).
wrap = wrap_angle_exact
wrap_array = wrap_angle_array


class BatchLaw(ABC):
    """A law on arrays of states (shape (N,) each): what the batch integrator calls once per control period."""

    @abstractmethod
    def torque_batch(self, state: JointState, t: float) -> np.ndarray:
        """τ_a (N·m) for every state in ``state`` (a JointState of equal-shape arrays)."""

    def reset(self) -> None:  # noqa: B027 - stateless laws need no reset
        """Forget any internal state (integrators, filters) before a new run."""


class BatchController(Controller, BatchLaw):
    """A :class:`Controller` that also evaluates its law on arrays of states; ``torque_batch`` is the same law
    as ``torque``."""


__all__ = ["BatchController", "BatchLaw", "wrap", "wrap_array"]
