"""Allowed counts and reaction times for `acrobot-hil audit` (section ``audit``)."""

from __future__ import annotations

from pydantic import Field, NonNegativeInt, PositiveFloat, PositiveInt

from acrobot_hil.config.base import StrictModel


class AuditLimits(StrictModel):
    """What the audit tolerates; the safety envelope itself is the ``limits`` section."""

    max_deadline_misses: NonNegativeInt | None = Field(
        default=None, description="Allowed missed deadlines (count); None = max_deadline_miss_share of the cycles."
    )
    max_deadline_miss_share: float = Field(
        default=0.001, ge=0.0, le=1.0, description="Allowed share of missed deadlines when no count is given."
    )
    max_tpdo_timeouts: NonNegativeInt = Field(default=0, description="Allowed tpdo_timeout safety events (count).")
    torque_off_within_cycles: PositiveInt = Field(
        default=2, description="After a tripping safety event, τ_a must be zero from at most this many cycles on."
    )
    torque_off_tolerance: PositiveFloat = Field(default=1e-6, description="|τ_a| at or below this counts as off (N·m).")
