"""kapitza's posture loop: derived from the controller's model (= LQR at the upright) unless set explicitly."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import solve_continuous_are

from acrobot_hil.config.models import AcrobotConfig, ControllerConfig, KapitzaGains, PlantParams, PostureLoop
from acrobot_hil.control import KapitzaController, KapitzaLiteralController
from acrobot_hil.control.linearise import upright_linearisation
from acrobot_hil.control.lqr import lqr_gain
from acrobot_hil.dynamics import AcrobotModel, JointState

H = 1e-6
# A plant quite unlike the paper's: what `identify` may hand back for another rig.
OTHER = PlantParams(l_p=0.9, l_a=0.4, m_p=5.0, m_a=6.5, com_p=0.85, com_a=0.37, inertia_p=0.02, inertia_a=0.01)


def gradient(ctrl: KapitzaController | KapitzaLiteralController) -> np.ndarray:
    """∂τ_a/∂x at the upright of the controller's own ``torque`` (what runs), by central differences."""
    out = []
    for i in range(4):
        e = np.zeros(4)
        e[i] = H
        out.append((ctrl.torque(JointState(*e), 0.0) - ctrl.torque(JointState(*(-e)), 0.0)) / (2.0 * H))
    return np.array(out)


def lqr_of(plant: PlantParams, posture: PostureLoop) -> np.ndarray:
    """4 gains (no integral weight) or 5 (on ∫θ_a dt too), from scipy's Riccati solver, not the code under test."""
    A, B = upright_linearisation(AcrobotModel.from_params(plant))
    if not posture.q_integral:
        return np.asarray(lqr_gain(A, B, np.diag(posture.q), np.array([[posture.r]]))[0])
    a = np.block([[A, np.zeros((4, 1))], [np.array([[0.0, 1.0, 0.0, 0.0, 0.0]])]])
    b = np.vstack([B, [[0.0]]])
    p = solve_continuous_are(a, b, np.diag([*posture.q, posture.q_integral]), np.array([[posture.r]]))
    return np.asarray((b.T @ p / posture.r)[0])


def cfg_with(plant: PlantParams, posture: PostureLoop | None = None, model: PlantParams | None = None) -> AcrobotConfig:
    gains = KapitzaGains(posture=posture or PostureLoop())
    return AcrobotConfig(plant=plant, controller=ControllerConfig(kapitza=gains, model=model))


@pytest.mark.parametrize("plant", [PlantParams(), OTHER], ids=["paper", "other"])
def test_derived_gains_make_the_upright_linearisation_the_lqr(plant: PlantParams) -> None:
    ctrl = KapitzaController(cfg_with(plant))
    # The LQR gain is recomputed here from scipy's Riccati solver, not taken from the code under test.
    np.testing.assert_allclose(gradient(ctrl), -lqr_of(plant, PostureLoop()), rtol=1e-5)
    A, B = upright_linearisation(AcrobotModel.from_params(plant))
    assert np.max(np.linalg.eigvals(A + B @ gradient(ctrl)[None, :]).real) < -1.0


def test_gains_follow_the_controller_model_not_the_paper() -> None:
    paper = KapitzaController(cfg_with(PlantParams())).gains.posture
    other = KapitzaController(cfg_with(OTHER)).gains.posture
    assert paper.k_p is not None and other.k_p is not None
    assert abs(other.k_p - paper.k_p) > 0.1 * abs(paper.k_p)
    # controller.model wins over plant: the model the law is built on is the one the gains are derived from.
    via_model = KapitzaController(cfg_with(PlantParams(), model=OTHER)).gains.posture
    assert (via_model.k_p, via_model.k_a, via_model.d_p, via_model.d_a) == (other.k_p, other.k_a, other.d_p, other.d_a)


def test_the_weights_shape_the_derived_gains() -> None:
    slow = KapitzaController(cfg_with(PlantParams(), PostureLoop(r=10.0)))
    np.testing.assert_allclose(gradient(slow), -lqr_of(PlantParams(), PostureLoop(r=10.0)), rtol=1e-5)
    assert not np.allclose(gradient(slow), gradient(KapitzaController(cfg_with(PlantParams()))), rtol=1e-3)


