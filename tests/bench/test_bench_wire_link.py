"""The benchmark's loopback link with wire time (bench/loopback_bus.py's ``WiredLoopbackBus``,
acrobot_hil/bus/wirelink.py): a frame reaches the peer no earlier than the end of its EOF, a burst
queues (the k-th frame no earlier than the sum of the wire times before it) in arbitration order.

Only lower bounds on arrival times are asserted: a loaded host can make a frame later, never earlier.
A low bit rate makes the wire times milliseconds long, far above a socket's own delivery time, so a
link without the wire delay fails these tests on any host."""

from __future__ import annotations

import socket
import time
from collections.abc import Iterator

import can
import pytest
from bench_support import load

from acrobot_hil.bus.wire import IFS_BITS, message_bits
from acrobot_hil.bus.wirelink import WireLink

loopback_bus = load("loopback_bus")

RATE = 50_000.0  # bit/s: a 8-byte frame is about 2.5 ms on the wire


def eof_ns(msg: can.Message, rate: float = RATE) -> int:
    """Start of the frame to the end of its EOF (interframe space not included), ns."""
    return round((message_bits(msg) - IFS_BITS) * 1e9 / rate)


def busy_ns(msg: can.Message, rate: float = RATE) -> int:
    """How long the frame holds the bus, its interframe space included, ns."""
    return round(message_bits(msg) * 1e9 / rate)


@pytest.fixture
def pair() -> Iterator[tuple[can.BusABC, can.BusABC]]:
    sa, sb = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
    a = loopback_bus.WiredLoopbackBus("a", sa, bitrate=RATE)
    b = loopback_bus.WiredLoopbackBus("b", sb, bitrate=RATE)
    try:
        yield a, b
    finally:
        a.shutdown()
        b.shutdown()


def frame(cob: int, n: int = 8) -> can.Message:
    return can.Message(arbitration_id=cob, data=bytes(range(0x10, 0x10 + n)), is_extended_id=False)


def test_a_frame_arrives_no_earlier_than_its_wire_time(pair: tuple[can.BusABC, can.BusABC]) -> None:
    a, b = pair
    msg = frame(0x181)
    t0 = time.monotonic_ns()
    a.send(msg)
    got = b.recv(timeout=5.0)
    t1 = time.monotonic_ns()
    assert got is not None
    assert (got.arbitration_id, bytes(got.data)) == (0x181, bytes(msg.data))
    assert t1 - t0 >= eof_ns(msg)


def test_a_burst_queues_in_arbitration_order(pair: tuple[can.BusABC, can.BusABC]) -> None:
    a, b = pair
    burst = [frame(0x381, 6), frame(0x281, 5), frame(0x182, 8), frame(0x181, 8)]  # highest id first
    t0 = time.monotonic_ns()
    a.send_many(burst)  # type: ignore[attr-defined]
    wire_order = sorted(burst, key=lambda m: m.arbitration_id)
    on_wire = 0
    for k, want in enumerate(wire_order):
        got = b.recv(timeout=5.0)
        t = time.monotonic_ns()
        assert got is not None, k
        assert got.arbitration_id == want.arbitration_id, k  # the lowest id wins the bus first
        # The k-th frame: every frame before it on the wire with its interframe space, then its own EOF.
        assert t - t0 >= on_wire + eof_ns(want), k
        on_wire += busy_ns(want)


def test_frames_sent_one_by_one_queue_behind_each_other(pair: tuple[can.BusABC, can.BusABC]) -> None:
    a, b = pair
    first, second = frame(0x200), frame(0x100)  # a lower id sent later does not overtake the frame on the wire
    t0 = time.monotonic_ns()
    a.send(first)
    a.send(second)
    got1, got2 = b.recv(timeout=5.0), b.recv(timeout=5.0)
    t = time.monotonic_ns()
    assert got1 is not None and got2 is not None
    assert (got1.arbitration_id, got2.arbitration_id) == (0x200, 0x100)
    assert t - t0 >= busy_ns(first) + eof_ns(second)


def test_a_timeout_before_the_frame_ends_returns_nothing_and_keeps_it(pair: tuple[can.BusABC, can.BusABC]) -> None:
    a, b = pair
    msg = frame(0x181)
    t0 = time.monotonic_ns()
    a.send(msg)
    assert b.recv(timeout=0.0) is None  # still on the wire (2.5 ms), whatever the host's load
    got = b.recv(timeout=5.0)
    assert got is not None and got.arbitration_id == 0x181
    assert time.monotonic_ns() - t0 >= eof_ns(msg)


def test_wirelink_schedule_exact() -> None:
    """The model itself, on explicit times: 1 Mbit/s, so bits are µs."""
    link = WireLink(1_000_000)
    sync = can.Message(arbitration_id=0x80, data=b"", is_extended_id=False)
    tpdo = frame(0x181)
    [(m, d)] = link.schedule([sync], now_ns=1_000_000)
    assert m is sync and d == 1_000_000 + eof_ns(sync, 1e6)
    # The peer's reply, heard ending at t: this end's next frame waits for the interframe space after it.
    link.heard(5_000_000)
    [(_, d2)] = link.schedule([tpdo], now_ns=4_000_000)
    assert d2 == 5_000_000 + IFS_BITS * 1000 + eof_ns(tpdo, 1e6)
    # Queued after the bus is free: starts at once.
    [(_, d3)] = link.schedule([tpdo], now_ns=9_000_000)
    assert d3 == 9_000_000 + eof_ns(tpdo, 1e6)


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf")])
def test_wirelink_refuses_a_bad_bitrate(bad: float) -> None:
    with pytest.raises(ValueError, match="bitrate"):
        WireLink(bad)


def test_bench_loop_reports_the_process_wire_run() -> None:
    """bench_loop's ``wire`` keys and run_all row for the emulator-process run on the wired link."""
    bench_loop = load("bench_loop")
    cfg = bench_loop.bench_config(1000.0, 1.0, False)
    ours = {"latency_p99_us": 500.0}
    base = {"latency_p99_us": 700.0}
    proc = {"latency_p50_us": 380.0, "latency_p99_us": 420.0, "host_p99_us": 60.0, "misses": 2.0}
    w = bench_loop.wire_bound(cfg, ours, base, None, proc)
    assert w["ours_proc_wire_latency_p99_us"] == 420.0
    assert w["ours_proc_wire_latency_p99_over_bound_us"] == pytest.approx(420.0 - w["sync_to_rpdo_bound_us"])
    assert w["ours_proc_wire_latency_p99_over_rpdo_bound_us"] == pytest.approx(420.0 - w["rpdo_at_drive_bound_us"])
    assert "ours_wire_latency_p99_us" not in w  # no in-process run given
    full = {f"{kind}_{stat}_us": 1.0 for kind in ("latency", "jitter", "host") for stat in ("p50", "p99", "max")}
    full["misses"] = 0.0
    result = {"rates": {"1000": {"ours": full, "baseline": full, "wire": w}}}
    rows = [r for r in bench_loop.table_rows(result) if "loopback link with wire time" in r["metric"]]
    assert len(rows) == 1 and rows[0]["value"] == 420.0
