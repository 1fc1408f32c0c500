"""Closed loop on the bus: service + emulator in lockstep on a virtual bus vs the offline models.

Both references run on the closed-loop core (``acrobot_hil.closedloop``) with the DEFAULT config
(``configs/paper.yaml``: the realistic twin, the Kalman stage), the twin and the estimator included.

Tolerances:
  * against ``rt_bus_model.bus_reference`` (the core's plant, sensor and actuator with the bus's integer
    encodings, the one-period command delay and the per-mille torque): 1e-12 on the true state, the
    decoded measurement and the applied torque, i.e. the on-bus run is the model's, bit for bit (it is
    exactly equal on this host; the 1e-12 only allows another libm).
  * against the offline simulator ``sim.simulate`` (the same core), given the bus's one-period command
    delay at the controller boundary (``_CommandDelay``; ``sim`` has no command-delay knob):
    - with the per-mille torque quantum applied there too, 1e-9: the simulator and the emulator run the
      same core (measured 7.7e-12 rad and 5.8e-11 rad/s over 2 s);
    - without it, 0.2° on the angles and 0.2 rad/s on the rates (measured 0.054° and 0.092 rad/s). The
      quantum (≤ 0.05 N·m at 100 N·m rated) flips encoder counts, and each flip is a 0.048 rad/s step
      of the differenced velocity, so this deviation is a sum of such steps, not a drift, and it moves
      by whole steps with any change to the law: scaling the emulator's torque by 1 + 1e-6 moved it to
      0.110 rad/s. 0.1 rad/s would fail on the next retune; the 1e-9 check above is the tight one.
    Last session this comparison used ``sim.measurement_delay`` as the stand-in for the command delay and
    needed 0.5° and 0.2 rad/s: a measurement delay is not a command delay for the Kalman stage (it is fed
    the torque it asked for; on the bus that torque acts a cycle later), and the offline loop applied
    u(x0) in the first cycle where the bus applies zero.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rt_bus_model import BusTrace, bus_reference
from rt_helpers import Logs, paper_config, perfect_paper_config, run

from acrobot_hil.cia.scaling import DeviceUnits
from acrobot_hil.cli.common import with_overrides
from acrobot_hil.config import AcrobotConfig
from acrobot_hil.control import make_controller
from acrobot_hil.control.base import Controller
from acrobot_hil.dynamics import JointState
from acrobot_hil.recorder import topics
from acrobot_hil.runtime.service import RunOutcome
from acrobot_hil.sim import simulate

ANGLE_TOL = math.radians(0.2)
RATE_TOL = 0.2
SAME_CORE_TOL = 1e-9


def _states(records: list[tuple[int, dict[str, Any]]]) -> np.ndarray:
    return np.array([[m["theta_p"], m["theta_a"], m["omega_p"], m["omega_a"]] for _, m in records])


def assert_is_bus_reference(cfg: AcrobotConfig, logs: Logs, n: int) -> BusTrace:
    """The logged run equals ``bus_reference`` for ``n`` cycles: truth, decoded measurement, applied torque."""
    ref = bus_reference(cfg, n)
    truth = _states(logs[topics.EMULATOR_TRUTH])[:n]
    assert len(truth) == n
    np.testing.assert_allclose(truth, ref.truth, rtol=0, atol=1e-12)
    np.testing.assert_allclose(_states(logs[topics.STATE])[:n], ref.measured, rtol=0, atol=1e-12)
    # Truth at SYNC k reports the joint torque over the last sub-step before it (motor lag and ripple included).
    applied = np.array([m["tau_applied"] for _, m in logs[topics.EMULATOR_TRUTH]][:n])
    np.testing.assert_allclose(applied, ref.tau_applied, rtol=0, atol=1e-12)
    raw = np.array([m["tau_raw"] for _, m in logs[topics.COMMAND]][:n])
    np.testing.assert_allclose(raw, ref.tau_raw, rtol=0, atol=1e-12)
    return ref


class _CommandDelay(Controller):
    """``inner`` whose command reaches the plant one period late (zero in the first), as over the bus;
    ``permille``: also quantised to per-mille of rated torque as the RPDO carries it."""

    def __init__(self, inner: Controller, cfg: AcrobotConfig, permille: bool) -> None:
        self.inner = inner
        self.name = inner.name
        self.scaling = DeviceUnits.from_bus(cfg.bus) if permille else None
        self.limit = cfg.limits.torque
        self._next = 0.0

    def reset(self) -> None:
        self.inner.reset()
        self._next = 0.0

    def torque(self, state: JointState, t: float) -> float:
        tau = self.inner.torque(state, t)
        tau = 0.0 if not math.isfinite(tau) else max(-self.limit, min(self.limit, tau))
        if self.scaling is not None:
            tau = self.scaling.permille_to_torque(self.scaling.torque_to_permille(tau))
        out, self._next = self._next, tau
        return out


@pytest.fixture(scope="module")
def fig3_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[AcrobotConfig, RunOutcome, Logs]:
    cfg = paper_config(runtime={"duration": 2.0})
    # The default config, as `acrobot-hil run` uses it: not the perfect twin, and the Kalman stage on.
    assert cfg.emulator.twin.kind == "realistic" and cfg.estimator.kind == "kalman"
    out, logs = run(cfg, tmp_path_factory.mktemp("fig3") / "run.mcap")
    return cfg, out, logs


@pytest.mark.slow
def test_fig3_on_the_bus_is_the_bus_model_bit_for_bit(fig3_run: tuple[AcrobotConfig, RunOutcome, Any]) -> None:
    cfg, out, logs = fig3_run
    assert out.exit_code == 0, out.message
    assert out.result is not None and out.result.stop_reason == "end"
    n = out.result.run_cycles
    assert n == 2000
    assert_is_bus_reference(cfg, logs, n)
    truth = _states(logs[topics.EMULATOR_TRUTH])[:n]
    # What the controller saw is the truth seen through the encoders: the angles within half a count, the
    # rates the firmware's differenced velocity, which is not the true one.
    measured = _states(logs[topics.STATE])[:n]
    half = [math.pi / cfg.bus.encoder_counts_per_rev, math.pi / cfg.bus.drive_counts_per_rev]
    assert np.all(np.abs(measured[:, 0] - truth[:, 0]) <= half[0] + 1e-15)
    assert np.all(np.abs(measured[:, 1] - truth[:, 1]) <= half[1] + 1e-15)
    assert np.abs(measured[1:, 3] - truth[1:, 3]).max() > 1e-3
    # The law ran on the Kalman estimate, logged beside the measurement.
    assert len(logs[topics.ESTIMATE]) >= n
    assert out.result.stats.misses == 0 and sum(out.result.missing_tpdos.values()) == 0


@pytest.mark.slow
def test_fig3_on_the_bus_matches_the_offline_simulation(fig3_run: tuple[AcrobotConfig, RunOutcome, Any]) -> None:
    cfg, out, logs = fig3_run
    assert out.result is not None
    truth = _states(logs[topics.EMULATOR_TRUTH])[:2000]
    sim_cfg = with_overrides(cfg, {"sim": {"duration": 2.0}})
    for permille, tol in ((False, (ANGLE_TOL, RATE_TOL)), (True, (SAME_CORE_TOL, SAME_CORE_TOL))):
        law = _CommandDelay(make_controller(cfg.controller.kind, sim_cfg), cfg, permille)
        offline = np.array([list(s.true) for s in simulate(sim_cfg, law).samples])
        assert len(truth) == len(offline) == 2000
        err = np.abs(truth - offline).max(axis=0)
        assert err[0] <= tol[0] and err[1] <= tol[0], (permille, np.degrees(err[:2]))
        assert err[2] <= tol[1] and err[3] <= tol[1], (permille, err[2:])
    # Not a vacuous match: the Acrobot moved by far more than the tolerance.
    assert np.ptp(truth[:, 1]) > 100 * ANGLE_TOL


@pytest.mark.parametrize("twin", ["realistic", "perfect"])
def test_500_hz_runs_and_matches_the_bus_model(tmp_path: Path, twin: str) -> None:
    sections: dict[str, Any] = {"runtime": {"duration": 1.0}, "bus": {"cycle_rate": 500.0}}
    cfg = paper_config(**sections) if twin == "realistic" else perfect_paper_config(**sections)
    assert cfg.emulator.twin.kind == twin
    out, logs = run(cfg, tmp_path / "run.mcap")
    assert out.exit_code == 0, out.message
    assert out.result is not None and out.result.run_cycles == 500
    assert_is_bus_reference(cfg, logs, 500)
    timing = logs[topics.LOOP_TIMING]
    assert [m["cycle"] for _, m in timing[:3]] == [0, 1, 2]
    assert timing[1][0] - timing[0][0] == 2_000_000  # log time advances by one 500 Hz period
