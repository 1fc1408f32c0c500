"""The MPC in the service: lockstep solves inline (the bus model, bit for bit), the wall clock in background.

``mpc.solve: auto`` (the default) is resolved where the service builds the controller; the user
never chooses. ``close()`` stops the background worker on every exit path.
"""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rt_helpers import paper_config, run
from test_disturbance import _reference

from acrobot_hil.config import AcrobotConfig
from acrobot_hil.control import registry
from acrobot_hil.control.mpc import MpcController, MpcStats
from acrobot_hil.dynamics import JointState
from acrobot_hil.runtime.service import EXIT_EXCEPTION, EXIT_OK
from acrobot_hil.sim import is_upright
from acrobot_hil.sim.paper import FIG4_FORCE

LIMIT = 150.0  # N·m: the bound under which the linear laws lose the Fig. 4 push


def _mpc_config(**sections: Any) -> AcrobotConfig:
    sections.setdefault("limits", {})["torque"] = LIMIT
    ctl = sections.setdefault("controller", {})
    ctl["kind"] = "mpc"
    return paper_config(**sections)


def _fig4(cfg: AcrobotConfig) -> AcrobotConfig:
    sim: dict[str, Any] = {"initial": {"theta_p": 0.0, "theta_a": 0.0}, "disturbances": [FIG4_FORCE.model_dump()]}
    return cfg.model_validate({**cfg.model_dump(), "sim": {**cfg.sim.model_dump(), **sim}})


def _truth(logs: Any) -> np.ndarray:
    keys = ("theta_p", "theta_a", "omega_p", "omega_a")
    return np.array([[m[k] for k in keys] for _, m in logs["/emulator/truth"]])


def _mpc_threads() -> set[threading.Thread]:
    return {th for th in threading.enumerate() if th.name.startswith("mpc")}


@pytest.mark.slow
def test_fig4_push_over_the_bus_recovers_and_is_the_bus_model_bit_for_bit(tmp_path: Path) -> None:
    duration = 8.0  # the offline run settles at 5.15 s
    cfg = _fig4(_mpc_config(runtime={"duration": duration, "log_frames": False}))
    assert cfg.controller.mpc.solve == "auto"
    out, logs = run(cfg, tmp_path / "run.mcap")
    assert out.exit_code == EXIT_OK, out.message
    stats = out.controller_stats
    assert isinstance(stats, MpcStats)
    assert not stats.background  # lockstep: auto means inline
    assert stats.failed == 0 and stats.solves >= round(duration / cfg.controller.mpc.step)
    n = round(duration * cfg.bus.cycle_rate)
    truth = _truth(logs)
    # Deterministic inline solves make the bus run the bus model (the offline loop with the bus's
    # quantisation and one-cycle actuation delay), bit for bit, through the whole recovery.
    np.testing.assert_allclose(truth[:n], _reference(cfg, n), rtol=0, atol=1e-12)
    assert float(np.abs(truth[:n, 1]).max()) > 1.0  # the large elbow swing the linear laws cannot make
    assert is_upright(JointState(*truth[n - 1]))  # and back up, holding still, after the push ended at 3 s
    assert max(abs(m["tau_a"]) for _, m in logs["/acrobot/command"]) <= LIMIT
    assert any(k == "mpc solves" and "(inline)" in v and " 0 failed" in v for k, v in out.summary)


def test_wall_clock_run_solves_in_background_without_stalling_the_loop(tmp_path: Path) -> None:
    cfg = _mpc_config(
        # Generous drive watchdogs, feedback checks and envelopes: this shared 2-core machine stalls at
        # times (tens of ms on some hosts, the plant running on meanwhile), and the test is about where the
        # solver runs, not about the machine keeping 1 kHz. (One CI run swung θ_a past the 170° envelope.)
        bus={"sync_timeout_cycles": 2000, "rpdo_timeout_cycles": 2000},
        limits={"theta_p_max": 100.0, "theta_a_max": 100.0, "com_angle_max": 100.0, "joint_velocity": 1000.0},
        emulator={"clock": "wall"},
        runtime={
            "duration": 1.5,
            "tpdo_timeout_cycles": 1000,
            "max_consecutive_misses": 100000,
            "max_angle_step": 1.0,
            "log_frames": False,
        },
        sim={"initial": {"theta_p": 0.02, "theta_a": 0.0}},
    )
    assert cfg.controller.mpc.solve == "auto"
    before = _mpc_threads()
    out, _ = run(cfg, tmp_path / "run.mcap")
    assert out.exit_code == EXIT_OK, out.message
    assert out.result is not None and out.result.stop_reason == "end"
    stats = out.controller_stats
    assert isinstance(stats, MpcStats)
    assert stats.background  # wall clock: auto means background
    assert stats.solves >= 5 and stats.failed == 0  # 30 re-plan instants; the loop skips cycles it lacks data for
    assert not (_mpc_threads() - before)  # the service closed the controller: its worker is gone
    # An inline solve would hold its cycle for the whole solve: every re-plan would be a cycle whose
    # SYNC→RPDO latency exceeds most solve times. In background those cycles are ordinary; only machine
    # stalls remain, far fewer than the solves (measured 0–2 such cycles against 30 solves).
    latency = out.result.stats.latency_s()
    slow = int((latency > 0.75 * float(np.median(stats.solve_times))).sum())
    assert slow < stats.solves / 2, (slow, stats.solves, float(np.median(stats.solve_times)))
    assert any(k == "mpc solves" and "(background)" in v for k, v in out.summary)


class _Failing(MpcController):
    """The real MPC (background worker included) that raises at its 30th call, and counts close()."""

    closed = 0

    def __init__(self, cfg: AcrobotConfig) -> None:
        super().__init__(cfg)
        self.calls = 0

    def torque(self, state: JointState, t: float) -> float:
        self.calls += 1
        if self.calls == 30:
            raise RuntimeError("solver bug")
        return super().torque(state, t)

    def close(self) -> None:
        type(self).closed += 1
        super().close()


def test_controller_is_closed_when_the_loop_fails(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(registry.CONTROLLERS, "mpc", _Failing)
    monkeypatch.setattr(_Failing, "closed", 0)
    # Background forced in lockstep, so a real worker thread exists to be stopped.
    cfg = _mpc_config(runtime={"duration": 0.2}, controller={"mpc": {"solve": "background"}})
    before = _mpc_threads()
    out, _ = run(cfg, tmp_path / "run.mcap")
    assert out.exit_code == EXIT_EXCEPTION and out.message is not None and "solver bug" in out.message
    assert _Failing.closed == 1
    assert not (_mpc_threads() - before)


def test_controller_is_closed_after_a_clean_lockstep_run(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    class Counting(MpcController):
        closed = 0

        def close(self) -> None:
            Counting.closed += 1
            super().close()

    monkeypatch.setitem(registry.CONTROLLERS, "mpc", Counting)
    out, _ = run(_mpc_config(runtime={"duration": 0.1}), tmp_path / "run.mcap")
    assert out.exit_code == EXIT_OK, out.message
    assert Counting.closed == 1
    assert isinstance(out.controller_stats, MpcStats) and not out.controller_stats.background
    assert out.controller_stats.solves >= 2  # t = 0 and 0.05 s
