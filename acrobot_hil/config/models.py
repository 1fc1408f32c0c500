"""Validated configuration models.

Every quantity is SI (m, kg, s, rad, N, N·m). A field may take degrees only
when its name ends in ``_deg``; such fields are resolved to radians by the
model itself, so downstream code never sees degrees.
"""

from __future__ import annotations

import math
from typing import Literal

from pydantic import Field, PositiveFloat, model_validator

from acrobot_hil.config.adaptive import AdaptiveSettings
from acrobot_hil.config.base import MAX_SIM_DURATION, NonNegFloat, StrictModel
from acrobot_hil.config.dither import DitherSettings
from acrobot_hil.config.estimator import EstimatorSettings
from acrobot_hil.config.lqr_integral import LqrIntegralGains
from acrobot_hil.config.mpc import MpcSettings
from acrobot_hil.config.sysid import ExcitationSettings
from acrobot_hil.controller_names import ControllerKind


class Friction(StrictModel):
    """Joint friction of the plant: viscous (N·m·s/rad) and Coulomb (N·m)."""

    viscous_p: NonNegFloat = 0.0
    viscous_a: NonNegFloat = 0.0
    coulomb_p: NonNegFloat = 0.0
    coulomb_a: NonNegFloat = 0.0
    coulomb_smoothing: PositiveFloat = Field(
        default=1e-3,
        description="Velocity (rad/s) over which Coulomb friction ramps through zero (tanh).",
    )


class PlantParams(StrictModel):
    """Inertial parameters of the Acrobot.

    The defaults are the paper's section IV point-mass model: massless links with
    point masses at their tips. Setting ``com_*``/``inertia_*`` gives the
    distributed-inertia model; ``rotor_inertia``/``gear_ratio`` add a geared motor
    at the active joint.
    """

    l_p: PositiveFloat = 0.75
    l_a: PositiveFloat = 0.5
    m_p: PositiveFloat = 7.0
    m_a: PositiveFloat = 8.0
    g: PositiveFloat = 9.81
    com_p: PositiveFloat | None = Field(
        default=None, description="Distance base→proximal CoM (m); None = at the tip (paper)."
    )
    com_a: PositiveFloat | None = Field(
        default=None, description="Distance elbow→distal CoM (m); None = at the tip (paper)."
    )
    inertia_p: NonNegFloat = Field(default=0.0, description="Proximal link inertia about its CoM (kg·m²).")
    inertia_a: NonNegFloat = Field(default=0.0, description="Distal link inertia about its CoM (kg·m²).")
    friction: Friction = Friction()
    rotor_inertia: NonNegFloat = Field(default=0.0, description="Motor rotor inertia (kg·m²), motor side.")
    gear_ratio: PositiveFloat = Field(default=1.0, description="Motor turns per joint turn.")

    @model_validator(mode="after")
    def _com_inside_link(self) -> PlantParams:
        if self.com_p is not None and self.com_p > self.l_p:
            raise ValueError(f"com_p={self.com_p} lies beyond the proximal link (l_p={self.l_p})")
        if self.com_a is not None and self.com_a > self.l_a:
            raise ValueError(f"com_a={self.com_a} lies beyond the distal link (l_a={self.l_a})")
        return self

    def scaled(self, **factors: float) -> PlantParams:
        """A copy with the named fields multiplied, e.g. ``scaled(m_p=1.1)`` (model mismatch)."""
        return self.model_copy(update={k: getattr(self, k) * v for k, v in factors.items()})


