"""Config of the nonlinear model-predictive balance controller (``kind: mpc``)."""

from __future__ import annotations

import math
from typing import Literal

from pydantic import Field, PositiveFloat

from acrobot_hil.config.base import NonNegFloat, StrictModel


class MpcSettings(StrictModel):
    """Horizon, weights and observer of the MPC, plus how its solves are scheduled.

    The cost is Σ h·[(x−x_eq)ᵀ Q (x−x_eq) + r (τ_a−τ_eq)²] + terminal (x_N−x_eq)ᵀ P (x_N−x_eq),
    with P from the continuous Riccati equation of the same Q, r at upright, and x_eq the
    equilibrium that holds the estimated disturbance (θ_a = 0, the whole Acrobot leaning).
    """

    # Upper bounds keep the CasADi problem (built when the controller is) a size that builds in seconds.
    horizon_steps: int = Field(default=30, ge=1, le=1000, description="Shooting intervals in the horizon.")
    step: PositiveFloat = Field(
        default=0.05, description="Interval length (s); also the re-planning period (the plan's input is held)."
    )
    rk4_substeps: int = Field(default=2, ge=1, le=100, description="RK4 steps per interval in the prediction model.")
    q: tuple[NonNegFloat, NonNegFloat, NonNegFloat, NonNegFloat] = (10.0, 1.0, 0.1, 0.1)
    r: PositiveFloat = Field(default=1e-4, description="Weight on τ_a (1/(N·m)² s).")
    sqp_iterations: int = Field(
        default=1,
        ge=1,
        le=100,
        description="SQP iterations per re-plan; 1 = real-time iteration from the shifted last plan.",
    )
    observer_gain: PositiveFloat = Field(
        default=20.0,
        description="Momentum-observer bandwidth (1/s): the disturbance estimate's time constant is 1/gain.",
    )
    # Past π/2 the leaning equilibrium is no longer "above" the base; the clamp would also fold back.
    max_lean: float = Field(
        default=0.5,
        gt=0.0,
        lt=math.pi / 2,
        description="Largest lean (rad) of the equilibrium the plan aims for under a disturbance.",
    )
    torque_limit: PositiveFloat | None = Field(
        default=None,
        description="|τ_a| bound inside the optimisation (N·m); None = limits.torque, and never above it.",
    )
    disturbance: Literal["auto", "active", "observer", "none"] = Field(
        default="auto",
        description="Where the plan's disturbance estimate d̂ comes from. auto: the estimator stage's (estimator.kind: "
        "kalman) when the MPC runs behind it, else the MPC's own momentum observer; active: the same source, but only "
        "the active joint's d̂_a (d̂_p = 0; the offset-free setting for the rig, docs/mpc.md); observer: always its "
        "own; none: d̂ = 0 (no disturbance estimate).",
    )
    tracking: bool = Field(
        default=False,
        description="Between re-plans, close a loop at the control rate around the plan: "
        "τ = τ_plan − K (x̂ − x_plan(t)), K the upright LQR gain for q and tracking_r, while the state is within "
        "tracking_band of the plan. For quantised sensing (docs/mpc.md); off = the plan's input alone, as before.",
    )
    tracking_r: PositiveFloat = Field(
        default=1e-3, description="Weight on τ_a of the tracking loop's LQR gain (1/(N·m)²); smaller = stiffer."
    )
    tracking_band: NonNegFloat = Field(
        default=1.0,
        description="The tracking loop acts while |x̂ − x_plan| ≤ this × (0.05 rad, 0.05 rad, 0.5 rad/s, 0.5 rad/s).",
    )
    solve: Literal["auto", "inline", "background"] = Field(
        default="auto",
        description="Where re-plans are solved. inline: in the control call, deterministic (simulation, lockstep, "
        "sweeps). background: in a worker thread, so a wall-clock loop never waits for the optimiser; each plan is "
        "applied from the time its state was measured. auto: background in the service's wall-clock loop, inline "
        "everywhere else (resolved by the service when it builds the controller).",
    )


def resolve_solve(settings: MpcSettings, wall_clock: bool) -> MpcSettings:
    """``settings`` with ``solve: auto`` made concrete for a run that is (or is not) paced by the wall clock."""
    if settings.solve != "auto":
        return settings
    return settings.model_copy(update={"solve": "background" if wall_clock else "inline"})
