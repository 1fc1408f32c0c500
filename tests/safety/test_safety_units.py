"""Torque guard, envelope and communication monitors on their own."""

from __future__ import annotations

import math

import pytest

from acrobot_hil.config.models import Limits, PlantParams
from acrobot_hil.dynamics import AcrobotModel, JointState
from acrobot_hil.safety import Envelope, HeartbeatWatch, SafetyLog, TorqueGuard, TpdoWatch

MODEL = AcrobotModel.from_params(PlantParams())


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_nan_guard_zeroes_and_trips(bad: float) -> None:
    log = SafetyLog()
    assert TorqueGuard(limit=10.0).apply(bad, 7, log) == 0.0
    assert log.trip is not None and log.trip.kind == "nan_guard" and log.trip.cycle == 7


def test_clamp_limits_both_signs_and_logs_the_rising_edge_only() -> None:
    log = SafetyLog()
    guard = TorqueGuard(limit=10.0)
    assert guard.apply(25.0, 0, log) == 10.0
    assert guard.apply(-30.0, 1, log) == -10.0
    assert guard.apply(3.0, 2, log) == 3.0
    assert guard.apply(11.0, 3, log) == 10.0
    assert [e.cycle for e in log.events] == [0, 3]
    assert all(e.kind == "torque_clamp" and not e.trip for e in log.events)
    assert guard.clamped_cycles == 3
    assert log.trip is None


@pytest.mark.parametrize(
    ("state", "kind"),
    [
        (JointState(0.0, 0.0, 31.0, 0.0), "velocity_limit"),
        (JointState(0.0, 0.0, 0.0, -31.0), "velocity_limit"),
        (JointState(math.radians(121.0), math.radians(-150.0), 0.0, 0.0), "angle_limit"),
        (JointState(0.0, math.radians(171.0), 0.0, 0.0), "angle_limit"),
        (JointState(math.radians(80.0), math.radians(40.0), 0.0, 0.0), "com_limit"),
        (JointState(math.nan, 0.0, 0.0, 0.0), "nan_guard"),
    ],
)
def test_envelope_trips_with_the_right_kind(state: JointState, kind: str) -> None:
    log = SafetyLog()
    assert not Envelope(Limits(), MODEL).check(state, 5, log)
    assert log.trip is not None and log.trip.kind == kind


def test_envelope_passes_inside_and_dry_run_only_logs() -> None:
    log = SafetyLog()
    env = Envelope(Limits(), MODEL)
    assert env.check(JointState(0.1, -0.6, 1.0, -2.0), 0, log)
    assert not log.events
    assert not env.check(JointState(0.0, 0.0, 40.0, 0.0), 1, log, trip=False)
    assert log.trip is None and log.events[0].kind == "velocity_limit"


def test_tpdo_watch_trips_after_the_configured_consecutive_cycles() -> None:
    log = SafetyLog()
    watch = TpdoWatch({0x182: "drive TPDO1", 0x183: "encoder TPDO1"}, timeout_cycles=3)
    for cycle in range(2):  # the encoder silent for two cycles, then back: no trip
        watch.fresh(0x182)
        assert not watch.end_cycle(cycle, log)
    watch.fresh(0x182)
    watch.fresh(0x183)
    assert watch.end_cycle(2, log)
    for cycle in range(3, 6):
        watch.fresh(0x183)
        watch.end_cycle(cycle, log)
    assert log.trip is not None and log.trip.kind == "tpdo_timeout" and log.trip.cycle == 5
    assert "drive TPDO1 (COB-ID 0x182)" in log.trip.reason
    assert watch.missing == {0x182: 3, 0x183: 2}


def test_heartbeat_watch_detects_silence_and_state_change() -> None:
    log = SafetyLog()
    hb = HeartbeatWatch({2: 0.1, 3: 0.1}, {2: "drive", 3: "encoder"})
    hb.start(0.0)
    hb.beat(2, 0x05, 0.05, 1, log)
    hb.beat(3, 0x05, 0.05, 1, log)
    assert hb.check(0.12, 2, log) and log.trip is None
    hb.beat(2, 0x05, 0.2, 3, log)
    assert not hb.check(0.2, 3, log)
    assert log.trip is not None and "node 3" in log.trip.reason
    log2 = SafetyLog()
    hb.beat(2, 0x00, 0.21, 4, log2)  # a reset shows as a boot-up
    assert log2.trip is not None and "boot-up" in log2.trip.reason
