"""Config of the adaptive (online re-identifying) LQR (``kind: adaptive-lqr``, docs/adaptive.md)."""

from __future__ import annotations

from pydantic import Field, PositiveFloat

from acrobot_hil.config.base import NonNegFloat, StrictModel


class AdaptiveSettings(StrictModel):
    """Recursive least squares on the upright's linear model, then the LQR re-solved on the estimate.

    The LQR weights are ``controller.lqr``'s (q, r): the law starts as the nominal ``lqr`` and only its model
    changes. Times in s, torques in N·m.
    """

    filter_time: PositiveFloat = Field(
        default=0.003,
        le=1.0,
        description="Time constant (s) of each of the two identical low-pass stages every regressor column and "
        "the torque pass through (they keep the linear equation exact and cut the second difference's noise).",
    )
    forgetting: float = Field(
        default=1.0,
        ge=0.9,
        le=1.0,
        description="RLS forgetting factor per sample; 1 = none (the plant is constant, the prior fades anyway).",
    )
    prior_fraction: PositiveFloat = Field(
        default=0.3,
        le=10.0,
        description="Prior standard deviation of each inertia and gravity constant, as a fraction of its nominal.",
    )
    prior_viscous: PositiveFloat = Field(
        default=0.5, le=100.0, description="Prior standard deviation of each viscous friction (N·m·s/rad)."
    )
    noise: PositiveFloat = Field(
        default=0.02, le=1e4, description="Assumed residual standard deviation of each equation row (N·m)."
    )
    update_period: PositiveFloat = Field(
        default=0.005, le=10.0, description="How often (s) the gain is re-solved from the current estimate."
    )
    confidence: float = Field(
        default=0.3,
        gt=0.0,
        le=1.0,
        description="Excitation test: the estimate is used only once every inertia and gravity constant's "
        "standard deviation has shrunk to this fraction of its prior.",
    )
    bound: float = Field(
        default=0.5,
        gt=0.0,
        lt=1.0,
        description="Parameter bound: an estimate off its nominal by more than this fraction is rejected.",
    )
    blend_time: NonNegFloat = Field(
        default=0.005, le=10.0, description="Time constant (s) of the blend from the current gain to a new one."
    )
    learn_time: NonNegFloat = Field(
        default=0.05,
        le=10.0,
        description="Learning phase (s) from the start: the probe alone, no feedback; the gain then starts from "
        "the estimate if it is trusted by then, else from the nominal model. 0 = feedback from the first tick.",
    )
    probe_amplitude: NonNegFloat = Field(
        default=5.0, le=100.0, description="Amplitude (N·m) of each sine of the known probing signal on the elbow."
    )
    probe_frequencies: tuple[PositiveFloat, ...] = Field(
        default=(2.0, 5.0, 11.0, 17.0),
        min_length=1,
        max_length=16,
        description="Frequencies (Hz) of the probing multisine.",
    )
    probe_duration: NonNegFloat = Field(
        default=3.0, le=3600.0, description="The probe is on for this long (s) from the start, then off."
    )
    seed: int = Field(default=0, ge=0, description="Seed of the probe's phases.")
