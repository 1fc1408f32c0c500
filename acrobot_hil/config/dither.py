"""Config of the elbow dither (``controller.dither``; docs/controllers.md, "Coulomb friction at the base")."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, PositiveFloat, model_validator

from acrobot_hil.config.base import NonNegFloat, StrictModel


class DitherSettings(StrictModel):
    """A zero-mean torque added at the elbow to whatever the law commands, to keep a Coulomb-stuck base slipping.

    Off by default (``amplitude: 0``): then ``make_controller`` returns the law unwrapped. The amplitude is
    scaled by a fade that follows the state, not the clock: a peak-hold envelope of max(|θ_p|, |θ_a|) that
    decays with ``fade_time``; full amplitude while it is at or above ``fade_full``, none below ``fade_zero``,
    linear in between. ``fade_full: 0`` turns the fade off (the dither never stops). Angles in rad.

    With ``hold`` the wrapper also switches, per case, to an elbow hold once the base has stopped near upright
    (its peak-held |θ̇_p| below ``hold_rate_enter`` and |θ_p| below ``hold_angle``): a PD on θ_a to the
    posture that puts the CoM over the pivot, with the elbow's gravity cancelled on the controller's model.
    No fixed linear law is stable both on a free base and on a stuck one (docs/controllers.md), so while the
    base is stuck the elbow is held instead. If the base moves under the hold (|θ̇_p| above
    ``hold_rate_exit``) it was free, and the law runs alone, without dither or hold, for the rest of the run.
    """

    amplitude: NonNegFloat = Field(
        default=0.0, le=1000.0, description="Dither torque amplitude (N·m) at the elbow; 0 = off."
    )
    frequency: PositiveFloat = Field(
        default=50.0,
        le=1e4,
        description="Dither frequency (Hz); at most half the rate the law is called at (checked when built).",
    )
    waveform: Literal["square", "sine"] = Field(
        default="square", description="square: ±amplitude, each half period; sine: amplitude·sin(2π f t)."
    )
    fade_full: NonNegFloat = Field(
        default=0.005236, le=3.2, description="Envelope (rad) at and above which the dither is full (0.3°)."
    )
    fade_zero: NonNegFloat = Field(
        default=0.000873, le=3.2, description="Envelope (rad) below which it is off (0.05°)."
    )
    fade_time: PositiveFloat = Field(default=0.5, le=100.0, description="Decay time (s) of the envelope's peak hold.")

    hold: bool = Field(
        default=False,
        description="Switch to the stuck-base elbow hold (below) when the base stops near upright; off: dither only.",
    )
    hold_angle: PositiveFloat = Field(
        default=0.00785, le=0.1, description="The hold engages only while |θ_p| is below this (rad; 0.45°)."
    )
    hold_rate_enter: PositiveFloat = Field(
        default=0.003, le=1.0, description="... and the peak-held |θ̇_p| is below this (rad/s): the base has stopped."
    )
    hold_rate_exit: PositiveFloat = Field(
        default=0.01,
        le=10.0,
        description="|θ̇_p| (rad/s) above which the hold ends for good: the base moved under it, so it is free "
        "and the law runs alone, without the dither, from then on.",
    )
    hold_rate_time: PositiveFloat = Field(
        default=0.05, le=10.0, description="Decay time (s) of the peak hold on |θ̇_p| (longer than a dither period)."
    )
    hold_kp: PositiveFloat = Field(
        default=200.0, le=1e5, description="Elbow stiffness of the hold (N·m/rad) to the CoM-over-pivot posture."
    )
    hold_kd: NonNegFloat = Field(default=40.0, le=1e4, description="Elbow damping of the hold (N·m·s/rad).")

    @model_validator(mode="after")
    def _fade_band(self) -> DitherSettings:
        if self.fade_full and self.fade_zero >= self.fade_full:
            raise ValueError(f"fade_zero ({self.fade_zero:g} rad) must be below fade_full ({self.fade_full:g} rad)")
        if not self.fade_full and self.fade_zero:
            raise ValueError("fade_zero needs a fade_full above it (fade_full 0 means no fade)")
        if self.hold_rate_enter >= self.hold_rate_exit:
            raise ValueError("hold_rate_enter must be below hold_rate_exit")
        return self

    @property
    def enabled(self) -> bool:
        return self.amplitude > 0.0
