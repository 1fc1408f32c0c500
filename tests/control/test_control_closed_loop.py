"""Every controller in a 1 kHz zero-order-hold loop on the true plant (RK4 sub-steps of 0.1 ms)."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import pytest

from acrobot_hil.config.loader import load_config
from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.control import CONTROLLER_KINDS, BatchController, make_controller
from acrobot_hil.control.lqr import LqrController
from acrobot_hil.control.pfl import PflController
from acrobot_hil.dynamics import AcrobotModel, JointState, accelerations, advance, com_state, mass_matrix

CONTRACT_KINDS = ("kapitza", "kapitza-literal", "lqr", "pfl", "none")
FIG3 = JointState(math.radians(10.0), math.radians(-35.0), 0.0, 0.0)


class Run(NamedTuple):
    final: JointState
    peak_torque: float
    max_abs_theta_s: float
    min_r_s: float
    max_abs_theta_a: float


def simulate(ctrl: BatchController, cfg: AcrobotConfig, s: JointState, duration: float) -> Run:
    m = AcrobotModel.from_params(cfg.plant)
    dt = 1.0 / cfg.sim.control_rate
    limit = cfg.limits.torque
    peak = th_s = th_a = 0.0
    r_min = math.inf
    ctrl.reset()
    for k in range(round(duration / dt)):
        tau = ctrl.torque(s, k * dt)
        peak = max(peak, abs(tau))
        tau = max(-limit, min(limit, tau))  # what the safety layer's clamp would do
        s = advance(m, s, tau, dt, cfg.sim.step)
        if not all(math.isfinite(v) for v in s):
            break
        c = com_state(m, *s)
        th_s, r_min, th_a = max(th_s, abs(c.theta_s)), min(r_min, c.r_s), max(th_a, abs(s.theta_a))
    return Run(s, peak, th_s, r_min, th_a)


def _near_upright(s: JointState, angle: float, rate: float) -> bool:
    return abs(s.theta_p) < angle and abs(s.theta_a) < angle and abs(s.omega_p) < rate and abs(s.omega_a) < rate


@pytest.fixture(scope="module")
def paper_cfg() -> AcrobotConfig:
    """The laws themselves, on the measured state: paper.yaml without its estimator stage (tests/estimation
    covers the stage, test_default_controller.py the default controller as shipped)."""
    cfg = load_config("configs/paper.yaml")
    return cfg.model_copy(update={"estimator": cfg.estimator.model_copy(update={"kind": "none"})})


@pytest.mark.slow
def test_kapitza_returns_to_upright_from_fig3(paper_cfg: AcrobotConfig) -> None:
    run = simulate(make_controller("kapitza", paper_cfg), paper_cfg, FIG3, 10.0)
    assert _near_upright(run.final, math.radians(2.0), 0.1), run
    assert run.peak_torque < paper_cfg.limits.torque
    assert run.max_abs_theta_s < 0.05  # the CoM stays close above the base on the way


@pytest.mark.slow
def test_literal_law_holds_the_com_but_not_the_posture(paper_cfg: AcrobotConfig) -> None:
    # The measured behaviour of the literal law from Fig. 3 (see the report): θ_s stays within a
    # few degrees, but the posture is not regulated: the Acrobot folds (|θ_a| > 90°) and is not
    # back at upright after 10 s.
    run = simulate(make_controller("kapitza-literal", paper_cfg), paper_cfg, FIG3, 10.0)
    assert run.max_abs_theta_s < 0.1
    assert run.max_abs_theta_a > math.radians(90.0)
    assert run.min_r_s < 0.8
    assert not _near_upright(run.final, math.radians(2.0), 0.1)


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["lqr", "pfl"])
def test_linear_designs_balance_from_small_perturbations(kind: str, paper_cfg: AcrobotConfig) -> None:
    for s0 in (JointState(math.radians(0.5), 0.0, 0.0, 0.0), JointState(0.0, math.radians(2.0), 0.0, 0.0)):
        run = simulate(make_controller(kind, paper_cfg), paper_cfg, s0, 4.0)
        assert _near_upright(run.final, math.radians(0.2), 0.02), (kind, s0, run)


def test_lqr_gain_stabilises_the_analytic_linearisation(paper_cfg: AcrobotConfig) -> None:
    ctrl = LqrController(paper_cfg)
    m = AcrobotModel.from_params(paper_cfg.plant)
    mm = mass_matrix(m, 0.0)
    M = np.array([[mm.m_pp, mm.m_pa], [mm.m_pa, mm.m_aa]])
    # Gravity torques −∂V/∂q linearised at upright: V = grav_p cos θ_p + grav_a cos(θ_p + θ_a).
    dG = np.array([[m.grav_p + m.grav_a, m.grav_a], [m.grav_a, m.grav_a]])
    A = np.zeros((4, 4))
    A[0, 2] = A[1, 3] = 1.0
    A[2:, :2] = np.linalg.solve(M, dG)
    B = np.zeros((4, 1))
    B[2:, 0] = np.linalg.solve(M, [0.0, 1.0])
    np.testing.assert_allclose(ctrl.A, A, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(ctrl.B, B, rtol=1e-6, atol=1e-9)
    assert np.max(np.linalg.eigvals(A - B @ ctrl.K).real) < -1.0


def test_discrete_lqr_is_close_to_continuous_at_1khz(paper_cfg: AcrobotConfig) -> None:
    cont = LqrController(paper_cfg).K
    upd = paper_cfg.controller.model_copy(
        update={"lqr": paper_cfg.controller.lqr.model_copy(update={"discrete": True})}
    )
    disc = LqrController(paper_cfg.model_copy(update={"controller": upd})).K
    assert not np.array_equal(cont, disc)
    np.testing.assert_allclose(disc, cont, rtol=0.05)


def test_pfl_inner_loop_makes_theta_a_ddot_equal_v(paper_cfg: AcrobotConfig) -> None:
    ctrl = PflController(paper_cfg)
    m = AcrobotModel.from_params(paper_cfg.plant)
    rng = np.random.default_rng(30)
    S = np.vstack([rng.uniform(-0.01, 0.01, 200), rng.uniform(-0.01, 0.01, 200), rng.uniform(-0.05, 0.05, (2, 200))])
    tau = ctrl.torque_batch(JointState(*S), 0.0)
    v = -(ctrl.K @ S)[0]
    assert np.all(np.abs(v) < paper_cfg.controller.pfl.v_limit)  # inside the clamp, v is the linear law
    _, acc_a = accelerations(m, *S, tau, xp=np)
    np.testing.assert_allclose(acc_a, v, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("kind", CONTRACT_KINDS)
def test_zero_torque_at_upright(kind: str, paper_cfg: AcrobotConfig) -> None:
    ctrl = make_controller(kind, paper_cfg)
    assert ctrl.torque(JointState.upright(), 0.0) == pytest.approx(0.0, abs=1e-12)
    zeros = np.zeros(3)
    np.testing.assert_allclose(ctrl.torque_batch(JointState(zeros, zeros, zeros, zeros), 0.0), 0.0, atol=1e-12)


@pytest.mark.parametrize("kind", CONTRACT_KINDS)
def test_batch_and_scalar_agree_for_every_controller(kind: str, paper_cfg: AcrobotConfig) -> None:
    ctrl = make_controller(kind, paper_cfg)
    rng = np.random.default_rng(31)
    S = np.vstack([rng.uniform(-4, 4, (2, 300)), rng.uniform(-5, 5, (2, 300))])
    batch = ctrl.torque_batch(JointState(*S), 0.0)
    assert batch.shape == (300,)
    scalar = np.array([ctrl.torque(JointState(*S[:, i]), 0.0) for i in range(300)])
    np.testing.assert_allclose(batch, scalar, rtol=1e-9, atol=1e-9)
    if kind != "none":
        assert np.max(np.abs(scalar)) > 1.0


def test_angles_wrap_for_the_linear_designs(paper_cfg: AcrobotConfig) -> None:
    for kind in ("lqr", "pfl"):
        ctrl = make_controller(kind, paper_cfg)
        s = JointState(0.01, -0.02, 0.03, 0.04)
        turned = JointState(0.01 + 2 * math.pi, -0.02 - 4 * math.pi, 0.03, 0.04)
        assert ctrl.torque(turned, 0.0) == pytest.approx(ctrl.torque(s, 0.0), rel=1e-9)


def test_unknown_kind_is_a_one_line_value_error(paper_cfg: AcrobotConfig) -> None:
    with pytest.raises(ValueError) as err:
        make_controller("kaptiza", paper_cfg)
    msg = str(err.value)
    assert "\n" not in msg and "'kaptiza'" in msg
    for kind in CONTRACT_KINDS:
        assert kind in msg


def test_registry_builds_each_kind(paper_cfg: AcrobotConfig) -> None:
    # Other helpers may register more kinds; these five are the contract.
    assert set(CONTRACT_KINDS) <= set(CONTROLLER_KINDS)
    for kind in CONTRACT_KINDS:
        assert make_controller(kind, paper_cfg).name == kind
