"""The Kalman estimator stage: rates from quantised angles, disturbance estimates, batch = scalar."""

from __future__ import annotations

import math

import numpy as np
import pytest

from acrobot_hil.config import AcrobotConfig
from acrobot_hil.config.estimator import EstimatorSettings
from acrobot_hil.config.loader import load_config
from acrobot_hil.control.registry import make_controller
from acrobot_hil.dynamics import AcrobotModel, bias, mass_matrix
from acrobot_hil.estimation import EstimatedController, KalmanEstimator, with_estimator
from acrobot_hil.sim.offline import simulate

COUNTS = 131072
QUANTUM = 2.0 * math.pi / COUNTS


@pytest.fixture(scope="module")
def paper() -> AcrobotConfig:
    """paper.yaml with its estimator stage off: each test here composes the stage it needs."""
    cfg = load_config("configs/paper.yaml")
    return cfg.model_copy(update={"estimator": EstimatorSettings(kind="none")})


def quantise(a: float) -> float:
    return round(a / QUANTUM) * QUANTUM


def kalman_cfg(cfg: AcrobotConfig, **est: object) -> AcrobotConfig:
    sim = cfg.sim.model_copy(update={"encoder_counts_per_rev": COUNTS, "duration": 6.0})
    return cfg.model_copy(update={"sim": sim, "estimator": EstimatorSettings(kind="kalman", **est)})  # type: ignore[arg-type]


def test_disturbance_estimate_converges_to_the_true_torques(paper: AcrobotConfig) -> None:
    """Constant joint torques (d_p, d_a) on the plant: the estimate finds both.

    The data comes from the model's mass matrix and bias assembled here with numpy's solver, not from the
    filter's own ``derivative``, so a wrong disturbance input in the filter shows."""
    m = AcrobotModel.from_params(paper.plant)

    def truth_rate(x: tuple[float, ...], u: float) -> np.ndarray:
        tp, ta, wp, wa, dp, da = x
        mm, b = mass_matrix(m, ta), bias(m, tp, ta, wp, wa)
        qdd = np.linalg.solve([[mm.m_pp, mm.m_pa], [mm.m_pa, mm.m_aa]], [dp - b.b_p, u + da - b.b_a])
        return np.array([wp, wa, qdd[0], qdd[1], 0.0, 0.0])

    def truth_step(x: tuple[float, ...], u: float) -> tuple[float, ...]:
        v = np.array(x)
        k1 = truth_rate(tuple(v), u)
        k2 = truth_rate(tuple(v + 0.5 * dt * k1), u)
        k3 = truth_rate(tuple(v + 0.5 * dt * k2), u)
        k4 = truth_rate(tuple(v + dt * k3), u)
        return tuple(float(c) for c in v + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4))

    dt = 1e-3
    est = KalmanEstimator(paper.plant, EstimatorSettings(kind="kalman"), dt, COUNTS)
    truth = (math.pi - 0.3, 0.2, 0.0, 0.0, 0.4, -0.7)  # hanging, swinging, with constant torques at both joints
    x = truth
    rng = np.random.default_rng(0)
    tau = 0.0
    tail: list[tuple[float, float, float]] = []
    for k in range(8000):
        e = est.step(quantise(x[0]), quantise(x[1]), tau)
        if k >= 7000:  # the last second: the estimate wanders with the configured random walk; its mean must not
            tail.append((e.d_p, e.d_a, e.omega_p - x[2]))
        tau = float(2.0 * math.sin(2.0 * math.pi * 0.7 * k * dt) + rng.normal(0.0, 0.1))
        x = truth_step(x, tau)
    d_p, d_a, w_err = np.array(tail).T
    assert d_p.mean() == pytest.approx(0.4, abs=0.01)
    assert d_a.mean() == pytest.approx(-0.7, abs=0.01)
    assert np.sqrt(np.mean(w_err**2)) < 0.01


