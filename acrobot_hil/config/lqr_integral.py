"""Config of the LQR-with-integral-action balance controller (``kind: lqr-integral``)."""

from __future__ import annotations

from pydantic import Field, PositiveFloat

from acrobot_hil.config.base import NonNegFloat, StrictModel


class LqrIntegralGains(StrictModel):
    """Weights on (θ_p, θ_a, θ̇_p, θ̇_a, ∫θ_p dt) and τ_a, plus the anti-windup settings.

    The integral state is what lets the law hold a steady push: it trims the posture
    until the CoM leans far enough that gravity cancels the push about the base.
    """

    q: tuple[NonNegFloat, NonNegFloat, NonNegFloat, NonNegFloat] = (1000.0, 100.0, 10.0, 10.0)
    q_integral: NonNegFloat = Field(default=1000.0, description="Weight on ∫θ_p dt (1/(rad² s²)).")
    r: PositiveFloat = 0.01
    integral_limit: PositiveFloat = Field(default=2.0, description="Clamp on |∫θ_p dt| (rad·s), anti-windup.")
    torque_limit: PositiveFloat | None = Field(
        default=None,
        description="Torque (N·m) above which the integrator stops (conditional integration); "
        "None = limits.torque, and never above it.",
    )
