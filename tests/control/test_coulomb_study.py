"""The stuck-base physics and the Coulomb rerun of control/coulomb.py (issue 12 section 4)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from acrobot_hil.config import load_config
from acrobot_hil.config.models import PlantParams
from acrobot_hil.control import coulomb
from acrobot_hil.control.linearise import upright_linearisation
from acrobot_hil.control.lqr import LqrController
from acrobot_hil.control.registry import make_controller
from acrobot_hil.dynamics import AcrobotModel, JointState, rk4_step
from acrobot_hil.dynamics.model import bias
from acrobot_hil.robustness.study import default_levels

PAPER = PlantParams(l_p=0.75, l_a=0.5, m_p=7.0, m_a=8.0, g=9.81)


@pytest.mark.parametrize("theta_p_deg", [-1.5, -0.3, 0.0, 0.4, 2.0])
def test_neutral_posture_has_no_gravity_torque_about_the_base(theta_p_deg: float) -> None:
    tp = math.radians(theta_p_deg)
    ta = coulomb.neutral_posture(PAPER, tp)
    # The model's own bias term at rest (b_p = −gravity torque about the base), not the module's formula.
    b_p, _ = bias(AcrobotModel.from_params(PAPER), tp, ta, 0.0, 0.0)
    assert abs(b_p) < 1e-9
    if theta_p_deg:
        assert ta / tp == pytest.approx(-(15.25 / 4.0), rel=0.01)  # (A + B)/B of the section IV plant


def test_stuck_limit_is_where_friction_stops_holding_the_box_edge() -> None:
    box = math.radians(2.0)
    limits = [coulomb.stuck_theta_p_limit(PAPER, c) for c in (0.1, 0.25, 0.5, 1.0)]
    assert [round(math.degrees(v), 2) for v in limits] == [0.56, 0.62, 0.72, 0.91]
    for c, lim in zip((0.1, 0.25, 0.5, 1.0), limits, strict=True):
        # At the limit the best lean inside the box leaves exactly c; a hair beyond, more than c.
        assert coulomb.base_gravity_torque(PAPER, lim, -box) == pytest.approx(c, abs=1e-6)
        assert coulomb.base_gravity_torque(PAPER, lim + 1e-4, -box) > c
    with pytest.raises(ValueError, match="finite"):
        coulomb.stuck_theta_p_limit(PAPER, float("nan"))


def test_levels_are_the_robust_commands_coulomb_levels_at_both_joints() -> None:
    lv = coulomb.coulomb_levels()
    want = [x for x in default_levels(150.0) if x.category == "Coulomb friction"]
    assert lv[0].category == "nominal" and lv[1:] == want
    assert [x.friction for x in lv[1:]] == [(0.0, 0.1), (0.0, 0.25), (0.0, 0.5), (0.0, 1.0)]


def test_base_damping_reaches_the_design_model_only() -> None:
    cfg = load_config("configs/evidence-150.yaml")
    c = coulomb.with_base_damping(cfg, 100.0)
    assert c.controller_model.friction.viscous_p == 100.0
    assert c.plant.friction.viscous_p == cfg.plant.friction.viscous_p == 0.0


@pytest.mark.parametrize(
    "argv",
    [
        ["--starts", "0"],
        ["--base-damping", "nan"],
        ["--base-damping", "-1"],
        ["--controller", "bogus"],
        ["--dither", "nan", "50"],
        ["--dither", "-1", "50"],
        ["--dither", "10", "600"],
        ["--dither", "10", "50", "--fade-deg", "0.1", "0.3"],
        ["--dither", "10", "50", "--fade-time", "inf"],
        ["--hold"],
        ["--fade-deg", "0.3", "0.05"],
        ["--also", "bogus"],
    ],
)
def test_bad_arguments_are_one_line_errors(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert coulomb.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ")


def test_missing_config_is_an_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert coulomb.main(["--config", "/nonexistent/x.yaml"]) == 2
    assert capsys.readouterr().err.startswith("error: ")


def test_rerun_reports_every_level_and_the_score(capsys: pytest.CaptureFixture[str]) -> None:
    assert coulomb.main(["--controller", "lqr", "--starts", "1"]) == 0
    out = capsys.readouterr().out.splitlines()
    rows = [line for line in out if line.startswith("lqr ")]
    assert rows[0].startswith("lqr nominal") and "kept 1/1" in rows[0]
    assert [r.split()[2] for r in rows[1:5]] == ["0.1", "0.25", "0.5", "1"]
    # The score counts the nominal row with the four Coulomb rows, as `acrobot-hil robust` does.
    kept = sum(int(r.split("kept ")[1].split("/")[0]) for r in rows[:5])
    assert rows[5] == f"lqr Coulomb friction score {kept / 5:.3f}"


def test_dither_flags_reach_the_config_and_the_extra_categories_run(capsys: pytest.CaptureFixture[str]) -> None:
    cfg = coulomb.with_dither_settings(
        load_config("configs/evidence-150.yaml"), 120.0, 50.0, fade=(0.005, 0.001), fade_time=0.4, hold=True
    )
    d = cfg.controller.dither
    assert (d.amplitude, d.frequency, d.fade_full, d.fade_zero, d.fade_time, d.hold) == (
        120,
        50,
        0.005,
        0.001,
        0.4,
        True,
    )
    argv = ["--controller", "lqr", "--starts", "1", "--dither", "120", "50", "--hold", "--also", "viscous friction"]
    assert coulomb.main(argv) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("dither: square 120 N·m at 50 Hz") and "stuck-base hold" in out[0]
    rows = [line.split(" kept")[0].rstrip() for line in out if line.startswith("lqr ")]
    viscous = [f"lqr viscous friction {v} N·m·s/rad" for v in ("0.05", "0.1", "0.2", "0.5")]
    coulombs = [f"lqr Coulomb {c} N·m" for c in ("0.1", "0.25", "0.5", "1")]
    assert rows[:9] == ["lqr nominal", *viscous, *coulombs]
    assert rows[9].startswith("lqr Coulomb friction score ") and rows[10].startswith("lqr viscous friction score ")


def test_lqr_loses_stability_long_before_a_stuck_base_damping() -> None:
    """Why a fixed law cycles: its loop is stable only for a small base damping, a stuck tanh base is c/ε."""
    cfg = load_config("configs/evidence-150.yaml")
    d = coulomb.lqr_damping_limit(cfg)
    assert 1.0 < d < 0.1 / cfg.plant.friction.coulomb_smoothing / 10.0
    k = LqrController(cfg).K
    m = AcrobotModel.from_params(cfg.plant)
    for damping, stable in ((0.98 * d, True), (1.02 * d, False), (100.0, False)):
        a, b = upright_linearisation(replace(m, viscous_p=damping))
        assert bool(np.max(np.linalg.eigvals(a - b @ k).real) < 0.0) is stable


def test_dither_slip_amplitudes_are_what_the_plant_does() -> None:
    """The printed slip amplitudes against the plant itself: the dither alone on the frictionless model from rest
    at upright, one period (gravity's share over 20 ms at ≤ 0.05° is below the 1 % tolerance)."""
    cfg = coulomb.with_dither_settings(load_config("configs/evidence-150.yaml"), 100.0, 50.0, fade=(0.0, 0.0))
    law = make_controller("none", cfg)
    m = AcrobotModel.from_params(cfg.plant)
    s = JointState(0.0, 0.0, 0.0, 0.0)
    wp, wa = [], []
    for k in range(20):
        s = rk4_step(m, s, law.torque(s, k / 1000.0), 1e-3)
        wp.append(s.omega_p)
        wa.append(s.omega_a)
    v_p, v_a = coulomb.dither_slip(cfg)
    assert (max(wp) - min(wp)) / 2.0 == pytest.approx(v_p, rel=0.01)
    assert (max(wa) - min(wa)) / 2.0 == pytest.approx(v_a, rel=0.01)