def test_rates_beat_differencing_the_encoder_threefold(paper: AcrobotConfig) -> None:
    cfg = kalman_cfg(paper)
    ctrl = EstimatedController(make_controller("lqr", cfg), cfg)
    seen: list[tuple[float, float, float, float, float]] = []

    def sink(sample, controller) -> None:  # type: ignore[no-untyped-def]
        e = controller.last_estimate
        seen.append((sample.true.omega_p, sample.true.omega_a, e.omega_p, e.omega_a, sample.measured.theta_p))

    res = simulate(cfg, ctrl, sink=sink)
    assert res.converged
    a = np.array(seen)
    est_err = np.sqrt(np.mean((a[1:, 2] - a[1:, 0]) ** 2))
    diff = np.diff(a[:, 4]) * cfg.sim.control_rate  # what a drive's plain difference would report
    diff_err = np.sqrt(np.mean((diff - a[1:, 0]) ** 2))
    assert est_err < 0.3 * diff_err, (est_err, diff_err)


def test_batch_equals_scalar(paper: AcrobotConfig) -> None:
    cfg = kalman_cfg(paper)
    scalar = EstimatedController(make_controller("lqr", cfg), cfg)
    batch = EstimatedController(make_controller("lqr", cfg), cfg)
    from acrobot_hil.dynamics import JointState

    rng = np.random.default_rng(2)
    for k in range(50):
        tp, ta = (float(v) for v in rng.uniform(-0.1, 0.1, 2))
        u_s = scalar.torque(JointState(tp, ta, 0.0, 0.0), k * 1e-3)
        u_b = batch.torque_batch(JointState(np.full(3, tp), np.full(3, ta), np.zeros(3), np.zeros(3)), k * 1e-3)
        np.testing.assert_allclose(u_b, u_s, rtol=1e-12, atol=1e-12)


def test_none_leaves_the_controller_unchanged(paper: AcrobotConfig) -> None:
    c = make_controller("lqr", paper)
    assert with_estimator(c, paper) is c
    k = with_estimator(c, kalman_cfg(paper))
    assert isinstance(k, EstimatedController) and k.inner is c and k.name == "lqr"


def test_use_disturbance_cancels_the_elbow_estimate(paper: AcrobotConfig) -> None:
    from acrobot_hil.dynamics import JointState

    cfg = kalman_cfg(paper, use_disturbance=True)
    a = EstimatedController(make_controller("lqr", cfg), cfg)
    b = EstimatedController(make_controller("lqr", kalman_cfg(paper)), kalman_cfg(paper))
    for k in range(200):  # a constant lean the model cannot explain builds a disturbance estimate
        s = JointState(0.01, -0.02, 0.0, 0.0)
        ua, ub = a.torque(s, k * 1e-3), b.torque(s, k * 1e-3)
    assert a.last_estimate is not None and abs(a.last_estimate.d_a) > 1e-3
    assert ua != pytest.approx(ub)


def test_make_controller_composes_the_configured_estimator(paper: AcrobotConfig) -> None:
    assert not isinstance(make_controller("lqr", paper), EstimatedController)
    built = make_controller("kapitza", kalman_cfg(paper))
    assert isinstance(built, EstimatedController) and built.inner.name == "kapitza"


def test_the_filter_steps_at_the_period_it_is_called_at(paper: AcrobotConfig) -> None:
    """Over the bus the loop's period, not sim.control_rate, is the filter's step (run --rate 500)."""
    cfg = kalman_cfg(paper)
    default = make_controller("lqr", cfg)
    bus = make_controller("lqr", cfg, period=0.002)
    assert isinstance(default, EstimatedController) and isinstance(bus, EstimatedController)
    assert default.estimator.dt == pytest.approx(1.0 / cfg.sim.control_rate)
    assert bus.estimator.dt == pytest.approx(0.002)
    assert not np.allclose(default.estimator.gain, bus.estimator.gain)


@pytest.mark.parametrize(("accel", "walk"), [(1e-9, 1e6), (1e6, 1e6), (1e-9, 0.0)])
def test_extreme_noise_ratios_still_give_a_finite_gain(accel: float, walk: float) -> None:
    # Van Loan's Q is symmetric only to rounding; at a ratio of 1e15 the Riccati solver refused it
    # ("Matrix q should be symmetric") and `sim` ended on a bare ValueError.
    from acrobot_hil.estimation.kalman import steady_gain

    s = EstimatorSettings(kind="kalman", accel_noise=accel, disturbance_walk=walk)
    K = steady_gain(AcrobotModel.from_params(AcrobotConfig().plant), s, 1e-3, 2.0 * math.pi / 131072)
    assert K.shape == (6, 2)
    assert np.all(np.isfinite(K))