class PostureLoop(StrictModel):
    """Outer posture loop of the ``kapitza`` variant (not in the paper; ``kapitza-literal`` ignores it).

    The literal law (eqs 25–28) leaves the posture and the angular momentum about the base unregulated at
    first order (a double zero eigenvalue at upright); this term closes that loop:

    θ_sdes = θ_des + clamp(k_p·θ_p + k_a·θ_a + d_p·θ̇_p + d_a·θ̇_a + k_i·∫θ_a dt, ±limit).

    Gains left unset (all five ``null``, the default) are DERIVED from the controller's model when the
    controller is built (``acrobot_hil.control.posture``): the gains for which the law linearised at the
    upright equals the LQR state feedback, augmented with ∫θ_a dt, with weights ``q``/``q_integral``/``r``
    on that model, so a different (identified) plant gets its own gains. The integral is off by default
    (``q_integral: 0``): against Coulomb friction at the base joint it did not help (docs/controllers.md).
    Any gain given explicitly makes the loop explicit: the given
    values are used as they are and the unset ones are 0 (the earlier two-gain loop was k_a = −0.009,
    d_a = −0.023 s, ``acrobot_hil.control.tuning.tune_posture``).
    """

    k_a: float | None = Field(default=None, description="θ_sdes gain on θ_a (rad/rad); null = derived.")
    d_a: float | None = Field(default=None, description="θ_sdes gain on θ̇_a (s); null = derived.")
    k_p: float | None = Field(default=None, description="θ_sdes gain on θ_p (rad/rad); null = derived.")
    d_p: float | None = Field(default=None, description="θ_sdes gain on θ̇_p (s); null = derived.")
    k_i: float | None = Field(
        default=None, description="θ_sdes gain on the integral ∫θ_a dt (1/s); null = derived (0 when others are set)."
    )
    limit: PositiveFloat = Field(default=0.1, description="Clamp on the posture term |Δθ_sdes| (rad).")
    q: tuple[NonNegFloat, NonNegFloat, NonNegFloat, NonNegFloat] = Field(
        default=(100.0, 100.0, 10.0, 10.0),
        description="Derived gains only: LQR state weights on (θ_p, θ_a, θ̇_p, θ̇_a) the upright linearisation matches.",
    )
    r: PositiveFloat = Field(default=1.0, description="Derived gains only: LQR weight on τ_a.")
    q_integral: NonNegFloat = Field(
        default=0.0,
        le=1e9,
        description="Derived gains only: LQR weight on ∫θ_a dt (1/(rad² s²)); 0 (default) = no integral action.",
    )
    integral_limit: PositiveFloat = Field(
        default=0.5, le=100.0, description="Clamp on |∫θ_a dt| (rad·s), anti-windup; frozen while the clamp is active."
    )

    @property
    def derived(self) -> bool:
        """True when no gain is given: the controller derives all five from its model."""
        return self.k_a is None and self.d_a is None and self.k_p is None and self.d_p is None and self.k_i is None


class KapitzaGains(StrictModel):
    """Gains and options of the paper's CoM single-inverted-pendulum law (eqs 8–28).

    Gains are section IV's. The interpretation options apply to the ``kapitza`` variant;
    ``kapitza-literal`` always uses the literal reading of each (see ``acrobot_hil.control.kapitza``).
    """

    k_p_theta: float = 900.0
    k_d_theta: float = 900.0
    k_p_r: float = 350.0
    k_d_r: float = -900.0
    theta_des: float = Field(default=0.0, description="Desired CoM angle θ_sdes (rad).")
    r_des: PositiveFloat | None = Field(
        default=None, description="Desired CoM radius (m); None = fully extended CoM radius."
    )
    inertia: Literal["point_mass", "unit"] = Field(
        default="point_mass", description="I_s reading: m_s r_s² or 1 (eq. 18 then reads as an acceleration)."
    )
    gravity_term: Literal["literal", "torque"] = Field(
        default="literal", description="eqs 8/18: m_s g sinθ_s as printed, or the torque m_s g r_s sinθ_s."
    )
    coriolis_term: Literal["literal", "physical"] = Field(
        default="literal", description="eqs 8/18: m_s r_s θ̇_s ṙ_s as printed, or 2 m_s r_s θ̇_s ṙ_s."
    )
    centripetal_sign: Literal["literal", "physical"] = Field(
        default="literal", description="eq. 22's G: +m_s r_s θ̇_s² as printed, or the physical −m_s r_s θ̇_s²."
    )
    virtual_force: Literal["diagonal", "full"] = Field(
        default="diagonal", description="eqs 19–20: J_CoMᵀ rows / diagonal of M (printed), or full M⁻¹J_CoMᵀ."
    )
    posture: PostureLoop = PostureLoop()


