"""The MPC in the service: lockstep solves inline (the bus model, bit for bit), the wall clock in background.

``mpc.solve: auto`` (the default) is resolved where the service builds the controller; the user
never chooses. ``close()`` stops the background worker on every exit path.
"""

from __future__ import annotations

import math
import threading
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rt_helpers import paper_config, perfect_paper_config, run
from test_disturbance import _reference

from acrobot_hil.config import AcrobotConfig
from acrobot_hil.control import registry
from acrobot_hil.control.mpc import MpcController, MpcStats
from acrobot_hil.dynamics import JointState
from acrobot_hil.runtime.service import EXIT_EXCEPTION, EXIT_OK
from acrobot_hil.sim import is_upright
from acrobot_hil.sim.paper import FIG4_FORCE

LIMIT = 150.0  # N·m: the bound under which the linear laws lose the Fig. 4 push


def _mpc_config(perfect: bool = False, **sections: Any) -> AcrobotConfig:
    sections.setdefault("limits", {})["torque"] = LIMIT
    ctl = sections.setdefault("controller", {})
    ctl["kind"] = "mpc"
    return (perfect_paper_config if perfect else paper_config)(**sections)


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
    cfg = _fig4(_mpc_config(perfect=True, runtime={"duration": duration, "log_frames": False}))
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
    # The law's own output (before the host's torque guard clamps it): the MPC must respect its bound itself.
    raw = np.array([m["tau_raw"] for _, m in logs["/acrobot/command"]])
    assert np.isfinite(raw).all() and float(np.abs(raw).max()) <= LIMIT
    assert out.result is not None and out.result.clamped_cycles == 0  # the guard never had to step in
    assert any(k == "mpc solves" and "(inline)" in v and " 0 failed" in v for k, v in out.summary)


class _Gated(MpcController):
    """The real MPC, recording which thread runs each solve and what the loop did meanwhile.

    Each of its first ``GATED`` solves waits until the loop has called the controller at a control time
    one re-plan step past the solve's start, so a re-plan instant falls due while the solve is in flight.
    Off the loop thread that always happens (the loop keeps cycling); a loop that waited for the solve
    never gets there. Control time counts cycles, not seconds, so a busy host cannot decide the outcome;
    the wait ends early (and the test fails) on a timeout or when the controller is closed first.
    """

    GATED = 2
    GATE_TIMEOUT_S = 30.0
    last: _Gated | None = None

    def __init__(self, cfg: AcrobotConfig) -> None:
        super().__init__(cfg)
        self.calls = 0
        self.t_call = self.t_done = -math.inf
        self.closing = False
        self.loop_threads: set[int] = set()
        self.solve_threads: list[threading.Thread] = []
        self.gates: list[tuple[int, bool]] = []  # per gated solve: loop calls meanwhile, released by the loop
        self._progress = threading.Condition()
        _Gated.last = self  # (on the base: the wall-clock test uses a subclass)

    def torque(self, state: JointState, t: float) -> float:
        self.loop_threads.add(threading.get_ident())
        self.t_call = t  # the control time of a solve submitted in this call
        u = super().torque(state, t)
        # Only after this call's own re-plan bookkeeping: the call that opens a gate also counts its skip.
        with self._progress:
            self.calls += 1
            self.t_done = t
            self._progress.notify_all()
        return u

    def close(self) -> None:
        with self._progress:
            self.closing = True
            self._progress.notify_all()
        super().close()

    def _solve(self, x0: Any, d: tuple[float, float], warm: Any) -> Any:
        self.solve_threads.append(threading.current_thread())
        on_loop = threading.get_ident() in self.loop_threads  # inline: waiting here would deadlock the loop
        if len(self.gates) < self.GATED and not on_loop:
            with self._progress:
                calls0, t_open = self.calls, self.t_call + self.settings.step
                released = (
                    self._progress.wait_for(lambda: self.t_done >= t_open or self.closing, self.GATE_TIMEOUT_S)
                    and self.t_done >= t_open
                )
                self.gates.append((self.calls - calls0, released))
        return super()._solve(x0, d, warm)


class _Recording(_Gated):
    """Records the threads only: nothing is gated."""

    GATED = 0


# The plant starts at rest, upright, with no disturbance: there the plan is all zeros and stays so, so a
# busy host's stalls (the loop behind, the plant running on) cannot make it fall, spin or trip an envelope
# or the torque-tracking check. (Started off upright, one CI run swung θ_a past the 170° envelope; another's
# re-plans far outside the basin reported failed solves.) The solver still runs every re-plan, which is all
# these tests are about: where it runs, and that the loop never waits for it.
AT_REST = {"initial": {"theta_p": 0.0, "theta_a": 0.0}}


