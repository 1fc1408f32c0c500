"""The paper's law: structural identities of paper-notes, eq. 26 exactness, options, fast ≡ numpy."""

from __future__ import annotations

import math

import numpy as np
import pytest

from acrobot_hil.config.loader import load_config
from acrobot_hil.config.models import AcrobotConfig, ControllerConfig, KapitzaGains, PlantParams, PostureLoop
from acrobot_hil.control import KapitzaController, KapitzaLiteralController
from acrobot_hil.control.kapitza_law import KapitzaLaw, terms
from acrobot_hil.dynamics import AcrobotModel, JointState, accelerations, com_state, extended_com_radius, mass_matrix

PAPER = PlantParams()
DISTRIBUTED = PlantParams(com_p=0.42, com_a=0.31, inertia_p=0.35, inertia_a=0.12, rotor_inertia=2.0e-4, gear_ratio=30.0)
ALL_OPTIONS = KapitzaGains(
    inertia="unit", gravity_term="torque", coriolis_term="physical", centripetal_sign="physical", virtual_force="full"
)


def _states(n: int, seed: int, spread: float = math.pi) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.vstack(
        [rng.uniform(-spread, spread, n), rng.uniform(-spread, spread, n), rng.uniform(-5, 5, n), rng.uniform(-5, 5, n)]
    )


def _law(plant: PlantParams = PAPER, gains: KapitzaGains | None = None, literal: bool = True) -> KapitzaLaw:
    return KapitzaLaw.build(plant, gains or KapitzaGains(), literal=literal)


def _cfg(plant: PlantParams = PAPER, gains: KapitzaGains | None = None) -> AcrobotConfig:
    return AcrobotConfig(plant=plant, controller=ControllerConfig(kapitza=gains or KapitzaGains()))


# --- structural identities (paper-notes), against independently written closed forms -------------


@pytest.mark.parametrize("plant", [PAPER, DISTRIBUTED], ids=["point_mass", "distributed"])
def test_p_is_identically_one_with_corrected_eq16(plant: PlantParams) -> None:
    tm = terms(_law(plant), *_states(500, seed=10))
    np.testing.assert_allclose(tm.P, 1.0, rtol=0, atol=1e-12)


@pytest.mark.parametrize("plant", [PAPER, DISTRIBUTED], ids=["point_mass", "distributed"])
def test_eq17_split_reproduces_the_second_derivative_of_theta_s(plant: PlantParams) -> None:
    # θ_s along q(t) = q + q̇t + ½q̈t², differentiated twice numerically: checks A, P and O of
    # eq. 17 (corrected eq. 16) without using their algebra.
    law = _law(plant)
    m = law.model
    rng = np.random.default_rng(11)
    S = _states(200, seed=12)
    acc_p, acc_a = rng.uniform(-20, 20, 200), rng.uniform(-20, 20, 200)
    tm = terms(law, *S)
    h = 1e-4

    def theta_s(t: float) -> np.ndarray:
        tp = S[0] + S[2] * t + 0.5 * acc_p * t * t
        ta = S[1] + S[3] * t + 0.5 * acc_a * t * t
        return np.unwrap(np.vstack([com_state(m, tp, ta, S[2], S[3], np).theta_s]), axis=0)[0]

    stack = np.unwrap(np.vstack([theta_s(-h), theta_s(0.0), theta_s(h)]), axis=0)
    second = (stack[0] - 2 * stack[1] + stack[2]) / (h * h)
    np.testing.assert_allclose(tm.A * acc_a + tm.P * acc_p + tm.O, second, rtol=1e-4, atol=1e-4)


