"""The MPC on the rig's terms: behind the estimator stage, on the realistic twin, with quantised sensing.

What ``sim`` simulates by default (``acrobot_hil.sim.simulate``): the realistic twin (~1 % model error, friction,
distributed inertia, a geared rotor), angles quantised to the bus's counts (θ_p 65536, θ_a 131072 per rev),
velocities differenced from them at 1 kHz through a 1 ms low-pass, the motor's 0.2 ms lag and 1 % ripple.
Numbers quoted as "measured" come from ``bench/evidence/push_sweep.py`` (docs/mpc.md).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from acrobot_hil.config import load_config
from acrobot_hil.config.models import AcrobotConfig, InitialState
from acrobot_hil.control import make_controller
from acrobot_hil.control.mpc import MpcController
from acrobot_hil.dynamics import JointState
from acrobot_hil.estimation import EstimatedController
from acrobot_hil.sim import simulate
from acrobot_hil.sim.paper import FIG4_FORCE

REPO = Path(__file__).resolve().parents[2]
PAPER = load_config(REPO / "configs" / "paper.yaml")
LIMIT = 150.0  # N·m


def _cfg(
    *, twin: str = "realistic", estimator: str = "kalman", walk: float = 1.0, accel: float = 0.01, **mpc: Any
) -> AcrobotConfig:
    """The Fig. 4 case (upright, 5 N at the tip for 3 s, |τ_a| ≤ 150 N·m) with the rig settings of docs/mpc.md:
    the Kalman stage with a quiet acceleration model (accel_noise 0.01), d̂_a only, the tracking loop."""
    data = PAPER.model_dump()
    data["limits"]["torque"] = LIMIT
    data["controller"]["kind"] = "mpc"
    data["controller"]["mpc"].update({"solve": "inline", "tracking": True, "disturbance": "active", **mpc})
    data["emulator"]["twin"]["kind"] = twin
    data["estimator"].update({"kind": estimator, "disturbance_walk": walk, "accel_noise": accel})
    data["sim"].update({"initial": InitialState().model_dump(), "disturbances": [FIG4_FORCE.model_dump()]})
    return AcrobotConfig.model_validate(data)


def _behind_stage(cfg: AcrobotConfig) -> tuple[EstimatedController, MpcController]:
    ctl = make_controller("mpc", cfg)
    assert isinstance(ctl, EstimatedController) and isinstance(ctl.inner, MpcController)
    return ctl, ctl.inner


# -- one estimator, not two ------------------------------------------------------------------------


def test_behind_the_estimator_the_plan_uses_the_filters_disturbance_estimate() -> None:
    ctl, mpc = _behind_stage(_cfg(disturbance="auto"))
    assert mpc.disturbance_source == "estimator"
    x = JointState(0.05, -0.1, 0.0, 0.0)
    for k in range(60):  # a few re-plans; the filter's d̂ moves off zero as the model and the state disagree
        ctl.torque(JointState(x.theta_p, x.theta_a + 1e-4 * k, 0.0, 0.0), k * 1e-3)
    e = ctl.last_estimate
    assert e is not None and abs(e.d_a) > 1e-3
    # What the plan was given this cycle is the filter's estimate itself, not a second observer's.
    assert mpc.last_disturbance == (float(e.d_p), float(e.d_a))
    assert mpc.observer._p_hat is None  # the MPC's own observer never ran


def test_active_setting_plans_with_the_filters_elbow_estimate_only() -> None:
    ctl, mpc = _behind_stage(_cfg())
    assert mpc.disturbance_source == "estimator"
    for k in range(60):
        ctl.torque(JointState(0.05, -0.1 + 1e-4 * k, 0.0, 0.0), k * 1e-3)
    e = ctl.last_estimate
    assert e is not None and abs(e.d_p) > 1e-3 and abs(e.d_a) > 1e-3
    assert mpc.last_disturbance == (0.0, float(e.d_a))
    # Without the estimator stage the same setting keeps only the MPC's own observer's d̂_a.
    alone = make_controller("mpc", _cfg(estimator="none"))
    assert isinstance(alone, MpcController) and alone.disturbance_source == "observer"
    for k in range(60):
        alone.torque(JointState(0.05, -0.1 + 1e-4 * k, 0.0, 0.0), k * 1e-3)
    assert alone.last_disturbance[0] == 0.0 and alone.last_disturbance[1] != 0.0


def test_disturbance_setting_picks_the_source() -> None:
    _, own = _behind_stage(_cfg(disturbance="observer"))
    assert own.disturbance_source == "observer"
    _, off = _behind_stage(_cfg(disturbance="none"))
    assert off.disturbance_source == "none"
    alone = make_controller("mpc", _cfg(estimator="none"))
    assert isinstance(alone, MpcController) and alone.disturbance_source == "observer"
    # The stage cancels d̂_a after the law (estimator.use_disturbance): the plan must not hold it a second time.
    data = _cfg(disturbance="auto").model_dump()
    data["estimator"]["use_disturbance"] = True
    ctl, mpc = _behind_stage(AcrobotConfig.model_validate(data))
    for k in range(60):
        ctl.torque(JointState(0.05, -0.1 + 1e-4 * k, 0.0, 0.0), k * 1e-3)
    assert ctl.last_estimate is not None and abs(ctl.last_estimate.d_a) > 1e-3
    assert mpc.last_disturbance[1] == 0.0 and mpc.last_disturbance[0] == float(ctl.last_estimate.d_p)


# -- the Fig. 4 push on the realistic twin ---------------------------------------------------------


def test_fig4_push_on_the_realistic_twin_behind_the_estimator_converges_within_the_bound() -> None:
    """Issue 12 section 4: on the realistic twin, from quantised encoders (the rates are the filter's, from the
    quantised angles), behind the one estimator and with the nominal model, the MPC recovers the Fig. 4 push
    within 150 N·m and CONVERGES by the one criterion (θ_a unwrapped)."""
    cfg = _cfg()
    ctl, mpc = _behind_stage(cfg)
    res = simulate(cfg, ctl)
    a = res.arrays()
    # The torque the controller returned (before the simulator's clamp to limits.torque).
    raw = np.abs([s.tau_raw for s in res.samples])
    assert np.isfinite(raw).all()
    assert float(raw.max()) <= LIMIT + 1e-9
    assert float(raw.max()) >= 0.9 * LIMIT  # it needed the bound (measured: all of it)
    # θ_a as integrated, not modulo 2π: the elbow swung (measured 2.0 rad) but never went over the bottom.
    theta_a = a["theta_a"]
    assert 1.0 < float(np.abs(theta_a).max()) < np.pi
    assert res.converged
    # Tighter than the criterion's 2° (0.035 rad): measured 0.0025 rad and 0.072 rad/s over the last second;
    # before the fix (d̂_p in the plan) 0.26 rad off, and 0.20 rad/s of hunting with accel_noise 0.1.
    tail = a["t"] >= a["t"][-1] - 1.0
    assert float(np.abs(theta_a[tail]).max()) <= 0.01
    assert float(np.abs(a["theta_p"][tail]).max()) <= 0.01
    assert float(np.abs(a["omega_a"][tail]).max()) <= 0.1
    assert mpc.stats.failed == 0
    assert mpc.disturbance_source == "estimator"


@pytest.mark.parametrize(("disturbance", "converges"), [("active", True), ("none", False)])
def test_offset_free_an_unknown_drive_torque_offset(
    disturbance: str, converges: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A constant 3 N·m the drive adds to every command (the controller and its filter do not know of it): with
    d̂_a in the plan (``active``) the MPC still converges to upright; without (``none``) it ends off upright.
    Measured: final θ_a −0.0004 rad with, −0.040 rad (over the 2° band) without."""
    cfg = _cfg(disturbance=disturbance)
    ctl, mpc = _behind_stage(cfg)
    law = ctl.torque
    monkeypatch.setattr(ctl, "torque", lambda s, t: law(s, t) + 3.0)
    res = simulate(cfg, ctl)
    assert not res.diverged
    assert bool(res.converged) is converges
    if converges:
        assert abs(res.final.theta_a) <= 0.01
        assert mpc.last_disturbance[0] == 0.0 and abs(mpc.last_disturbance[1] - 3.0) < 0.5  # measured 2.98
    else:
        assert abs(res.final.theta_a) > 0.02


