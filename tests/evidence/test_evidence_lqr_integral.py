"""LQR with integral action: same law on floats and arrays; holds a push plain LQR loses."""

from __future__ import annotations

import math

import numpy as np
import pytest

from acrobot_hil.config import parse_config
from acrobot_hil.config.models import AcrobotConfig, TipForce
from acrobot_hil.control import make_controller
from acrobot_hil.control.lqr_integral import LqrIntegralController, linearise, lqr_integral_gain
from acrobot_hil.dynamics import JointState
from acrobot_hil.sim import simulate
from acrobot_hil.sim.batch import BatchSettings, CaseParams, Outcome, simulate_batch

CFG = AcrobotConfig()
PUSH_N = 1.0  # N along +x at the distal tip, t in [0, 3) s, starting upright
PEAK_RAW = 32.34  # N·m: largest |τ_a| the law asks for on that push (measured, both integrators)


def test_registered_and_config_driven() -> None:
    ctl = make_controller("lqr-integral", CFG)
    assert isinstance(ctl, LqrIntegralController)
    g = CFG.controller.lqr_integral
    assert ctl.gain == pytest.approx(lqr_integral_gain(CFG.plant, g.q, g.q_integral, g.r))


def test_gain_stabilises_the_augmented_linearisation() -> None:
    a, b = linearise(CFG.plant)
    k = lqr_integral_gain(CFG.plant, (1000.0, 100.0, 10.0, 10.0), 1000.0, 0.01)
    a_aug = np.zeros((5, 5))
    a_aug[:4, :4] = a
    a_aug[4, 0] = 1.0
    b_aug = np.vstack([b, [[0.0]]])
    assert np.linalg.eigvals(a_aug - b_aug @ k.reshape(1, 5)).real.max() < 0.0
    assert np.linalg.eigvals(a).real.max() > 0.0  # the upright itself is unstable


def test_scalar_and_batch_laws_agree_including_integrator_state() -> None:
    rng = np.random.default_rng(5)
    states = [JointState(*rng.uniform(-0.1, 0.1, (4, 3))) for _ in range(50)]
    b_ctl = make_controller("lqr-integral", CFG)
    per_case = [make_controller("lqr-integral", CFG) for _ in range(3)]
    for k, st in enumerate(states):
        t = k * 1e-3
        batch = b_ctl.torque_batch(st, t)
        scalar = [c.torque(JointState(*(float(v[i]) for v in st)), t) for i, c in enumerate(per_case)]
        np.testing.assert_allclose(batch, scalar, rtol=1e-12, atol=1e-9)


def test_integrator_trims_a_constant_offset_away_and_reset_clears_it() -> None:
    ctl = make_controller("lqr-integral", CFG)
    s = JointState(0.01, 0.0, 0.0, 0.0)
    first = ctl.torque(s, 0.0)
    for k in range(1, 101):
        last = ctl.torque(s, k * 1e-3)
    assert last != first  # the integral term has grown
    ctl.reset()
    assert ctl.torque(s, 0.0) == first


def _frozen(ctl: LqrIntegralController, s: JointState) -> bool:
    """Whether the integrator stands still at state ``s``: the raw torque of calls 10 ms apart.

    A call integrates after computing its torque, so the third call is the first to see a change."""
    ctl.reset()
    first = ctl.torque(s, 0.0)
    ctl.torque(s, 0.01)
    return ctl.torque(s, 0.02) == first


@pytest.mark.parametrize(
    ("limit", "configured", "bound"),
    [(100.0, None, 100.0), (100.0, 40.0, 40.0), (100.0, 400.0, 100.0)],
    ids=["default-is-limits", "configured-lower", "never-above-limits"],
)
def test_integration_stops_above_limits_torque_unless_configured_lower(
    limit: float, configured: float | None, bound: float
) -> None:
    cfg = parse_config({"limits": {"torque": limit}, "controller": {"lqr_integral": {"torque_limit": configured}}})
    ctl = make_controller("lqr-integral", cfg)
    assert isinstance(ctl, LqrIntegralController)
    assert ctl.torque_limit == bound
    k_p = float(ctl.gain[0])
    for share, frozen in ((0.9, False), (1.1, True), (1.6, True)):
        # θ_p alone, sized so that the law's raw output is share × bound (the integral starts at 0).
        s = JointState(-share * bound / k_p, 0.0, 0.0, 0.0)
        ctl.reset()
        assert abs(ctl.torque(s, 0.0)) == pytest.approx(share * bound, rel=1e-12)
        assert _frozen(ctl, s) is frozen, (share, bound)
    # The batch law keeps the same bound, case by case.
    shares = np.array([0.9, 1.1])
    batch = JointState(-shares * bound / k_p, np.zeros(2), np.zeros(2), np.zeros(2))
    ctl.reset()
    u0 = ctl.torque_batch(batch, 0.0)
    ctl.torque_batch(batch, 0.01)
    u2 = ctl.torque_batch(batch, 0.02)
    assert (u2 != u0).tolist() == [True, False]


def _push_cfg(kind: str) -> AcrobotConfig:
    return parse_config(
        {
            "controller": {"kind": kind},
            "limits": {"torque": 150.0},
            "emulator": {"twin": {"kind": "perfect"}},  # the batch twin of this run is on the model itself
            "sim": {
                "duration": 10.0,
                "step": 5e-4,
                "control_rate": 1000.0,
                "log_rate": 10.0,
                "disturbances": [{"t_start": 0.0, "t_end": 3.0, "fx": PUSH_N}],
            },
        }
    )


def test_plain_lqr_loses_the_same_push() -> None:
    cfg = _push_cfg("lqr")
    res = simulate(cfg, make_controller("lqr", cfg))
    assert not res.converged


@pytest.mark.slow
def test_recovers_from_the_push_in_the_batch_integrator() -> None:
    st = BatchSettings(duration=10.0, step=1e-3, disturbances=(TipForce(t_start=0.0, t_end=3.0, fx=PUSH_N),))
    init = JointState(*np.zeros((4, 1)))
    cases = CaseParams.uniform(1, CFG.plant, st, torque_limit=150.0)
    res = simulate_batch(CFG.plant, lambda: make_controller("lqr-integral", CFG), init, st, cases)
    assert res.outcome.tolist() == [Outcome.CONVERGED]
    # What the law itself asked for, before the batch simulator's clamp at 150 N·m: it recovers
    # without ever reaching the bound (docs/findings.md: peak 32 N·m), so neither clamp nor anti-windup acted.
    assert res.peak_torque_raw[0] == pytest.approx(PEAK_RAW, abs=0.5)
    assert res.peak_torque_raw[0] <= 150.0


def test_recovers_through_the_scalar_interface_in_the_offline_simulator() -> None:
    cfg = _push_cfg("lqr-integral")
    res = simulate(cfg, make_controller("lqr-integral", cfg))
    assert res.converged
    raw = max(abs(s.tau_raw) for s in res.samples)  # the law's output, before the simulator's clamp
    assert raw == pytest.approx(PEAK_RAW, abs=0.5)
    assert raw <= 150.0
    assert abs(res.final.theta_p) < math.radians(2.0)