def test_wall_clock_run_solves_in_background_without_stalling_the_loop(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The service's wall-clock run: auto means background, every solve on the worker, the worker closed.

    Nothing here depends on the bus keeping time. Whether the loop waits for a solve is the lockstep test
    below: on a wall clock, how many cycles bring fresh feedback is up to the host (beside a CPU hog one
    run got none in 375 cycles, every TPDO a cycle late), so no count of solves or cycles is asserted here.
    """
    monkeypatch.setitem(registry.CONTROLLERS, "mpc", _Recording)
    monkeypatch.setattr(_Gated, "last", None)
    cfg = _mpc_config(
        # Generous watchdogs and feedback checks: this shared 2-core machine stalls at times (tens of ms,
        # once over 3 s: the drive's heartbeat consumer tripped), and keeping time is not what is tested.
        bus={
            "cycle_rate": 250.0,
            "sync_timeout_cycles": 2000,
            "rpdo_timeout_cycles": 2000,
            "heartbeat_consumer_ms": 65535,
        },
        limits={"theta_p_max": 100.0, "theta_a_max": 100.0, "com_angle_max": 100.0, "joint_velocity": 1000.0},
        emulator={"clock": "wall"},
        runtime={
            "duration": 1.5,
            "tpdo_wait": 0.9,
            "tpdo_timeout_cycles": 1000,
            "max_consecutive_misses": 65535,
            "max_angle_step": 1.0,
            "log_frames": False,
        },
        sim=AT_REST,
    )
    assert cfg.controller.mpc.solve == "auto"
    before = _mpc_threads()
    out, _ = run(cfg, tmp_path / "run.mcap")
    assert out.exit_code == EXIT_OK, out.message
    assert out.result is not None and out.result.stop_reason == "end"
    ctl = _Gated.last
    assert isinstance(ctl, _Recording)
    stats = out.controller_stats
    assert isinstance(stats, MpcStats)
    assert stats.background  # wall clock: auto means background
    # Every solve ran on the one worker thread, never on a thread that ran the control loop.
    assert {th.ident for th in ctl.solve_threads}.isdisjoint(ctl.loop_threads)
    assert all(th.name.startswith("mpc") for th in ctl.solve_threads) and len(set(ctl.solve_threads)) <= 1
    assert stats.solves <= len(ctl.solve_threads)
    assert not (_mpc_threads() - before)  # the service closed the controller: its worker is gone
    assert any(k == "mpc solves" and "(background)" in v for k, v in out.summary)


def test_background_solves_never_hold_the_loop(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Each gated solve stays in flight until the loop has run a re-plan step on: the loop never waits.

    Lockstep (every cycle brings its feedback, however busy the host) with the background solve forced,
    so the count of control calls and re-plan instants is the cycles', not the scheduler's.
    """
    monkeypatch.setitem(registry.CONTROLLERS, "mpc", _Gated)
    monkeypatch.setattr(_Gated, "last", None)
    cfg = _mpc_config(
        runtime={"duration": 0.5, "log_frames": False}, controller={"mpc": {"solve": "background"}}, sim=AT_REST
    )
    before = _mpc_threads()
    out, _ = run(cfg, tmp_path / "run.mcap")
    assert out.exit_code == EXIT_OK, out.message
    assert out.result is not None and out.result.stop_reason == "end"
    ctl = _Gated.last
    assert ctl is not None
    stats = out.controller_stats
    assert isinstance(stats, MpcStats) and stats.background
    # Every solve ran on the one worker thread, never on the thread that runs the control loop.
    assert ctl.loop_threads and ctl.solve_threads
    assert {th.ident for th in ctl.solve_threads}.isdisjoint(ctl.loop_threads)
    assert len(set(ctl.solve_threads)) == 1 and ctl.solve_threads[0].name.startswith("mpc")
    # The loop kept calling the controller, a re-plan step on, while each gated solve was in flight
    # (a loop that waits for its solve makes no calls meanwhile: the gate times out) ...
    assert len(ctl.gates) == _Gated.GATED and all(n >= 1 and ok for n, ok in ctl.gates), ctl.gates
    # ... and the re-plan instants that came meanwhile were skipped, not waited for.
    assert stats.skipped >= _Gated.GATED
    # Solves finished and were adopted (the last one may still have been running when the loop ended).
    assert stats.solves >= _Gated.GATED and stats.solves in (len(ctl.solve_threads), len(ctl.solve_threads) - 1)
    assert not (_mpc_threads() - before)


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