def test_fig4_with_the_filters_passive_joint_estimate_in_the_plan_does_not_converge() -> None:
    """Why ``disturbance: active``: the same case planning with both d̂ (``auto``) stays up but ends off upright,
    held there by a stale d̂_p (measured: final θ_a 0.26 rad with walk 0.1; docs/mpc.md)."""
    cfg = _cfg(disturbance="auto", walk=0.1, accel=0.1)
    res = simulate(cfg, _behind_stage(cfg)[0])
    assert not res.diverged and not res.converged
    assert abs(res.final.theta_a) >= 0.1


# -- the write-up, measured: the observer is not what recovers 5 N ----------------------------------


@pytest.mark.parametrize("force", [5.0])
def test_perfect_twin_5n_recovers_without_any_disturbance_estimate(force: float) -> None:
    """Issue 12 section 5: at 5 N the MPC recovers with d̂ = 0, using far less than the 150 N·m (measured 73)."""
    cfg = _cfg(twin="perfect", estimator="none", disturbance="none", tracking=False)
    ctl = make_controller("mpc", cfg)
    assert isinstance(ctl, MpcController) and ctl.disturbance_source == "none"
    res = simulate(cfg, ctl)
    raw = float(np.abs([s.tau_raw for s in res.samples]).max())
    assert res.converged  # the one criterion: θ_a unwrapped
    assert 50.0 <= raw <= 100.0, raw  # measured 73 N·m
    assert ctl.last_disturbance == (0.0, 0.0)
