"""The one controller interface: the same object runs in simulation and on the bus."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import NamedTuple

from acrobot_hil.dynamics.state import JointState


class VirtualInputs(NamedTuple):
    """The CoM-pendulum quantities of one evaluation (eqs 15, 27–28), for logging (``/acrobot/com``)."""

    theta_s: float
    r_s: float
    omega_s: float
    r_dot: float
    T_s: float
    R_s: float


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

    def after_command(self) -> None:  # noqa: B027 - most laws defer nothing
        """Work the last ``torque`` call left for later: the bus loop calls this once the RPDO is out, so it is
        not between the last TPDO and the RPDO (the Kalman stage's prediction for the next period). A driver
        without an RPDO (the offline simulator) never calls it, so a law must not depend on it being called:
        its next ``torque`` does the work itself if it is still owed. The default defers nothing."""

    def telemetry(self) -> VirtualInputs | None:
        """The law's internal quantities of the last ``torque`` call, for the log; None for a law without any
        (only the CoM-pendulum laws have virtual inputs). A wrapper answers for itself, not for what it wraps."""
        return None
