"""The per-cycle policy without a bus: hand-made samples in, (controlword, torque, events) out."""

from __future__ import annotations

import math

import pytest

from acrobot_hil.cia import State
from acrobot_hil.config import AcrobotConfig
from acrobot_hil.control.base import Controller
from acrobot_hil.dynamics import JointState
from acrobot_hil.runtime.layout import BusLayout
from acrobot_hil.runtime.policy import CyclePolicy
from acrobot_hil.runtime.sampler import Sample
from acrobot_hil.runtime.signals import StopRequest
from acrobot_hil.runtime.stop import CW_DISABLE, CW_ENABLE, CW_QUICK_STOP, Phase
from acrobot_hil.safety import SafetyLog

SW_ENABLED, SW_QUICK_STOP, SW_DISABLED = 0x0027, 0x0007, 0x0040  # CiA 402 statusword patterns
UPRIGHT = JointState(0.01, -0.02, 0.0, 0.0)


class Fixed(Controller):
    """A law that returns what the test sets, and records the times it was asked at."""

    def __init__(self, tau: float) -> None:
        self.tau = tau
        self.times: list[float] = []

    def torque(self, state: JointState, t: float) -> float:
        self.times.append(t)
        return self.tau


def _policy(tau: float, duration: float = 1.0, **kw: bool) -> tuple[CyclePolicy, SafetyLog, StopRequest, Fixed]:
    cfg = AcrobotConfig.model_validate({"runtime": {"duration": duration}})
    log, stop, law = SafetyLog(), StopRequest(), Fixed(tau)
    return CyclePolicy(cfg, BusLayout.from_config(cfg.bus), law, log, stop, **kw), log, stop, law


def _sample(cycle: int, *, usable: bool = True, statusword: int | None = SW_ENABLED, torque_actual: int = 0) -> Sample:
    state = {
        SW_ENABLED: State.OPERATION_ENABLED,
        SW_QUICK_STOP: State.QUICK_STOP_ACTIVE,
        SW_DISABLED: State.SWITCH_ON_DISABLED,
    }
    return Sample(
        cycle=cycle,
        state=UPRIGHT,
        fresh=usable,
        usable=usable,
        drive_state=None if statusword is None else state[statusword],
        statusword=statusword,
        torque_actual=torque_actual,
        t_grid=cycle * 1e-3,
    )


def test_run_phase_commands_the_laws_torque_at_the_cycles_time() -> None:
    policy, log, _, law = _policy(12.5)
    d = policy.step(_sample(7))
    assert (d.controlword, d.torque, d.torque_raw) == (CW_ENABLE, 12.5, 12.5)
    assert d.events == () and log.events == []
    assert law.times == [pytest.approx(7e-3)]
    assert policy.phase is Phase.RUN


def test_torque_past_the_limit_is_clamped_and_the_raw_value_kept() -> None:
    policy, _, _, _ = _policy(-900.0)
    d = policy.step(_sample(0))
    assert d.torque == -500.0 and d.torque_raw == -900.0  # limits.torque default 500 N·m
    assert [e.kind for e in d.events] == ["torque_clamp"]
    assert policy.step(_sample(1)).events == ()  # logged on its rising edge only


def test_a_dropped_sample_holds_the_last_torque_without_asking_the_law() -> None:
    policy, _, _, law = _policy(3.0)
    policy.step(_sample(0))
    law.tau = 99.0
    d = policy.step(_sample(1, usable=False))
    assert d.torque == 3.0 and d.controlword == CW_ENABLE
    assert len(law.times) == 1


def test_a_non_finite_torque_trips_and_commands_zero_then_stops() -> None:
    policy, log, _, _ = _policy(math.nan)
    d = policy.step(_sample(0))
    assert d.torque == 0.0
    assert [e.kind for e in d.events] == ["nan_guard", "torque_off"]
    assert log.trip is not None and log.trip.kind == "nan_guard"
    assert policy.stop_reason == "nan_guard" and policy.phase is Phase.TORQUE_OFF


def test_a_drive_that_left_operation_enabled_trips_drive_fault() -> None:
    policy, _, _, law = _policy(5.0)
    d = policy.step(_sample(3, statusword=SW_QUICK_STOP))
    assert [e.kind for e in d.events] == ["drive_fault", "torque_off"]
    assert "quick_stop_active" in d.events[0].reason and "0x0007" in d.events[0].reason
    assert d.torque == 0.0 and law.times == []


