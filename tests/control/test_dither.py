"""The elbow dither and the stuck-base hold (control/dither.py; issue 12 section 4)."""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import numpy as np
import pytest
from pydantic import ValidationError

from acrobot_hil.config import load_config
from acrobot_hil.config.dither import DitherSettings
from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.control.dither import DitherController, with_dither
from acrobot_hil.control.lqr import LqrController
from acrobot_hil.control.registry import make_controller
from acrobot_hil.control.zero import ZeroController
from acrobot_hil.dynamics import AcrobotModel, JointState, rk4_step
from acrobot_hil.robustness.study import Level, run_study

RATE = 1000.0


def _cfg(**dither: object) -> AcrobotConfig:
    cfg = load_config("configs/evidence-150.yaml")
    d = DitherSettings.model_validate(dither)
    return cfg.model_copy(update={"controller": cfg.controller.model_copy(update={"dither": d})})


def _zero_law(cfg: AcrobotConfig) -> ZeroController:
    return ZeroController(cfg)


@pytest.mark.parametrize(("waveform", "frequency"), [("square", 50.0), ("square", 500.0), ("sine", 125.0)])
def test_dither_is_zero_mean_over_a_period_and_has_its_amplitude(waveform: str, frequency: float) -> None:
    cfg = _cfg(amplitude=7.0, frequency=frequency, waveform=waveform, fade_full=0.0, fade_zero=0.0)
    law = with_dither(_zero_law(cfg), cfg)
    assert isinstance(law, DitherController)
    n = round(RATE / frequency)  # one period of ticks
    s = JointState(0.01, -0.02, 0.0, 0.0)
    u = np.array([law.torque(s, k / RATE) for k in range(3 * n)])  # the wrapped law's own torque is 0
    for p in range(3):
        assert abs(float(np.sum(u[p * n : (p + 1) * n]))) < 1e-9
    if waveform == "square":
        # ±a, half a period each: the reaction on the base is a triangle wave, not a drift.
        assert set(np.round(u, 12)) == {7.0, -7.0}
        assert np.all(u[: n // 2] == 7.0) and np.all(u[n // 2 : n] == -7.0)
    else:
        assert float(np.max(u)) == pytest.approx(7.0, rel=1e-9)


def test_dither_off_is_the_law_itself() -> None:
    cfg = load_config("configs/evidence-150.yaml")
    assert not cfg.controller.dither.enabled
    law = make_controller("lqr", cfg)
    assert type(law) is LqrController
    ref = LqrController(cfg)
    rng = np.random.default_rng(3)
    for _ in range(20):
        s = JointState(*(float(v) for v in rng.uniform(-0.05, 0.05, 4)))
        assert law.torque(s, 0.123) == ref.torque(s, 0.123)


def test_dither_on_adds_exactly_the_waveform_to_the_law() -> None:
    cfg = _cfg(amplitude=3.0, frequency=50.0, fade_full=0.0, fade_zero=0.0)
    law = make_controller("lqr", cfg)
    assert isinstance(law, DitherController)
    ref = LqrController(cfg)
    s = JointState(0.004, -0.01, 0.02, -0.05)
    for k in range(40):
        t = k / RATE
        assert law.torque(s, t) - ref.torque(s, t) == pytest.approx(3.0 if (k // 10) % 2 == 0 else -3.0, abs=1e-9)


def test_fade_follows_the_state_envelope_not_the_clock() -> None:
    cfg = _cfg(amplitude=10.0, frequency=50.0, fade_full=0.01, fade_zero=0.002, fade_time=0.1)
    law = with_dither(_zero_law(cfg), cfg)
    far, near = JointState(0.02, 0.0, 0.0, 0.0), JointState(0.0, 0.0, 0.0, 0.0)
    assert abs(law.torque(far, 0.0)) == 10.0
    # Far from upright the dither stays full however long the run lasts ...
    assert all(abs(law.torque(far, k / RATE)) == 10.0 for k in range(1, 2000))
    # ... and at upright it decays with the envelope: full at first, none once exp(−t/0.1)·0.02 < 0.002.
    amps = [abs(law.torque(near, 2.0 + k / RATE)) for k in range(1, 600)]
    assert amps[0] == pytest.approx(10.0, rel=0.02) and amps[-1] == 0.0
    assert all(a >= b - 1e-12 for a, b in itertools.pairwise(amps))


@pytest.mark.parametrize(
    "bad",
    [
        {"amplitude": -1.0},
        {"amplitude": float("nan")},
        {"frequency": float("inf")},
        {"frequency": 0.0},
        {"fade_full": 0.001, "fade_zero": 0.002},
        {"fade_time": -1.0},
        {"hold_rate_enter": 0.02, "hold_rate_exit": 0.01},
        {"hold_kp": float("nan")},
    ],
)
def test_bad_settings_are_rejected(bad: dict[str, float]) -> None:
    with pytest.raises(ValidationError):
        DitherSettings.model_validate({"amplitude": 1.0, **bad})


def test_frequency_above_half_the_rate_is_an_error_at_the_configs_rate_and_lowered_at_another() -> None:
    cfg = _cfg(amplitude=1.0, frequency=600.0)
    with pytest.raises(ValueError, match="above half the control rate"):
        make_controller("lqr", cfg)
    # A slower caller (the robust study's 100 Hz level) gets the fastest wave it can make: ±a every call.
    law = make_controller("lqr", cfg, period=0.01)
    assert isinstance(law, DitherController) and law.settings.frequency == 50.0


def _friction_plant(cfg: AcrobotConfig, c: float) -> AcrobotModel:
    return replace(AcrobotModel.from_params(cfg.plant), coulomb_p=c, coulomb_a=c)


def test_batch_path_is_the_scalar_path_through_hold_and_release() -> None:
    """Drive the batch law along its own closed loop (Coulomb 0.25 N·m, three starts), then feed each case's
    states to a scalar law: the torques agree at every tick, through the dither, the hold and its release."""
    cfg = load_config("configs/evidence-150-dither.yaml")
    m = _friction_plant(cfg, 0.25)
    starts = JointState(np.radians([0.3, -0.45, 0.1]), np.radians([0.8, -0.2, -1.0]), np.zeros(3), np.zeros(3))
    batch = make_controller("lqr", cfg)
    assert isinstance(batch, DitherController)
    batch.reset()
    s = starts
    states, torques, held = [], [], []
    for k in range(6000):
        t = k / RATE
        u = batch.torque_batch(s, t)
        states.append(s)
        torques.append(u)
        held.append(np.array(batch.holding))
        s = rk4_step(m, s, np.clip(u, -150.0, 150.0), 1.0 / RATE, xp=np)
    assert np.any(np.array(held)), "the hold never engaged: the case does not test it"
    for i in range(3):
        scalar = make_controller("lqr", cfg)
        scalar.reset()
        for k, st in enumerate(states):
            x = JointState(*(float(v[i]) for v in st))
            assert scalar.torque(x, k / RATE) == pytest.approx(float(torques[k][i]), abs=1e-9), (i, k)


def _study(cfg: AcrobotConfig, c: float) -> np.ndarray:
    lv = [Level("nominal", 1.0, ""), Level("Coulomb friction", c, "N·m", friction=(0.0, c))]
    return run_study(cfg, "lqr", starts=2, seed=0, levels=lv).success


def test_dither_with_hold_converges_under_base_coulomb_friction_where_the_plain_law_does_not() -> None:
    """The study's own set-up (10 s, 150 N·m, friction at both joints), two of its seeded starts, 0.25 N·m."""
    plain = load_config("configs/evidence-150.yaml")
    dithered = load_config("configs/evidence-150-dither.yaml")
    p, d = _study(plain, 0.25), _study(dithered, 0.25)
    assert p[0].all() and d[0].all()  # the nominal row: both keep it (on a free base the hold lets go)
    assert not p[1].any()  # the plain law ends in its stick-slip cycle
    assert d[1].all()  # the dither brings the state to upright, the hold keeps the stuck base there


def test_on_a_free_base_the_hold_lets_go_for_good_and_the_law_converges() -> None:
    """No friction: the hold engages once the state has settled (it cannot tell a free base at rest from a stuck
    one), the base drifts under it, and from then on the law runs alone, dither and hold off, and converges."""
    cfg = load_config("configs/evidence-150-dither.yaml")
    m = AcrobotModel.from_params(cfg.plant)
    law = make_controller("lqr", cfg)
    assert isinstance(law, DitherController)
    law.reset()
    s = JointState(np.radians([0.3, -0.4]), np.radians([-0.5, 0.9]), np.zeros(2), np.zeros(2))
    held = np.zeros(2, dtype=bool)
    for k in range(10000):
        u = law.torque_batch(s, k / RATE)
        held |= np.asarray(law.holding)
        s = rk4_step(m, s, np.clip(u, -150.0, 150.0), 1.0 / RATE, xp=np)
    assert held.all(), "the hold never engaged: the case does not test the release"
    assert np.all(law.free) and not np.any(law.holding)
    assert np.all(law.last_dither == 0.0)
    assert np.all(np.abs(np.concatenate([s.theta_p, s.theta_a])) < math.radians(0.01))
    assert np.all(np.abs(np.concatenate([s.omega_p, s.omega_a])) < 1e-3)