def test_explicit_gains_stay_explicit() -> None:
    # The earlier two-gain loop, given explicitly: used as written, the unset θ_p feeds are 0, nothing derived.
    posture = PostureLoop(k_a=-0.009, d_a=-0.023)
    assert not posture.derived
    ctrl = KapitzaController(cfg_with(PlantParams(), posture))
    law = ctrl.law
    assert (law.posture_k_a, law.posture_d_a, law.posture_k_p, law.posture_d_p) == (-0.009, -0.023, 0.0, 0.0)
    # Its upright gradient is the CoM law's plus g·P for these P: far from the LQR's.
    assert not np.allclose(gradient(ctrl), -lqr_of(PlantParams(), posture), rtol=0.1)


def test_literal_law_has_no_posture_loop_whatever_is_configured() -> None:
    lit = KapitzaLiteralController(cfg_with(PlantParams()))
    law = lit.law
    assert (law.posture_k_a, law.posture_d_a, law.posture_k_p, law.posture_d_p) == (0.0, 0.0, 0.0, 0.0)


def test_integral_action_when_weighted_is_the_augmented_lqr_and_integrates_theta_a() -> None:
    posture = PostureLoop(q_integral=50.0)
    ctrl = KapitzaController(cfg_with(PlantParams(), posture))
    k = lqr_of(PlantParams(), posture)
    ctrl.reset()
    np.testing.assert_allclose(gradient(ctrl), -k[:4], rtol=1e-5)
    # ∂τ_a/∂z through the integrator state, by central differences on ``integral`` itself.
    ctrl.integral = H
    up = ctrl.torque(JointState(0.0, 0.0, 0.0, 0.0), 0.0)
    ctrl.reset()
    ctrl.integral = -H
    down = ctrl.torque(JointState(0.0, 0.0, 0.0, 0.0), 0.0)
    assert (up - down) / (2.0 * H) == pytest.approx(-k[4], rel=1e-5)
    # The state integrates θ_a over the calls' time steps, scalar and batch alike, and reset clears it.
    ctrl.reset()
    for i in range(11):
        ctrl.torque(JointState(0.0, 0.01, 0.0, 0.0), i * 1e-3)
    assert ctrl.integral == pytest.approx(0.01 * 10e-3, rel=1e-9)
    ctrl.reset()
    assert ctrl.integral == 0.0
    batch = KapitzaController(cfg_with(PlantParams(), posture))
    for i in range(11):
        u = batch.torque_batch(JointState(np.zeros(3), np.full(3, 0.01), np.zeros(3), np.zeros(3)), i * 1e-3)
        s = ctrl.torque(JointState(0.0, 0.01, 0.0, 0.0), i * 1e-3)
        np.testing.assert_allclose(u, s, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(batch.integral, ctrl.integral, rtol=1e-12)


def test_no_integral_weight_means_no_integrator() -> None:
    ctrl = KapitzaController(cfg_with(PlantParams()))
    assert ctrl.gains.posture.k_i == 0.0
    for i in range(5):
        ctrl.torque(JointState(0.0, 0.01, 0.0, 0.0), i * 1e-3)
    assert ctrl.integral == 0.0


def test_margins_see_the_posture_integrator() -> None:
    from acrobot_hil.control.margins import closed_loop, linear_law, linearised_plant

    posture = PostureLoop(q_integral=50.0)
    law = linear_law(KapitzaController(cfg_with(PlantParams(), posture)))
    assert law.A.shape == (1, 1) and law.C[0, 0] == pytest.approx(-lqr_of(PlantParams(), posture)[4], rel=1e-5)
    A, B = linearised_plant(PlantParams())
    eig = np.linalg.eigvals(closed_loop(A, B, law))
    assert eig.shape == (5,) and np.max(eig.real) < 0.0