class LqrWeights(StrictModel):
    """Diagonal LQR weights on (θ_p, θ_a, θ̇_p, θ̇_a) and on τ_a."""

    q: tuple[NonNegFloat, NonNegFloat, NonNegFloat, NonNegFloat] = (100.0, 100.0, 10.0, 10.0)
    r: PositiveFloat = 1.0
    discrete: bool = Field(
        default=False,
        description="Design on the zero-order-hold discretisation at sim.control_rate (discrete ARE).",
    )
    design: Literal["nominal", "robust"] = Field(
        default="nominal",
        description="nominal: the LQR gain; robust: that gain re-optimised for the worst transient over the model "
        "±robust_spread in each of m_p, m_a, l_p, l_a, estimator in the loop (control.robust_gain).",
    )
    robust_spread: float = Field(
        default=0.035, gt=0.0, le=0.2, description="design robust only: the plant set's factor spread (±, 1 = 100 %)."
    )
    robust_gain_bound: float = Field(
        default=10.0, ge=1.0, le=1000.0, description="design robust only: each gain within ×/÷ this of the LQR's."
    )
    gain_factors: tuple[PositiveFloat, PositiveFloat, PositiveFloat, PositiveFloat] | None = Field(
        default=None,
        description="Multiply the designed gain entrywise (θ_p, θ_a, θ̇_p, θ̇_a) by these; written by "
        "python -m acrobot_hil.control.scenario_gain (docs/controllers.md). None = 1, 1, 1, 1.",
    )


class PflGains(StrictModel):
    """Collocated partial feedback linearisation (Spong 1995): τ_a makes θ̈_a = v.

    The outer loop v = −K·(θ_p, θ_a, θ̇_p, θ̇_a) is an LQR on the linearisation of the
    PFL-reduced system (θ̈_a = v, passive joint driven through the coupling), with these weights.
    """

    q: tuple[NonNegFloat, NonNegFloat, NonNegFloat, NonNegFloat] = (100.0, 100.0, 10.0, 10.0)
    r: PositiveFloat = Field(default=1.0, description="Weight on v (rad/s²)².")
    v_limit: PositiveFloat = Field(default=200.0, description="Clamp on the commanded θ̈_a (rad/s²).")


class ControllerConfig(StrictModel):
    kind: ControllerKind = "kapitza"
    kapitza: KapitzaGains = KapitzaGains()
    lqr: LqrWeights = LqrWeights()
    pfl: PflGains = PflGains()
    lqr_integral: LqrIntegralGains = LqrIntegralGains()
    mpc: MpcSettings = MpcSettings()
    adaptive: AdaptiveSettings = AdaptiveSettings()
    sysid: ExcitationSettings = ExcitationSettings()
    dither: DitherSettings = DitherSettings()
    model: PlantParams | None = Field(
        default=None, description="The controller's model of the plant; None = the plant itself."
    )


class Limits(StrictModel):
    """Safety envelope, enforced by the host safety layer and checked by the audit."""

    torque: PositiveFloat = Field(default=500.0, description="|τ_a| clamp (N·m).")
    joint_velocity: PositiveFloat = Field(default=30.0, description="|θ̇_p|, |θ̇_a| limit (rad/s).")
    posture: Literal["upright", "hanging"] = Field(
        default="upright",
        description="Equilibrium the angle limits are measured from: upright (balance) or hanging (sysid runs).",
    )
    theta_p_max: PositiveFloat = Field(
        default=math.radians(120.0), description="|θ_p| limit (rad), from the posture's equilibrium."
    )
    theta_a_max: PositiveFloat = Field(default=math.radians(170.0), description="|θ_a| limit (rad).")
    com_angle_max: PositiveFloat = Field(
        default=math.radians(90.0), description="|θ_s| limit (rad), from the posture's equilibrium."
    )
    torque_tracking_tolerance: PositiveFloat = Field(
        default=50.0, description="Largest |measured − commanded| drive torque (N·m) the run tolerates."
    )
    torque_tracking_time: float = Field(
        default=0.05, gt=0.0, le=60.0, description="How long (s) the torque error may exceed its tolerance."
    )
    torque_tracking_lag_cycles: int = Field(
        default=2,
        ge=1,
        le=100,
        description="Cycles from an RPDO to the TPDO that reports its torque (CiA-402 CST: applied at the "
        "next SYNC, reported at the one after).",
    )


