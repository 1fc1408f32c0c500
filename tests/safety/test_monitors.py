"""Torque tracking, the foreign-SDO guard and the one list of event kinds, on their own."""

from __future__ import annotations

import math
import struct
import typing

import pytest

from acrobot_hil.cia.sdo import download_expedited, download_initiate_segmented, upload_request
from acrobot_hil.safety import EVENT_KINDS, EVENT_ROLES, TRIP_KINDS, SafetyLog, SdoGuard, TorqueTracking
from acrobot_hil.safety.events import EventKind

PERIOD = 0.001


def _tracking(**kw: float) -> TorqueTracking:
    args: dict[str, typing.Any] = {"tolerance": 10.0, "hold_time": 0.005, "lag_cycles": 2, "max_torque": 500.0}
    args.update(kw)
    return TorqueTracking(**args)


def _drive(mon: TorqueTracking, commanded: list[float], measured: list[float], log: SafetyLog) -> list[bool]:
    """Cycle k: judge measured[k], then record commanded[k] (the loop's order)."""
    out = []
    for k, (cmd, meas) in enumerate(zip(commanded, measured, strict=True)):
        out.append(mon.check(meas, k * PERIOD, k, log))
        mon.commanded(cmd)
    return out


def test_tracking_accepts_the_command_answered_two_cycles_later() -> None:
    log = SafetyLog()
    mon = _tracking()
    commanded = [float(100 * (k % 7) - 300) for k in range(200)]  # steps of 100 N·m every cycle
    measured = [0.0, 0.0, *commanded[:-2]]
    assert all(_drive(mon, commanded, measured, log))
    assert not log.events and not mon.tripped


def test_tracking_trips_on_a_drive_that_delivers_nothing_after_the_hold_time() -> None:
    log = SafetyLog()
    mon = _tracking()
    commanded = [200.0] * 40
    measured = [0.0] * 40  # max_torque_permille 0: the drive clamps everything away
    ok = _drive(mon, commanded, measured, log)
    # Cycle 2 answers the commands of cycles 0 and -1 (200 and the boot's 0: a band that holds 0); the
    # error shows from cycle 3 on and must outlast 5 ms, so cycle 9 is the first past it (6 ms > 5 ms).
    assert ok.index(False) == 9
    assert log.trip is not None and log.trip.kind == "torque_tracking" and log.trip.cycle == 9
    assert "200.0" in log.trip.reason and [e.kind for e in log.events] == ["torque_tracking"]  # one trip signal


def test_tracking_forgives_a_short_excursion() -> None:
    log = SafetyLog()
    mon = _tracking()
    commanded = [100.0] * 60
    measured = [0.0, 0.0] + [100.0] * 58
    for k in range(20, 24):  # 4 cycles of a current-loop lag: shorter than the hold time
        measured[k] = 60.0
    assert all(_drive(mon, commanded, measured, log))
    assert log.trip is None


@pytest.mark.parametrize(
    ("measured", "saturated"),
    [(-3276.8, True), (3276.7, True), (600.0, False), (math.nan, False), (-math.inf, False)],
)
def test_tracking_trips_at_once_on_an_implausible_measurement(measured: float, saturated: bool) -> None:
    log = SafetyLog()
    mon = _tracking(max_torque=500.0)
    mon.commanded(0.0)
    assert not mon.check(measured, 0.0, 3, log, saturated=saturated)
    assert log.trip is not None and log.trip.kind == "torque_tracking" and log.trip.cycle == 3


def test_tracking_sentinel_trips_even_inside_a_large_drive_limit() -> None:
    # With 0x6072 at its maximum the sentinel value is inside the limit: only the raw flag catches it.
    log = SafetyLog()
    mon = _tracking(max_torque=3276.7)
    assert mon.check(-3276.8 + 0.05, 0.0, 0, log)  # (a hair inside the margin: not implausible by size)
    assert not mon.check(-3276.8, 0.001, 1, log, saturated=True)
    assert log.trip is not None and "sentinel" in log.trip.reason


def test_tracking_needs_a_causal_lag() -> None:
    with pytest.raises(ValueError, match="lag_cycles"):
        _tracking(lag_cycles=0)


def _guard() -> SdoGuard:
    return SdoGuard(servers={0x602: 2, 0x603: 3}, guarded={2: frozenset({0x6072, 0x6040}), 3: frozenset()})


def test_sdo_guard_trips_on_a_foreign_write_to_a_configured_object() -> None:
    log = SafetyLog()
    guard = _guard()
    guard.check(0x602, download_expedited(0x6072, 0, struct.pack("<H", 10000)), 40, log)
    assert log.trip is not None and log.trip.kind == "foreign_sdo" and log.trip.cycle == 40
    assert "0x6072:00" in log.trip.reason and "0x00002710" in log.trip.reason
    assert guard.foreign == 1


def test_sdo_guard_sees_segmented_and_block_downloads() -> None:
    for frame in (
        download_initiate_segmented(0x6040, 0, 2),
        bytes([0xC2, 0x40, 0x60, 0x00, 2, 0, 0, 0]),  # block download initiate, size indicated
    ):
        log = SafetyLog()
        _guard().check(0x602, frame, 1, log)
        assert log.trip is not None and log.trip.kind == "foreign_sdo", frame.hex()


def test_sdo_guard_logs_other_writes_and_ignores_reads_and_other_cob_ids() -> None:
    log = SafetyLog()
    guard = _guard()
    guard.check(0x602, upload_request(0x6072, 0), 1, log)  # a read changes nothing
    guard.check(0x582, download_expedited(0x6072, 0, b"\x00\x00"), 1, log)  # not a request COB-ID
    guard.check(0x602, b"\x2b\x72\x60", 1, log)  # malformed (DLC 3)
    assert not log.events
    guard.check(0x603, download_expedited(0x2000, 1, b"\x01"), 2, log)  # unconfigured object
    assert [(e.kind, e.trip) for e in log.events] == [("foreign_sdo", False)]
    assert log.trip is None


def test_one_list_of_event_kinds() -> None:
    assert typing.get_args(EventKind) == EVENT_KINDS
    assert len(set(EVENT_KINDS)) == len(EVENT_KINDS)
    assert set(EVENT_ROLES) == set(EVENT_KINDS)
    # The kinds the issue found missing from the schema, and the ones this layer added.
    for kind in ("encoder_glitch", "tpdo_late", "deadline_miss", "end", "torque_tracking", "foreign_sdo"):
        assert kind in EVENT_KINDS
    assert {"deadline_miss", "torque_tracking", "foreign_sdo", "tpdo_timeout"} <= TRIP_KINDS
    assert not {"torque_clamp", "tpdo_late", "end", "torque_off"} & TRIP_KINDS