def test_printed_virtual_force_coefficients_with_the_d_fix() -> None:
    law = _law(PAPER)
    tp, ta, wp, wa = _states(500, seed=13)
    tm = terms(law, tp, ta, wp, wa)
    lp, la, mp, ma = PAPER.l_p, PAPER.l_a, PAPER.m_p, PAPER.m_a
    c = np.cos(ta)
    # D exactly as printed, with 2 l_p m_p m_a c(θ_a) corrected to 2 l_p l_a m_p m_a c(θ_a).
    D = (
        lp**2 * mp**2
        + 2 * lp**2 * mp * ma
        + lp**2 * ma**2
        + 2 * lp * la * mp * ma * c
        + 2 * lp * la * ma**2 * c
        + la**2 * mp * ma
        + la**2 * ma**2
    )
    M_pp = mass_matrix(law.model, ta, np).m_pp
    np.testing.assert_allclose(D, (mp + ma) * M_pp, rtol=1e-13)
    q = tp + ta
    np.testing.assert_allclose(tm.C_afx, -np.cos(q) / (la * (mp + ma)), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(tm.C_afy, -np.sin(q) / (la * (mp + ma)), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(
        tm.C_pfx, -(lp * mp * np.cos(tp) + lp * ma * np.cos(tp) + la * ma * np.cos(q)) / D, rtol=1e-12, atol=1e-15
    )
    np.testing.assert_allclose(
        tm.C_pfy, -(lp * mp * np.sin(tp) + lp * ma * np.sin(tp) + la * ma * np.sin(q)) / D, rtol=1e-12, atol=1e-15
    )


@pytest.mark.parametrize("plant", [PAPER, DISTRIBUTED], ids=["point_mass", "distributed"])
def test_radial_force_exerts_no_passive_torque(plant: PlantParams) -> None:
    tm = terms(_law(plant), *_states(500, seed=14))
    s, c = np.sin(tm.theta_s), np.cos(tm.theta_s)
    np.testing.assert_allclose(tm.C_pfx * s - tm.C_pfy * c, 0.0, atol=1e-13)
    # ... while the active path is not identically zero (the identity is not vacuous).
    assert np.max(np.abs(tm.C_afx * s - tm.C_afy * c)) > 1e-2


def test_eq25_denominator_closed_form() -> None:
    law = _law(PAPER)
    tp, ta, wp, wa = _states(500, seed=15)
    tm = terms(law, tp, ta, wp, wa)
    mp, ma, la = PAPER.m_p, PAPER.m_a, PAPER.l_a
    lp = PAPER.l_p
    M_pp = mass_matrix(law.model, ta, np).m_pp
    # paper-notes print −m_a m_p l_a²/((m_p+m_a)·M_pp); a sympy derivation of A − M_pa/M_pp (P ≡ 1)
    # gives that times the projection l_p(l_p + k_a cθ_a)/r_s² of the elbow onto the CoM direction,
    # k_a = m_a l_a/(m_p+m_a). Still negative and singularity-free whenever l_p(m_p+m_a) > l_a m_a.
    k_a = ma * la / (mp + ma)
    r2 = lp**2 + k_a**2 + 2 * lp * k_a * np.cos(ta)
    expected = -ma * mp * la**2 / ((mp + ma) * M_pp) * lp * (lp + k_a * np.cos(ta)) / r2
    np.testing.assert_allclose(tm.denominator, expected, rtol=1e-11)
    assert np.all(tm.denominator < 0.0)


# --- eq. 26 is exact collocated PFL ------------------------------------------------------------


@pytest.mark.parametrize("plant", [PAPER, DISTRIBUTED], ids=["point_mass", "distributed"])
@pytest.mark.parametrize("literal", [True, False], ids=["literal", "kapitza"])
def test_eq26_torque_realises_eq25_acceleration_on_the_plant(plant: PlantParams, literal: bool) -> None:
    law = _law(plant, ALL_OPTIONS if not literal else None, literal=literal)
    S = _states(300, seed=16)
    tm = terms(law, *S)
    m = AcrobotModel.from_params(plant)
    _, acc_a = accelerations(m, *S, tm.tau_a, xp=np)
    np.testing.assert_allclose(acc_a, tm.theta_a_ddot, rtol=1e-9, atol=1e-9 * np.abs(tm.theta_a_ddot).max())


# --- gains, options and variants ----------------------------------------------------------------


def test_literal_negative_radial_damping_reaches_r_s() -> None:
    cfg = load_config("configs/paper.yaml")
    assert cfg.controller.kapitza.k_d_r == -900.0
    ctrl = KapitzaLiteralController(cfg)
    m = AcrobotModel.from_params(cfg.plant)
    r_ext = extended_com_radius(m)
    for s in _states(50, seed=17, spread=1.0).T:
        v = ctrl.virtual_inputs(JointState(*s))
        assert v is not None
        com = com_state(m, *s)
        assert v.r_dot == pytest.approx(com.r_dot, rel=1e-12, abs=1e-12)
        assert v.R_s == pytest.approx(-350.0 * (com.r_s - r_ext) + 900.0 * com.r_dot, rel=1e-12, abs=1e-9)
        assert v.T_s == pytest.approx(-900.0 * com.theta_s - 900.0 * com.omega_s, rel=1e-12, abs=1e-9)


def test_literal_variant_ignores_options_and_posture() -> None:
    S = JointState(*_states(100, seed=18))
    base = KapitzaLiteralController(_cfg()).torque_batch(S, 0.0)
    other = KapitzaLiteralController(
        _cfg(gains=ALL_OPTIONS.model_copy(update={"posture": PostureLoop(k_a=0.3, d_a=0.1, k_p=0.2, d_p=0.1)}))
    ).torque_batch(S, 0.0)
    np.testing.assert_array_equal(base, other)
    # The kapitza variant does use them.
    assert np.max(np.abs(KapitzaController(_cfg(gains=ALL_OPTIONS)).torque_batch(S, 0.0) - base)) > 1.0


@pytest.mark.parametrize(
    "option",
    [
        {"inertia": "unit"},
        {"gravity_term": "torque"},
        {"coriolis_term": "physical"},
        {"centripetal_sign": "physical"},
        {"virtual_force": "full"},
    ],
)
def test_each_option_changes_the_law(option: dict[str, str]) -> None:
    S = JointState(*_states(100, seed=19, spread=1.0))
    gains = KapitzaGains(posture=PostureLoop(k_a=0.0, d_a=0.0))
    a = KapitzaController(_cfg(gains=gains)).torque_batch(S, 0.0)
    b = KapitzaController(_cfg(gains=gains.model_copy(update=option))).torque_batch(S, 0.0)
    assert np.max(np.abs(a - b)) > 1e-3 * np.max(np.abs(a))


def test_posture_term_enters_theta_sdes_with_clamp() -> None:
    gains = KapitzaGains(posture=PostureLoop(k_a=0.5, d_a=0.1, k_p=0.2, d_p=0.05, limit=0.3))
    law = _law(gains=gains, literal=False)
    tp, ta, wp, wa = _states(200, seed=20, spread=3.0)
    tm = terms(law, tp, ta, wp, wa)
    np.testing.assert_allclose(tm.theta_sdes, np.clip(0.5 * ta + 0.1 * wa + 0.2 * tp + 0.05 * wp, -0.3, 0.3))
    # A full turn of either joint leaves the command unchanged.
    turned = terms(law, tp + 2 * np.pi, ta - 2 * np.pi, wp, wa)
    np.testing.assert_allclose(turned.theta_sdes, tm.theta_sdes, atol=1e-12)


@pytest.mark.parametrize("plant", [PAPER, DISTRIBUTED], ids=["point_mass", "distributed"])
@pytest.mark.parametrize("gains", [KapitzaGains(), ALL_OPTIONS], ids=["defaults", "all_options"])
@pytest.mark.parametrize("cls", [KapitzaController, KapitzaLiteralController], ids=["kapitza", "literal"])
def test_fast_scalar_and_numpy_implementations_agree(
    plant: PlantParams, gains: KapitzaGains, cls: type[KapitzaController]
) -> None:
    ctrl = cls(_cfg(plant, gains.model_copy(update={"posture": PostureLoop(k_a=-0.05, d_a=-0.03, k_p=0.02)})))
    S = _states(400, seed=21)
    batch = ctrl.torque_batch(JointState(*S), 0.0)
    assert batch.shape == (400,)
    for i in range(S.shape[1]):
        tau = ctrl.torque(JointState(*S[:, i]), 0.0)
        assert tau == pytest.approx(batch[i], rel=1e-9, abs=1e-9)
        v = ctrl.last_virtual
        assert v is not None
        tm = terms(ctrl.law, *S[:, i])
        got = np.array([v.theta_s, v.r_s, v.omega_s, v.r_dot, v.T_s, v.R_s])
        want = np.array([tm.theta_s, tm.r_s, tm.omega_s, tm.r_dot, tm.T_s, tm.R_s], dtype=float)
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)


def test_virtual_inputs_and_reset() -> None:
    ctrl = KapitzaController(_cfg())
    assert ctrl.virtual_inputs() is None
    s = JointState(0.1, -0.2, 0.3, 0.4)
    ctrl.torque(s, 0.0)
    assert ctrl.virtual_inputs() == ctrl.virtual_inputs(s)
    ctrl.reset()
    assert ctrl.last_virtual is None
