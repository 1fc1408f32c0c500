"""The one controller interface: the same object runs in simulation and on the bus."""

from __future__ import annotations

from abc import ABC, abstractmethod

from acrobot_hil.dynamics.state import JointState


class Controller(ABC):
    """State in, active-joint torque (N·m) out.

    Implementations must be cheap enough for a 1 kHz loop and must not block.
    The safety layer, not the controller, enforces limits.
    """

    name: str = "controller"

    @abstractmethod
    def torque(self, state: JointState, t: float) -> float:
        """Active-joint torque τ_a (N·m) for the measured ``state`` at time ``t`` (s)."""

    def reset(self) -> None:  # noqa: B027 - stateless controllers need no reset
        """Forget any internal state (integrators, filters) before a new run."""
