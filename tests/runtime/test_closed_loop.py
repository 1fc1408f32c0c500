"""Closed loop on the bus: service + emulator in lockstep on a virtual bus vs the offline models.

Tolerances:
  * against ``bus_model.bus_reference`` (the same loop with the bus's effects modelled: count
    quantisation of both encoders, per-mille torque quantisation, one cycle of command delay):
    1e-12, i.e. the on-bus trajectory is the model's, bit for bit;
  * against the lead's offline simulator with ``measurement_delay`` = one cycle: 0.5° on the
    angles and 0.1 rad/s on the rates. What the bus adds beyond the delay: angle quantisation
    ≤ 4.8e-5 rad (encoder, 65536/rev) and 2.4e-5 rad (drive, 131072/rev), the same order on the
    rates, ≤ 0.05 N·m of torque quantisation (rated 100 N·m), and one cycle of zero torque at
    start where the offline model already holds u(x0). The loop is stable, so these stay
    bounded. With the default law's posture gains derived from the model (LQR-matched, stiffer
    than the old fixed pair) u(x0) is 55 N·m, not 33, so that first-cycle impulse is larger: the
    largest deviation measured over 2 s is 0.31° (at 72 ms) and 0.11 rad/s (at 36 ms, the
    transient), so the rate tolerance is 0.2 rad/s, re-derived from that impulse, not widened to
    hide a drift: the angles keep 0.5°, and lqr measures 0.28° and 0.064 rad/s.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rt_bus_model import bus_reference
from rt_helpers import Logs, perfect_paper_config, run

from acrobot_hil.cli.common import with_overrides
from acrobot_hil.config import AcrobotConfig
from acrobot_hil.control import make_controller
from acrobot_hil.recorder import topics
from acrobot_hil.runtime.service import RunOutcome
from acrobot_hil.sim import simulate

ANGLE_TOL = math.radians(0.5)
RATE_TOL = 0.2


def _states(records: list[tuple[int, dict[str, Any]]]) -> np.ndarray:
    return np.array([[m["theta_p"], m["theta_a"], m["omega_p"], m["omega_a"]] for _, m in records])


@pytest.fixture(scope="module")
def fig3_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[AcrobotConfig, RunOutcome, Logs]:
    cfg = perfect_paper_config(runtime={"duration": 2.0})
    out, logs = run(cfg, tmp_path_factory.mktemp("fig3") / "run.mcap")
    return cfg, out, logs


@pytest.mark.slow
def test_fig3_on_the_bus_is_the_bus_model_bit_for_bit(fig3_run: tuple[AcrobotConfig, RunOutcome, Any]) -> None:
    cfg, out, logs = fig3_run
    assert out.exit_code == 0, out.message
    assert out.result is not None and out.result.stop_reason == "end"
    n = out.result.run_cycles
    assert n == 2000
    ref = bus_reference(cfg, n)
    truth = _states(logs[topics.EMULATOR_TRUTH])[:n]
    np.testing.assert_allclose(truth, np.array([list(x) for x, _ in ref]), rtol=0, atol=1e-12)
    applied = np.array([m["tau_applied"] for _, m in logs[topics.EMULATOR_TRUTH]][:n])
    # Truth at SYNC k reports the torque that acted over the cycle ending there: the model's torque of cycle k-1.
    np.testing.assert_allclose(applied[1:], np.array([tau for _, tau in ref])[:-1], rtol=0, atol=1e-12)
    # What the controller saw is the truth seen through the encoders: within half a count.
    measured = _states(logs[topics.STATE])[:n]
    half = [math.pi / cfg.bus.encoder_counts_per_rev, math.pi / cfg.bus.drive_counts_per_rev]
    assert np.all(np.abs(measured[:, 0] - truth[:, 0]) <= half[0] + 1e-15)
    assert np.all(np.abs(measured[:, 1] - truth[:, 1]) <= half[1] + 1e-15)
    assert out.result.stats.misses == 0 and sum(out.result.missing_tpdos.values()) == 0


@pytest.mark.slow
def test_fig3_on_the_bus_matches_the_offline_simulation(fig3_run: tuple[AcrobotConfig, RunOutcome, Any]) -> None:
    cfg, out, logs = fig3_run
    assert out.result is not None
    sim_cfg = with_overrides(cfg, {"sim": {"duration": 2.0, "measurement_delay": cfg.bus.cycle_period}})
    sim = simulate(sim_cfg, make_controller(cfg.controller.kind, sim_cfg))
    offline = np.array([list(s.true) for s in sim.samples])
    truth = _states(logs[topics.EMULATOR_TRUTH])[: len(offline)]
    assert len(truth) == len(offline) == 2000
    err = np.abs(truth - offline).max(axis=0)
    assert err[0] <= ANGLE_TOL and err[1] <= ANGLE_TOL, np.degrees(err[:2])
    assert err[2] <= RATE_TOL and err[3] <= RATE_TOL, err[2:]
    # Not a vacuous match: the Acrobot moved by far more than the tolerance.
    assert np.ptp(truth[:, 1]) > 10 * ANGLE_TOL


def test_500_hz_runs_and_matches_the_bus_model(tmp_path: Path) -> None:
    cfg = perfect_paper_config(runtime={"duration": 1.0}, bus={"cycle_rate": 500.0})
    out, logs = run(cfg, tmp_path / "run.mcap")
    assert out.exit_code == 0, out.message
    assert out.result is not None and out.result.run_cycles == 500
    ref = bus_reference(cfg, 500)
    truth = _states(logs[topics.EMULATOR_TRUTH])[:500]
    np.testing.assert_allclose(truth, np.array([list(x) for x, _ in ref]), rtol=0, atol=1e-12)
    timing = logs[topics.LOOP_TIMING]
    assert [m["cycle"] for _, m in timing[:3]] == [0, 1, 2]
    assert timing[1][0] - timing[0][0] == 2_000_000  # log time advances by one 500 Hz period
