"""The adaptive LQR (control/adaptive.py): its regressor, its least squares, and that it balances a plant the
nominal LQR cannot (docs/adaptive.md). Offline, on the robust study's set-up (configs/evidence-150.yaml: the
perfect twin, 150 N·m), from the robust study's first seeded start."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError

from acrobot_hil.config.adaptive import AdaptiveSettings
from acrobot_hil.config.emulator import true_plant
from acrobot_hil.config.loader import load_config
from acrobot_hil.config.models import AcrobotConfig, ControllerConfig, InitialState
from acrobot_hil.control.adaptive import AdaptiveLqrController
from acrobot_hil.control.adaptive_model import (
    RecursiveLeastSquares,
    linear_model,
    raw_rows,
    upright_parameters,
)
from acrobot_hil.control.linearise import upright_linearisation, without_coulomb
from acrobot_hil.control.lqr import LqrController
from acrobot_hil.dynamics import AcrobotModel, JointState, accelerations
from acrobot_hil.robustness.study import seeded_starts
from acrobot_hil.sim.offline import simulate

CONFIG = Path(__file__).resolve().parents[2] / "configs" / "evidence-150.yaml"


def _cfg(scale: dict[str, float], duration: float) -> AcrobotConfig:
    base = load_config(CONFIG)
    s0 = seeded_starts(8, 0, math.radians(0.5), math.radians(1.0))
    model = base.plant.scaled(**scale) if scale else None
    ctl = ControllerConfig(**{**base.controller.__dict__, "kind": "lqr", "model": model})
    init = InitialState(theta_p=float(s0.theta_p[0]), theta_a=float(s0.theta_a[0]))
    sim = base.sim.model_copy(update={"duration": duration, "initial": init})
    return base.model_copy(update={"controller": ctl, "sim": sim})


def _truth(cfg: AcrobotConfig) -> np.ndarray:
    return upright_parameters(AcrobotModel.from_params(without_coulomb(true_plant(cfg))))


def test_linear_model_is_the_upright_linearisation() -> None:
    m = AcrobotModel.from_params(load_config(CONFIG).plant.scaled(l_p=1.1, m_a=0.9))
    A, B = upright_linearisation(m)
    A2, B2 = linear_model(upright_parameters(m))
    np.testing.assert_allclose(A2, A, atol=1e-8)
    np.testing.assert_allclose(B2, B, atol=1e-10)


def test_raw_rows_hold_on_the_model_away_from_upright() -> None:
    # Three samples of an exact quadratic motion: the central differences are then exact, so both rows must
    # vanish at the true base parameters to round-off (the nonlinear terms included: θ_a is 0.6 rad here).
    m = AcrobotModel.from_params(load_config(CONFIG).plant.scaled(m_p=1.2))
    q1, w, tau, dt = np.array([0.3, -0.6]), np.array([0.8, -1.5]), 12.0, 1e-3
    acc = np.array(accelerations(m, q1[0], q1[1], w[0], w[1], tau))
    rows = raw_rows(q1 - w * dt + 0.5 * acc * dt * dt, q1, q1 + w * dt + 0.5 * acc * dt * dt, tau, dt, m.g)
    pi = np.array([m.a_pp, m.a_pa, m.a_aa, m.a_c, m.grav_p / m.g, m.grav_a / m.g, m.viscous_p, m.viscous_a])
    residual = rows[:, :8] @ pi - rows[:, 8]
    assert np.max(np.abs(residual)) < 1e-6 * max(1.0, abs(tau))


def test_rls_recovers_known_parameters_from_a_wrong_prior() -> None:
    rng = np.random.default_rng(12)
    truth = np.array([10.0, 2.0, 1.9, 3.0, 11.0, 4.0, 0.1, 0.2])
    rls = RecursiveLeastSquares(truth * 1.3, np.abs(truth) * 0.3, noise=0.01)
    rows, ys = [], []
    for _ in range(400):
        phi = rng.normal(size=8)
        y = float(phi @ truth + rng.normal(scale=0.01))
        rls.update(phi, y)
        rows.append(phi)
        ys.append(y)
    np.testing.assert_allclose(rls.theta, truth, rtol=2e-3, atol=2e-3)
    # Exactly the batch answer with the prior as a regulariser: θ = θ0 + (P0⁻¹ + ΦᵀΦ)⁻¹ Φᵀ (y − Φ θ0).
    X, Y = np.array(rows), np.array(ys)
    info = np.linalg.inv(rls.p0) + X.T @ X
    batch = rls.theta0 + np.linalg.solve(info, X.T @ (Y - X @ rls.theta0))
    np.testing.assert_allclose(rls.theta, batch, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(rls.P, np.linalg.inv(info), rtol=1e-6, atol=1e-14)


def test_identifies_the_true_plant_in_closed_loop() -> None:
    # The controller's model is 12.5 % short in l_p; within 0.3 s of balancing its estimate must be the true
    # plant's upright constants to 0.5 % (the nominal model is 7-17 % off in them).
    cfg = _cfg({"l_p": 0.875}, 0.3)
    law = AdaptiveLqrController(cfg)
    truth = _truth(cfg)
    physical = [0, 1, 2, 5, 6]  # the inertias and gravity constants (the perfect twin has no friction)
    assert np.max(np.abs(law.theta_nominal[physical] / truth[physical] - 1.0)) > 0.05
    simulate(cfg, law)
    np.testing.assert_allclose(law.theta[physical], truth[physical], rtol=5e-3)
    assert law.first_accepted is not None and law.first_accepted < 0.1


def test_balances_a_level_the_nominal_lqr_cannot() -> None:
    # l_p × 0.875 in the model: the nominal LQR's closed loop on the true plant has a pole at +30 1/s.
    cfg = _cfg({"l_p": 0.875}, 3.0)
    lqr = simulate(cfg, LqrController(cfg))
    assert not lqr.converged
    law = AdaptiveLqrController(cfg, AdaptiveSettings(probe_duration=1.0))
    res = simulate(cfg, law)
    assert res.converged and not res.diverged
    final = np.array(list(res.final))
    assert np.max(np.abs(final[:2])) < math.radians(2.0)
    # The gain it ends with stabilises the TRUE plant's linearisation (the nominal one does not).
    A, B = linear_model(_truth(cfg))
    assert np.max(np.linalg.eigvals(A - B @ law.K[None, :]).real) < 0.0
    assert np.max(np.linalg.eigvals(A - B @ law.K_nominal[None, :]).real) > 1.0


def test_no_excitation_keeps_the_nominal_gain() -> None:
    # At rest exactly upright with no probe there is nothing to learn from: the excitation test must refuse.
    cfg = _cfg({"m_p": 1.125}, 0.5)
    law = AdaptiveLqrController(cfg, AdaptiveSettings(probe_amplitude=0.0, learn_time=0.0))
    zero = JointState(0.0, 0.0, 0.0, 0.0)
    for k in range(500):
        assert law.torque(zero, k * 1e-3) == 0.0
    assert law.accepted == 0
    np.testing.assert_array_equal(law.K, law.K_nominal)


def test_non_finite_measurement_gives_no_torque_and_spares_the_estimate() -> None:
    cfg = _cfg({}, 0.5)
    law = AdaptiveLqrController(cfg)
    before = law.pi
    assert law.torque(JointState(float("nan"), 0.0, 0.0, 0.0), 0.1) == 0.0
    assert law.torque(JointState(0.0, float("inf"), 0.0, 0.0), 0.2) == 0.0
    np.testing.assert_array_equal(law.pi, before)


def test_batch_is_the_scalar_law_per_case() -> None:
    cfg = _cfg({"m_a": 1.125}, 0.5)
    batch, scalar = AdaptiveLqrController(cfg), [AdaptiveLqrController(cfg) for _ in range(3)]
    rng = np.random.default_rng(3)
    for k in range(80):
        x = rng.normal(scale=0.01, size=(4, 3))
        t = k * 1e-3
        got = batch.torque_batch(JointState(*x), t)
        want = [c.torque(JointState(*(float(v) for v in x[:, i])), t) for i, c in enumerate(scalar)]
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    # Each case learnt from its own states only (while learning, the torque alone cannot tell).
    for i, c in enumerate(scalar):
        assert np.max(np.abs(c.pi - c.pi_nominal)) > 1e-9
        np.testing.assert_allclose(batch._batch[i].pi, c.pi, rtol=1e-12)


@pytest.mark.parametrize(
    "bad", [{"forgetting": 1.5}, {"noise": float("nan")}, {"confidence": 0.0}, {"probe_frequencies": ()}]
)
def test_settings_refuse_bad_values(bad: dict[str, object]) -> None:
    with pytest.raises(ValidationError):
        AdaptiveSettings.model_validate(bad)


def test_registered_under_its_name() -> None:
    from acrobot_hil.control import make_controller

    cfg = _cfg({"m_p": 0.875}, 0.5)
    built = make_controller("adaptive-lqr", cfg)
    law = getattr(built, "inner", built)
    assert isinstance(law, AdaptiveLqrController) and law.name == "adaptive-lqr"
    np.testing.assert_allclose(law.K_nominal, LqrController(cfg).K[0], rtol=1e-9)
