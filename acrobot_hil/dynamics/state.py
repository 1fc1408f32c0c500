"""The joint state that flows from the measurement side to every controller."""

from __future__ import annotations

from typing import Any, NamedTuple


class JointState(NamedTuple):
    """Joint angles (rad) and rates (rad/s). Fields are floats, or numpy arrays for a batch."""

    theta_p: Any
    theta_a: Any
    omega_p: Any
    omega_a: Any

    @classmethod
    def upright(cls) -> JointState:
        return cls(0.0, 0.0, 0.0, 0.0)