def test_a_stop_request_walks_torque_off_quick_stop_disable_done() -> None:
    policy, log, stop, _ = _policy(5.0)
    assert policy.step(_sample(0)).torque == 5.0
    stop.request("SIGINT")
    d = policy.step(_sample(1))
    assert [e.kind for e in d.events] == ["signal", "torque_off"]
    assert (d.controlword, d.torque, policy.stop_reason) == (CW_ENABLE, 0.0, "signal")
    cycle, seen = 2, []
    while policy.phase is not Phase.DONE and cycle < 50:
        sw = (
            SW_ENABLED
            if policy.phase is Phase.TORQUE_OFF
            else SW_QUICK_STOP
            if policy.phase is Phase.QUICK_STOP
            else SW_DISABLED
        )
        d = policy.step(_sample(cycle, statusword=sw))
        seen.append((policy.phase, d.controlword, d.torque, [e.kind for e in d.events]))
        cycle += 1
    assert policy.phase is Phase.DONE
    assert all(tau == 0.0 for _, _, tau, _ in seen)
    cws = [cw for _, cw, _, _ in seen]
    assert CW_QUICK_STOP in cws and cws[-1] == CW_DISABLE
    assert sum(kinds == ["quick_stop"] for *_, kinds in seen) == 1  # entering DISABLE is logged once
    assert [p for p, _ in policy.sequence.history][:3] == [Phase.TORQUE_OFF, Phase.QUICK_STOP, Phase.DISABLE]
    assert log.trip is None


def test_the_run_ends_at_its_duration() -> None:
    policy, _, _, _ = _policy(1.0, duration=0.005)
    for cycle in range(5):
        assert policy.step(_sample(cycle)).events == ()
    d = policy.step(_sample(5))
    assert [e.kind for e in d.events] == ["torque_off"] and policy.stop_reason == "end"


def test_dry_run_never_commands_torque_and_reports_each_violation_once() -> None:
    policy, log, _, law = _policy(7.0, dry_run=True)
    far = Sample(
        cycle=0,
        state=JointState(2.5, 0.0, 0.0, 0.0),
        fresh=True,
        usable=True,
        drive_state=State.OPERATION_ENABLED,
        statusword=SW_ENABLED,
    )
    d = policy.step(far)
    assert d.torque == 0.0 and d.torque_raw == 7.0
    kinds = [e.kind for e in d.events]
    assert kinds and log.trip is None and policy.phase is Phase.RUN
    far.cycle = 1
    assert policy.step(far).events == ()
    assert len(law.times) == 2


def test_torque_tracking_trips_on_a_drive_that_does_not_deliver() -> None:
    # 300 N·m commanded, the drive reports 0: off by more than the 50 N·m tolerance for over 50 ms.
    policy, log, _, _ = _policy(300.0, duration=10.0)
    for cycle in range(200):
        s = _sample(cycle, torque_actual=0)
        d = policy.step(s)
        policy.after_rpdo(s, d.torque)
        if log.trip is not None:
            break
    assert log.trip is not None and log.trip.kind == "torque_tracking", log.events
    assert 50 <= log.trip.cycle <= 60  # the 50 ms hold plus the configured lag, at 1 kHz (54 today)


class Deferring(Fixed):
    """A law with work deferred until the RPDO is out (as the Kalman stage's prediction): records the order."""

    def __init__(self, tau: float) -> None:
        super().__init__(tau)
        self.calls: list[str] = []

    def torque(self, state: JointState, t: float) -> float:
        self.calls.append("torque")
        return super().torque(state, t)

    def after_command(self) -> None:
        self.calls.append("after_command")


def test_the_laws_deferred_work_runs_after_the_rpdo_not_in_step() -> None:
    cfg = AcrobotConfig.model_validate({"runtime": {"duration": 1.0}})
    law = Deferring(1.0)
    policy = CyclePolicy(cfg, BusLayout.from_config(cfg.bus), law, SafetyLog(), StopRequest())
    for k in range(3):
        s = _sample(k)
        d = policy.step(s)
        assert law.calls[-1] == "torque"  # step asked the law and deferred nothing to before the RPDO
        policy.after_rpdo(s, d.torque)
    assert law.calls == ["torque", "after_command"] * 3
