"""ROA sweep and CLI on a small grid; robustness study on a few levels."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
from typer.testing import CliRunner

from acrobot_hil.cli.app import app
from acrobot_hil.config import parse_config
from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.control import make_controller
from acrobot_hil.dynamics import JointState
from acrobot_hil.roa import RoaGrid, roa_settings, run_roa, summary
from acrobot_hil.robustness import GroupedController, Level, markdown_table, run_study
from acrobot_hil.sim.batch import BatchSettings, Outcome, simulate_batch

CFG = AcrobotConfig()


def test_roa_grid_covers_the_requested_box() -> None:
    g = RoaGrid.regular(9, 7)
    s = g.initial_states()
    assert g.shape == (9, 7)
    assert len(s.theta_p) == 63
    assert (s.theta_p.min(), s.theta_p.max()) == (-math.pi / 2, math.pi / 2)
    assert (s.theta_a.min(), s.theta_a.max()) == (-math.pi, math.pi)
    assert not np.any(s.omega_p) and not np.any(s.omega_a)


def test_roa_upright_centre_converges_and_far_cases_do_not() -> None:
    r = run_roa(CFG, "lqr", RoaGrid.regular(9, 9), roa_settings(CFG, duration=1.5), 150.0)
    m = r.outcome_map()
    assert m[4, 4] == Outcome.CONVERGED  # the grid's centre is the upright itself
    assert np.count_nonzero(m != Outcome.CONVERGED) >= 70
    s = summary(r)
    assert sum(s["fractions"].values()) == 1.0
    # lqr has no bound of its own (n/a): far from upright it asks for far more than 150 N·m, and
    # what reaches the plant is that raw demand clamped to the sweep's bound, case by case.
    raw, applied = r.result.peak_torque_raw, r.result.peak_torque
    assert float(raw.max()) > 10 * 150.0
    np.testing.assert_array_equal(applied, np.minimum(raw, 150.0))
    assert s["peak_torque_nm_all"]["max"] == 150.0


def test_roa_mpc_plans_within_its_own_bound() -> None:
    # The MPC's bound is its own (limits.torque here): its raw output stays inside it from every
    # start, including those that need all of it; the sweep's clamp (1e9) never acts.
    cfg = parse_config({"limits": {"torque": 150.0}, "controller": {"mpc": {"solve": "inline"}}})
    r = run_roa(cfg, "mpc", RoaGrid.regular(3, 3), roa_settings(cfg, duration=0.5), 1e9)
    raw = r.result.peak_torque_raw
    np.testing.assert_array_equal(r.result.peak_torque, raw)
    assert float(raw.max()) <= 150.0 + 1e-9
    assert float(raw.max()) >= 0.999 * 150.0


def test_roa_cli_writes_png_csv_and_summary(tmp_path: Path) -> None:
    res = CliRunner().invoke(
        app,
        [
            "roa",
            "--controller",
            "pfl",
            "--grid",
            "5",
            "--duration",
            "0.5",
            "--torque-limit",
            "150",
            "--out",
            str(tmp_path),
            "--no-progress",
        ],
    )
    assert res.exit_code == 0, res.output
    summary_json = json.loads((tmp_path / "roa-pfl.json").read_text())
    assert summary_json["cases"] == 25
    rows = list(csv.DictReader((tmp_path / "roa-pfl.csv").open()))
    assert len(rows) == 25
    assert {r["outcome"] for r in rows} <= {"converged", "diverged", "helicopter"}
    assert (tmp_path / "roa-pfl.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_roa_cli_bad_input_is_one_line_error(tmp_path: Path) -> None:
    runner = CliRunner()
    for args in (["--controller", "bogus"], ["--grid", "1"], ["--duration", "-1"], ["--torque-limit", "0"]):
        res = runner.invoke(app, ["roa", *args, "--out", str(tmp_path), "--no-progress"])
        assert res.exit_code == 2, args
        lines = [ln for ln in res.output.splitlines() if ln.strip()]
        assert len(lines) == 1 and lines[0].startswith("error: "), res.output


def test_grouped_controller_at_lower_rate_equals_a_slower_loop() -> None:
    init = JointState(np.array([0.01, -0.01]), np.array([0.02, 0.0]), np.zeros(2), np.zeros(2))
    fast = BatchSettings(duration=0.3, step=1e-3, control_rate=1000.0)
    slow = BatchSettings(duration=0.3, step=1e-3, control_rate=100.0)
    idx = np.arange(2, dtype=np.int64)
    grouped = simulate_batch(
        CFG.plant, lambda: GroupedController([(idx, make_controller("lqr", CFG), 100.0)], 2), init, fast
    )
    direct = simulate_batch(CFG.plant, lambda: make_controller("lqr", CFG), init, slow)
    for a, b in zip(grouped.final, direct.final, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)


def test_robustness_scores_follow_the_levels() -> None:
    levels = [
        Level("nominal", 1.0, ""),
        Level("torque limit", 0.5, "N·m", case={"torque_limit": 0.5}),
        Level("mass m_p", 1.125, "× nominal", model_scale={"m_p": 1.125}),
    ]
    # 3 s: "converged" means inside the band over the last second, and LQR's first swing leaves it for ~1.2 s.
    r = run_study(CFG, "lqr", starts=3, duration=3.0, levels=levels)
    assert r.success.shape == (3, 3)
    assert r.success[0].all()  # tiny starts from upright: nominal LQR balances
    assert not r.success[1].any()  # 0.5 N·m cannot hold the Acrobot up
    scores = r.category_scores()
    assert scores["torque limit"] == 0.5  # the 3 nominal successes + 0 of 3
    table = markdown_table([r])
    assert "| torque limit | 0.50 |" in table
