"""Settings of the drive-and-encoder emulator (``firmware_sim``): true plant, clock, motor, faults."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, NonNegativeFloat, PositiveFloat

from acrobot_hil.config.base import MAX_CYCLES, MAX_TIMEOUT, StrictModel
from acrobot_hil.config.models import InitialState, PlantParams, TipForce

Fraction = Annotated[float, Field(ge=0.0, le=1.0)]


class MotorModel(StrictModel):
    """Motor and current loop between the torque command and the joint.

    Joint torque = torque_constant · gear_ratio · current, with the current
    clamped to ±current_limit and following its demand with a first-order lag.
    Rotor inertia and gear ratio are the true plant's ``rotor_inertia`` and
    ``gear_ratio`` (they change the dynamics, so they live with the plant).
    """

    torque_constant: PositiveFloat = Field(default=1.0, description="Motor torque constant (N·m/A, motor side).")
    current_limit: PositiveFloat = Field(default=1000.0, description="Peak current (A).")
    torque_time_constant: NonNegativeFloat = Field(
        default=0.0, description="First-order torque (current-loop) time constant (s); 0 = ideal."
    )


class FaultConfig(StrictModel):
    """Injected faults. Times are plant time (s) since the first SYNC; fractions are seeded."""

    seed: int = 0
    drop_fraction: Fraction = Field(default=0.0, description="Fraction of PDOs (both directions) dropped.")
    corrupt_fraction: Fraction = Field(default=0.0, description="Fraction of PDOs with one data bit flipped.")
    delay_fraction: Fraction = Field(default=0.0, description="Fraction of TPDOs delayed by delay_ms.")
    delay_ms: float = Field(default=2.0, ge=0.0, le=1000.0, description="Delay of a delayed TPDO (ms), at most 1 s.")
    stop_sync_after: int | None = Field(default=None, ge=0, description="Ignore every SYNC after this many.")
    encoder_glitch_at: NonNegativeFloat | None = Field(default=None, description="One-cycle encoder jump at t (s).")
    encoder_glitch_counts: int = Field(default=8192, description="Size of the encoder jump (counts).")
    overcurrent_at: NonNegativeFloat | None = Field(default=None, description="Drive overcurrent fault at t (s).")
    heartbeat_loss_at: NonNegativeFloat | None = Field(default=None, description="Nodes stop heartbeats at t (s).")
    torque_actual_at: NonNegativeFloat | None = Field(
        default=None, description="From t (s) on, 0x6077 reports torque_actual_raw whatever the torque applied."
    )
    torque_actual_raw: int = Field(
        default=-32768, ge=-32768, le=32767, description="Wild 0x6077 value injected (per-mille of rated torque)."
    )


class EmulatorConfig(StrictModel):
    plant: PlantParams | None = Field(default=None, description="True plant; None = the config's plant section.")
    clock: Literal["lockstep", "wall"] = Field(
        default="lockstep", description="lockstep: one cycle per SYNC; wall: plant runs in real time."
    )
    initial: InitialState | None = Field(default=None, description="Initial state; None = sim.initial.")
    step: float | None = Field(default=None, ge=1e-6, le=0.1, description="RK4 sub-step (s); None = sim.step.")
    disturbances: tuple[TipForce, ...] | None = Field(
        default=None, description="Tip forces on the true plant, plant time (s); None = sim.disturbances."
    )
    motor: MotorModel = MotorModel()
    peak_torque: PositiveFloat = Field(
        default=1000.0, description="Drive hardware rating (N·m, joint side): a 0x6072 write above it is refused."
    )
    faults: FaultConfig = FaultConfig()
    abort_connection_option: int = Field(
        default=1, ge=-32768, le=32767, description="0x6007: 0 none, 1 fault, 2 disable voltage, 3 quick stop."
    )
    quick_stop_option: int = Field(default=2, ge=0, le=8, description="0x605A quick-stop option code.")
    stop_ramp_cycles: int = Field(
        default=1,
        ge=0,
        le=MAX_CYCLES,
        description="Cycles over which torque ramps to zero on quick stop / fault reaction.",
    )
    lockstep_sync_timeout_s: float = Field(
        default=0.5,
        gt=0.0,
        le=MAX_TIMEOUT,
        description="Lockstep only: wall-clock SYNC-loss watchdog while operation is enabled (s).",
    )
    hold_until_enabled: bool = Field(
        default=True, description="Hold the plant at its initial state until the drive first enables operation."
    )
    truth_frames: bool = Field(default=True, description="Publish ground truth on COB-IDs 0x7A0..0x7A2.")