class InitialState(StrictModel):
    """Initial joint state. Angles in rad unless given through the ``_deg`` fields."""

    theta_p: float = 0.0
    theta_a: float = 0.0
    omega_p: float = 0.0
    omega_a: float = 0.0
    theta_p_deg: float | None = None
    theta_a_deg: float | None = None

    @model_validator(mode="after")
    def _resolve_degrees(self) -> InitialState:
        # Resolve once, here, so the rest of the code sees radians only.
        if self.theta_p_deg is not None:
            object.__setattr__(self, "theta_p", math.radians(self.theta_p_deg))
            object.__setattr__(self, "theta_p_deg", None)
        if self.theta_a_deg is not None:
            object.__setattr__(self, "theta_a", math.radians(self.theta_a_deg))
            object.__setattr__(self, "theta_a_deg", None)
        return self


class TipForce(StrictModel):
    """A Cartesian force (N) at the distal tip, active for t_start <= t < t_end (s)."""

    t_start: NonNegFloat
    t_end: NonNegFloat
    fx: float = 0.0
    fy: float = 0.0

    @model_validator(mode="after")
    def _ordered(self) -> TipForce:
        if self.t_end <= self.t_start:
            raise ValueError(f"t_end={self.t_end} must be after t_start={self.t_start}")
        return self


class SimSettings(StrictModel):
    duration: PositiveFloat = Field(default=10.0, le=MAX_SIM_DURATION, description="Simulated time (s), at most 1 h.")
    step: float = Field(default=1e-4, ge=1e-6, le=0.1, description="RK4 plant step (s), 1 µs to 0.1 s.")
    control_rate: float = Field(
        default=1000.0, gt=0.0, le=100_000.0, description="Controller rate (Hz), zero-order hold."
    )
    seed: int = 0
    initial: InitialState = InitialState()
    disturbances: tuple[TipForce, ...] = ()
    torque_saturation: bool = True
    encoder_counts_per_rev: int | None = Field(default=None, gt=0, description="Quantise measured angles.")
    measurement_delay: float = Field(default=0.0, ge=0.0, le=1.0, description="Delay of the measured state (s).")
    angle_noise_std: NonNegFloat = 0.0
    velocity_noise_std: NonNegFloat = 0.0
    torque_noise_std: NonNegFloat = 0.0
    log_rate: PositiveFloat = Field(default=1000.0, description="Rate of logged samples (Hz).")

    @model_validator(mode="after")
    def _rates_consistent(self) -> SimSettings:
        ratio = 1.0 / (self.control_rate * self.step)
        if ratio < 1.0 - 1e-9 or abs(ratio - round(ratio)) > 1e-6:
            raise ValueError(
                f"control period 1/{self.control_rate} Hz must be a whole number of plant steps ({self.step} s)"
            )
        return self


# Section modules import PlantParams and friends from this (then partly loaded) module, so they come last.
from acrobot_hil.config.audit import AuditLimits  # noqa: E402
from acrobot_hil.config.bus import BusConfig  # noqa: E402
from acrobot_hil.config.emulator import EmulatorConfig, sample_substeps  # noqa: E402
from acrobot_hil.config.runtime import RuntimeConfig  # noqa: E402


class AcrobotConfig(StrictModel):
    """Top-level configuration file."""

    plant: PlantParams = PlantParams()
    controller: ControllerConfig = ControllerConfig()
    limits: Limits = Limits()
    sim: SimSettings = SimSettings()
    bus: BusConfig = BusConfig()
    emulator: EmulatorConfig = EmulatorConfig()
    runtime: RuntimeConfig = RuntimeConfig()
    audit: AuditLimits = AuditLimits()
    estimator: EstimatorSettings = EstimatorSettings()

    @property
    def controller_model(self) -> PlantParams:
        return self.controller.model if self.controller.model is not None else self.plant

    @model_validator(mode="after")
    def _velocity_sample_time_whole_steps(self) -> AcrobotConfig:
        sample_substeps(self)  # the emulator's step may come from sim.step: checked here, with both known
        return self
