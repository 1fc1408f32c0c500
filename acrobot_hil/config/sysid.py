"""``controller.sysid``: the identification experiment's excitation (see ``acrobot_hil/sysid/excitation.py``)."""

from __future__ import annotations

import math

from pydantic import Field, PositiveFloat, model_validator

from acrobot_hil.config.base import StrictModel


class ExcitationSettings(StrictModel):
    """``experiment.sysid`` settings: the multisine and its safety envelope."""

    amplitude: PositiveFloat = Field(default=20.0, le=1000.0, description="Peak multisine torque (N·m).")
    f_min: PositiveFloat = Field(default=0.2, description="Lowest excited frequency (Hz).")
    f_max: PositiveFloat = Field(default=3.0, le=50.0, description="Highest excited frequency (Hz).")
    n_tones: int = Field(default=12, ge=1, le=200, description="Number of logarithmically spaced tones.")
    envelope_theta_a: PositiveFloat = Field(
        default=2.0, le=math.pi, description="|θ_a| (rad) the elbow spring holds the excitation inside."
    )
    spring: float = Field(default=5.0, ge=0.0, le=1e4, description="Centring spring on θ_a (N·m/rad).")
    damping: float = Field(default=0.5, ge=0.0, le=1e4, description="Damping of the centring spring (N·m·s/rad).")
    ramp: float = Field(default=1.0, ge=0.0, le=60.0, description="Amplitude ramp-in time (s).")
    seed: int = 0

    @model_validator(mode="after")
    def _band(self) -> ExcitationSettings:
        if self.f_min >= self.f_max:
            raise ValueError(f"f_min ({self.f_min} Hz) must be below f_max ({self.f_max} Hz)")
        return self
