"""``estimator:``: the stage between the joint measurement and the controller."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, PositiveFloat

from acrobot_hil.config.base import NonNegFloat, StrictModel


class EstimatorSettings(StrictModel):
    """Kalman filter settings (``kind: kalman``); ``kind: none`` hands the measurement to the controller as is."""

    kind: Literal["none", "kalman"] = Field(default="none", description="none: measurement as is; kalman: filter.")
    accel_noise: PositiveFloat = Field(
        default=0.1, le=1e6, description="White acceleration noise of the model (rad/s² per √Hz)."
    )
    disturbance_walk: NonNegFloat = Field(
        default=1.0, le=1e6, description="Random walk of each joint disturbance torque (N·m per √s)."
    )
    angle_noise: NonNegFloat = Field(
        default=0.0, le=1.0, description="Angle noise beyond the encoder's quantisation (rad, standard deviation)."
    )
    disturbance_limit: PositiveFloat | None = Field(
        default=50.0, le=1e5, description="|d| clamp (N·m) on each disturbance estimate; None: no clamp."
    )
    use_disturbance: bool = Field(
        default=False, description="Hand the active-joint disturbance estimate to the controller to cancel."
    )
