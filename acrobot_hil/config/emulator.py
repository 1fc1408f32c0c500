"""Settings of the drive-and-encoder emulator (``firmware_sim``): true plant, clock, sensing, motor, faults.

The true plant behind the emulated bus is resolved in one place, ``true_plant``: ``emulator.plant``
when given, else the config's ``plant`` (``twin.kind: perfect``) or the realistic twin built from
it (``twin.kind: realistic``, the default). ``docs/twin.md`` describes every effect.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated, Literal

from pydantic import Field, NonNegativeFloat, PositiveFloat, model_validator

from acrobot_hil.config.base import MAX_CYCLES, MAX_TIMEOUT, StrictModel
from acrobot_hil.config.models import Friction, InitialState, PlantParams, TipForce

if TYPE_CHECKING:
    from acrobot_hil.config.models import AcrobotConfig

Fraction = Annotated[float, Field(ge=0.0, le=1.0)]
# A factor on a model parameter: what an identification leaves wrong (0.5-2 is far beyond a careful one).
Factor = Annotated[float, Field(ge=0.5, le=2.0)]
# Motor defaults of the realistic twin; the perfect twin's are 0 (ideal), unless set explicitly.
REALISTIC_TORQUE_TIME_CONSTANT = 2e-4
REALISTIC_RIPPLE_FRACTION = 0.01


class MotorModel(StrictModel):
    """Motor and current loop between the torque command and the joint.

    Joint torque = torque_constant · gear_ratio · current · (1 + ripple_fraction·sin(ripple_per_rev·θ_a)),
    with the current clamped to ±current_limit and following its demand with a first-order lag.
    Rotor inertia and gear ratio are the true plant's ``rotor_inertia`` and ``gear_ratio`` (they
    change the dynamics, so they live with the plant). The drive reports (0x6077, 0x6078) the
    current it measures, so the lag shows there and the ripple only in the ground-truth torque.
    With ``twin.kind: perfect`` the lag and the ripple default to 0 (an ideal motor) unless set.
    """

    torque_constant: PositiveFloat = Field(default=1.0, description="Motor torque constant (N·m/A, motor side).")
    current_limit: PositiveFloat = Field(default=1000.0, description="Peak current (A).")
    # None = the twin's default, resolved by EmulatorConfig.resolved_motor() where the motor is built. Not
    # resolved in a validator: a dumped config (config show, CLI overrides) would then carry the realistic
    # values into a later `twin.kind: perfect`.
    torque_time_constant: float | None = Field(
        default=None,
        ge=0.0,
        le=1.0,
        description="First-order torque (current-loop) time constant (s); 0 = ideal. null = the twin's: "
        "2e-4 s (a current loop of ~800 Hz bandwidth) on the realistic twin, 0 on the perfect one.",
    )
    ripple_fraction: float | None = Field(
        default=None,
        ge=0.0,
        le=0.5,
        description="Torque ripple/cogging amplitude r: τ·(1 + r·sin(ripple_per_rev·θ_a)). null = the twin's: "
        "0.01 (1 %) on the realistic twin, 0 on the perfect one.",
    )
    ripple_per_rev: int = Field(
        default=60, ge=1, le=100_000, description="Ripple periods per revolution of the active joint θ_a."
    )


class ParamScale(StrictModel):
    """Factors on the config's ``plant`` that give the realistic twin's lengths and masses (~1 %, what a
    careful identification leaves)."""

    l_p: Factor = Field(default=1.01, description="True l_p = this × plant.l_p.")
    l_a: Factor = Field(default=0.99, description="True l_a = this × plant.l_a.")
    m_p: Factor = Field(default=0.99, description="True m_p = this × plant.m_p.")
    m_a: Factor = Field(default=1.01, description="True m_a = this × plant.m_a.")


class TwinConfig(StrictModel):
    """The true plant and sensing behind the emulated bus, unless ``emulator.plant`` is given.

    ``realistic`` (default): the config's ``plant`` with every effect below, none of which the
    controller's model knows: lengths and masses ~1 % off, distributed link inertia with the CoM
    short of the tip, viscous and Coulomb friction at both joints, a geared rotor; and the drive's
    velocity differenced from quantised counts (``emulator.sensing``), the motor's lag and ripple
    (``emulator.motor``). ``perfect``: the true plant is the model itself, velocities are exact
    and the motor ideal (the behaviour before the twin existed). The values below describe the
    true plant directly (they replace any CoM, inertia, friction or rotor of the model); give
    ``emulator.plant`` for a true plant of your own.
    """

    kind: Literal["realistic", "perfect"] = Field(
        default="realistic",
        description="realistic: the model with the effects below; perfect: the model itself, exact sensing, "
        "ideal motor.",
    )
    scale: ParamScale = ParamScale()
    com_fraction_p: float = Field(
        default=0.985, gt=0.0, le=1.0, description="True proximal CoM at this fraction of the true l_p."
    )
    com_fraction_a: float = Field(
        default=0.985, gt=0.0, le=1.0, description="True distal CoM at this fraction of the true l_a."
    )
    inertia_p: NonNegativeFloat = Field(
        default=0.01, le=100.0, description="True proximal link inertia about its CoM (kg·m²)."
    )
    inertia_a: NonNegativeFloat = Field(
        default=0.005, le=100.0, description="True distal link inertia about its CoM (kg·m²)."
    )
    viscous_p: NonNegativeFloat = Field(
        default=0.01, le=100.0, description="Passive joint viscous friction (N·m·s/rad)."
    )
    viscous_a: NonNegativeFloat = Field(
        default=0.02, le=100.0, description="Active joint viscous friction (N·m·s/rad)."
    )
    coulomb_p: NonNegativeFloat = Field(default=0.02, le=100.0, description="Passive joint Coulomb friction (N·m).")
    coulomb_a: NonNegativeFloat = Field(default=0.05, le=100.0, description="Active joint Coulomb friction (N·m).")
    rotor_inertia: NonNegativeFloat = Field(
        default=2e-5, le=1.0, description="Motor rotor inertia (kg·m², motor side; reflected: × gear_ratio²)."
    )
    gear_ratio: float = Field(default=10.0, ge=1.0, le=1000.0, description="Motor turns per joint turn.")

    def build(self, model: PlantParams) -> PlantParams:
        """The true plant: ``model`` with this twin's effects (``kind`` is the caller's business)."""
        s = self.scale
        l_p, l_a = model.l_p * s.l_p, model.l_a * s.l_a
        return model.model_copy(
            update={
                "l_p": l_p,
                "l_a": l_a,
                "m_p": model.m_p * s.m_p,
                "m_a": model.m_a * s.m_a,
                "com_p": self.com_fraction_p * l_p,
                "com_a": self.com_fraction_a * l_a,
                "inertia_p": self.inertia_p,
                "inertia_a": self.inertia_a,
                "friction": Friction(
                    viscous_p=self.viscous_p,
                    viscous_a=self.viscous_a,
                    coulomb_p=self.coulomb_p,
                    coulomb_a=self.coulomb_a,
                    coulomb_smoothing=model.friction.coulomb_smoothing,
                ),
                "rotor_inertia": self.rotor_inertia,
                "gear_ratio": self.gear_ratio,
            }
        )


class SensingConfig(StrictModel):
    """How the drive and the encoder firmware measure (``twin.kind: realistic``; ``perfect`` ignores this
    section: exact velocities, no noise).

    Both nodes sample their quantised position (bus.drive_counts_per_rev, bus.encoder_counts_per_rev) on
    the plant's sub-step grid every ``velocity_sample_time`` and report as velocity (0x606C, 0x6030:01)
    the count difference over that time through a first-order low-pass, as a drive's firmware does: never
    the true velocity. At 131072 counts/rev and 1 ms one count is 0.048 rad/s.
    """

    velocity_sample_time: float = Field(
        default=1e-3,
        gt=0.0,
        le=0.1,
        description="Velocity differencing period (s) of drive and encoder; a whole number of emulator steps.",
    )
    velocity_filter_tau: float = Field(
        default=1e-3, ge=0.0, le=1.0, description="First-order low-pass on the difference (s); 0 = raw difference."
    )
    angle_noise_counts: float = Field(
        default=0.0,
        ge=0.0,
        le=1e6,
        description="Gaussian encoder noise (std, counts) on both positions, seeded by faults.seed; 0 = none.",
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
    plant: PlantParams | None = Field(
        default=None, description="True plant; None = the twin (below) built from the config's plant section."
    )
    twin: TwinConfig = TwinConfig()
    sensing: SensingConfig = SensingConfig()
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

    @model_validator(mode="after")
    def _resolve_twin(self) -> EmulatorConfig:
        if self.step is not None:
            _check_sample_time(self.sensing.velocity_sample_time, self.step)
        return self

    def resolved_motor(self) -> MotorModel:
        """``motor`` with its twin-dependent defaults filled in: the realistic twin's lag and ripple, or 0
        (an ideal motor) on the perfect twin; a value given explicitly stays."""
        realistic = self.twin.kind == "realistic"
        m = self.motor
        lag = m.torque_time_constant
        rip = m.ripple_fraction
        return m.model_copy(
            update={
                "torque_time_constant": (REALISTIC_TORQUE_TIME_CONSTANT if realistic else 0.0) if lag is None else lag,
                "ripple_fraction": (REALISTIC_RIPPLE_FRACTION if realistic else 0.0) if rip is None else rip,
            }
        )


def _check_sample_time(sample_time: float, step: float) -> None:
    ratio = sample_time / step
    if ratio < 1.0 - 1e-9 or abs(ratio - round(ratio)) > 1e-6 * max(1.0, ratio):
        raise ValueError(
            f"sensing.velocity_sample_time={sample_time} s must be a whole number of emulator steps ({step} s)"
        )


def emulator_step(cfg: AcrobotConfig) -> float:
    """The emulator's RK4 sub-step (s): ``emulator.step``, else ``sim.step``."""
    return cfg.emulator.step if cfg.emulator.step is not None else cfg.sim.step


def sample_substeps(cfg: AcrobotConfig) -> int:
    """Emulator sub-steps per velocity sample (``sensing.velocity_sample_time`` / the step); ValueError
    when the sample time is not a whole number of steps."""
    step = emulator_step(cfg)
    _check_sample_time(cfg.emulator.sensing.velocity_sample_time, step)
    return max(1, round(cfg.emulator.sensing.velocity_sample_time / step))


def true_plant(cfg: AcrobotConfig) -> PlantParams:
    """The plant behind the bus, the one resolver everything uses (emulator, ``sim``, tests):
    ``emulator.plant`` if given; else the config's ``plant`` (``twin.kind: perfect``); else the realistic
    twin built from it."""
    emu = cfg.emulator
    if emu.plant is not None:
        return emu.plant
    if emu.twin.kind == "perfect":
        return cfg.plant
    return emu.twin.build(cfg.plant)
