"""Pacers without SocketCAN: the wall grid and its lost slots, lockstep, and the kernel-SYNC pacer fed by
python-can's periodic sender on a virtual bus (the same ``send_periodic`` API that is CAN_BCM on socketcan;
on the virtual bus a thread times it). The real CAN_BCM path is covered in tests/vcan."""

from __future__ import annotations

import itertools
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import can
import numpy as np
import pytest
from rt_helpers import paper_config, run

from acrobot_hil.bus import CanTransport, Transport, TransportError, open_transport
from acrobot_hil.cia.sync import SyncCounter
from acrobot_hil.config import AcrobotConfig
from acrobot_hil.control import make_controller
from acrobot_hil.runtime import loop as loop_module
from acrobot_hil.runtime.kernel_sync import KernelSyncPacer, kernel_sync_support, sync_frames
from acrobot_hil.runtime.layout import BusLayout
from acrobot_hil.runtime.loop import CyclicLoop
from acrobot_hil.runtime.pacer import LockstepPacer, Slot, WallPacer
from acrobot_hil.runtime.service import EXIT_EXCEPTION, EXIT_OK
from acrobot_hil.runtime.signals import StopRequest

SYNC = 0x080
PERIOD_NS = 1_000_000


class Hooks:
    """Records the order in which a pacer calls the loop's hooks."""

    def __init__(self) -> None:
        self.calls: list[str] = []
        self.stale_ids: list[int] = []

    def begin(self, slot: Slot) -> None:
        self.calls.append(f"begin k={slot.k} lost={slot.lost}")

    def drain(self, now_s: float) -> None:
        self.calls.append("drain")

    def stale(self, msg: can.Message, now_s: float) -> None:
        self.stale_ids.append(msg.arbitration_id)


class StepClock:
    """A clock the test moves: each sleep lands ``late_ns[i]`` after its deadline."""

    def __init__(self, late_ns: Sequence[int]) -> None:
        self.t, self.late, self.i = 10_000_000, list(late_ns), 0

    def now_ns(self) -> int:
        return self.t

    def sleep_until(self, deadline_ns: int, spin_ns: int) -> None:
        self.t = max(self.t, deadline_ns + self.late[self.i])
        self.i += 1


class Sent(Transport):
    """A transport that records what is sent and replays scripted frames on receive."""

    def __init__(self, frames: Sequence[can.Message] = ()) -> None:
        super().__init__()
        self.sent: list[can.Message] = []
        self.frames = list(frames)

    def _send(self, msg: can.Message) -> None:
        self.sent.append(msg)

    def _recv(self, timeout: float) -> can.Message | None:
        return self.frames.pop(0) if self.frames else None

    def _close(self) -> None:
        pass


def test_wall_pacer_skips_lost_slots_on_the_grid_and_sends_sync_after_the_drain() -> None:
    # Slot 0 on time, slot 1 woken 3.4 periods late (slots 1..3 lost, resumes at 4), slot 5 on time.
    clock, tp, hooks = StepClock([100_000, 3_400_000, 50_000]), Sent(), Hooks()
    pacer = WallPacer(tp, SyncCounter(3), clock, PERIOD_NS, 0)
    t0 = pacer.start()
    got = []
    for _ in range(3):
        s = pacer.next_slot(hooks)
        got.append((s.k, s.deadline_ns - t0, s.jitter_ns, s.lost, s.lost_lateness_ns))
    assert got == [
        (0, 0, 100_000, 0, 0),
        (4, 4 * PERIOD_NS, 400_000, 3, 3_400_000),
        (5, 5 * PERIOD_NS, 50_000, 0, 0),
    ]
    assert hooks.calls == ["begin k=0 lost=0", "drain", "begin k=4 lost=3", "drain", "begin k=5 lost=0", "drain"]
    assert [bytes(m.data) for m in tp.sent] == [b"\x01", b"\x02", b"\x03"]  # one SYNC per slot, counter 1..3


def test_lockstep_pacer_never_sleeps_or_loses_slots() -> None:
    clock, tp, hooks = StepClock([]), Sent(), Hooks()  # any sleep would raise IndexError
    pacer = LockstepPacer(tp, SyncCounter(0), clock, PERIOD_NS)
    pacer.start()
    ks = [pacer.next_slot(hooks).k for _ in range(4)]
    assert ks == [0, 1, 2, 3] and all(c.startswith("begin") or c == "drain" for c in hooks.calls)
    assert all(m.arbitration_id == SYNC and m.dlc == 0 for m in tp.sent) and len(tp.sent) == 4


def test_sync_frames_cycle_the_counter_as_one_task() -> None:
    assert [bytes(m.data) for m in sync_frames(0)] == [b""]
    assert [m.data[0] for m in sync_frames(4)] == [1, 2, 3, 4]


def _sync_at(t: float, counter: int | None = None) -> can.Message:
    data = b"" if counter is None else bytes([counter])
    return can.Message(arbitration_id=SYNC, is_extended_id=False, data=data, timestamp=t)


def test_kernel_pacer_counts_a_sync_read_too_late_as_lost_and_routes_its_frames_as_stale() -> None:
    now = time.time()
    tpdo = can.Message(arbitration_id=0x182, is_extended_id=False, data=bytes(8), timestamp=now - 0.003)
    tp, hooks = Sent([_sync_at(now - 0.0035), tpdo, _sync_at(now - 0.0001)]), Hooks()
    pacer = KernelSyncPacer(tp, lambda frames, period: _NoTask(), 0, _Mono(), PERIOD_NS, 0.5)
    pacer.start()
    s = pacer.next_slot(hooks)
    assert s.lost == 1 and s.lost_lateness_ns > PERIOD_NS
    assert hooks.stale_ids == [0x182] and hooks.calls == [f"begin k={s.k} lost=1"]
    assert s.k == 3 or s.k == 4  # 3.4 periods after the first SYNC on the grid
    assert 0 <= s.sync_ns - s.deadline_ns < PERIOD_NS


def test_kernel_pacer_without_sync_fails_with_one_line() -> None:
    pacer = KernelSyncPacer(Sent(), lambda frames, period: _NoTask(), 0, _Mono(), PERIOD_NS, 0.05)
    pacer.start()
    with pytest.raises(TransportError, match=r"no SYNC frame on the bus for 0\.05 s"):
        pacer.next_slot(Hooks())


class _NoTask:
    stopped = 0

    def stop(self) -> None:
        self.stopped += 1


class _Mono:
    def now_ns(self) -> int:
        return time.monotonic_ns()

    def sleep_until(self, deadline_ns: int, spin_ns: int) -> None:
        raise AssertionError("the kernel pacer never sleeps")


def test_kernel_pacer_follows_a_periodic_sender_and_close_stops_it() -> None:
    loop_bus = open_transport("virtual", "kernel-pacer-unit")
    sender = can.Bus(interface="virtual", channel="kernel-pacer-unit")
    watch = can.Bus(interface="virtual", channel="kernel-pacer-unit")
    try:
        tasks: list[Any] = []

        def start(frames: Sequence[can.Message], period: float) -> Any:
            tasks.append(sender.send_periodic(list(frames), period, store_task=False))
            return tasks[-1]

        pacer = KernelSyncPacer(loop_bus, start, 3, _Mono(), 5 * PERIOD_NS, 2.0)
        pacer.start()
        hooks = Hooks()
        slots = [(s.k, s.sync_ns) for s in (pacer.next_slot(hooks) for _ in range(6))]
        ks = [k for k, _ in slots]
        assert ks == sorted(set(ks)) and all(t2 > t1 for (_, t1), (_, t2) in itertools.pairwise(slots))
        counters = []
        while (m := watch.recv(0.0)) is not None:
            counters.append(m.data[0])
        assert counters[:3] == [1, 2, 3]  # the task cycles the counter frames in turn
        pacer.close()
        pacer.close()  # idempotent
        time.sleep(0.1)  # a thread-timed task may send one more after stop()
        while watch.recv(0.0) is not None:
            pass
        assert watch.recv(0.3) is None, "SYNC still on the bus after close()"
    finally:
        for t in tasks:
            t.stop()
        sender.shutdown()
        watch.shutdown()
        loop_bus.close()


def _loop(cfg: AcrobotConfig, transport: Transport, lockstep: bool) -> CyclicLoop:
    layout = BusLayout.from_config(cfg.bus)
    return CyclicLoop(cfg, layout, transport, make_controller("none", cfg), lockstep=lockstep, stop=StopRequest())


@pytest.mark.parametrize(
    ("source", "lockstep", "kind"),
    [("auto", False, "WallPacer"), ("user", False, "WallPacer"), ("kernel", True, "LockstepPacer")],
)
def test_pacer_choice_on_a_bus_without_bcm(source: str, lockstep: bool, kind: str) -> None:
    cfg = AcrobotConfig.model_validate({"bus": {"sync_source": source}})
    tp = open_transport("virtual", "pacer-choice")
    try:
        assert type(_loop(cfg, tp, lockstep).make_pacer()).__name__ == kind
    finally:
        tp.close()


def test_kernel_sync_on_a_bus_without_bcm_is_a_one_line_error() -> None:
    cfg = AcrobotConfig.model_validate({"bus": {"sync_source": "kernel"}})
    tp = open_transport("virtual", "pacer-choice")
    try:
        assert kernel_sync_support(tp) is None
        with pytest.raises(TransportError, match="sync_source kernel: interface 'virtual' has no kernel-timed"):
            _loop(cfg, tp, False).make_pacer()
    finally:
        tp.close()


# --- the whole service, its SYNC from a periodic sender ----------------------------------------------------


class SpiedTask:
    """python-can's periodic task, with a record of whether the loop stopped it."""

    def __init__(self, task: Any) -> None:
        self.task, self.stopped_by_loop = task, False

    def stop(self) -> None:
        self.stopped_by_loop = True
        self.task.stop()


@pytest.fixture
def periodic_sync(monkeypatch: pytest.MonkeyPatch) -> Iterator[list[SpiedTask]]:
    """Make the virtual bus look kernel-capable: SYNC from python-can's periodic sender on a second bus."""
    tasks: list[SpiedTask] = []
    buses: list[can.BusABC] = []

    def support(transport: Transport) -> Any:
        assert isinstance(transport, CanTransport)
        sender = can.Bus(interface="virtual", channel=getattr(transport.bus, "channel_id"))  # noqa: B009
        buses.append(sender)

        def start(frames: Sequence[can.Message], period: float) -> SpiedTask:
            tasks.append(SpiedTask(sender.send_periodic(list(frames), period, store_task=False)))
            return tasks[-1]

        return start

    monkeypatch.setattr(loop_module, "kernel_sync_support", support)
    yield tasks
    for spied in tasks:
        spied.task.stop()
    for bus in buses:
        bus.shutdown()


def _wall_cfg(**runtime: Any) -> AcrobotConfig:
    # Wall clock at 200 Hz with generous watchdogs (this shared machine stalls at times); the runs are dry
    # (zero torque, the envelope never stops them): the plant falls, which is not what these tests are about.
    return paper_config(
        bus={
            "cycle_rate": 200.0,
            "sync_source": "kernel",
            "sync_counter_overflow": 5,
            "wire_time": False,  # the plain virtual bus, where a second python-can bus can join the channel
            "heartbeat_consumer_ms": 5000,
            "sync_timeout_cycles": 1000,
            "rpdo_timeout_cycles": 1000,
        },
        emulator={"clock": "wall"},
        runtime={
            "pacing": "wall",
            "duration": 0.5,
            "max_consecutive_misses": 100_000,
            "tpdo_timeout_cycles": 100_000,
            "tpdo_wait": 0.9,
            "log_frames": True,
            **runtime,
        },
        controller={"kind": "none"},
    )


def test_a_run_on_periodic_sync_uses_it_logs_it_and_stops_it(periodic_sync: list[SpiedTask], tmp_path: Path) -> None:
    out, logs = run(_wall_cfg(), tmp_path / "run.mcap", dry_run=True)
    assert out.exit_code == EXIT_OK, out.message
    assert out.result is not None and out.result.stop_reason == "end"
    assert len(periodic_sync) == 1 and periodic_sync[0].stopped_by_loop
    syncs = [m for _, m in logs["/can/frames"] if m["arbitration_id"] == SYNC]
    # Every SYNC came from the periodic sender (received, never sent by the loop), counter cycling 1..5.
    assert syncs and all(m["direction"] == "rx" for m in syncs)
    values = [int(m["data"], 16) for m in syncs]
    assert set(values) <= {1, 2, 3, 4, 5} and any(b == a % 5 + 1 for a, b in itertools.pairwise(values))
    assert out.result.cycles >= 0.5 * 200
    # The sampler got the TPDOs behind these SYNCs (in some cycles at least: this host may be loaded).
    assert int(np.isfinite(out.result.stats.host_s()).sum()) > 0


def test_an_exception_in_the_loop_stops_the_periodic_sync(
    periodic_sync: list[SpiedTask], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from acrobot_hil.runtime import policy

    def boom(self: Any, s: Any) -> float:
        raise RuntimeError("policy bug")

    monkeypatch.setattr(policy.CyclePolicy, "_run_phase", boom)
    out, _ = run(_wall_cfg(), tmp_path / "run.mcap", dry_run=True)
    assert out.exit_code == EXIT_EXCEPTION and "policy bug" in (out.message or "")
    assert len(periodic_sync) == 1 and periodic_sync[0].stopped_by_loop


def test_a_stop_request_stops_the_periodic_sync(
    periodic_sync: list[SpiedTask], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from acrobot_hil.runtime import policy

    stop = StopRequest()
    real_step = policy.CyclePolicy.step

    def step(self: Any, s: Any) -> Any:
        if s.cycle == 20:
            stop.request("SIGINT")  # as the signal handler would, mid-run
        return real_step(self, s)

    monkeypatch.setattr(policy.CyclePolicy, "step", step)
    out, _ = run(_wall_cfg(duration=30.0), tmp_path / "run.mcap", stop=stop, dry_run=True)
    assert out.exit_code == EXIT_OK, out.message
    assert out.result is not None and out.result.stop_reason == "signal"
    assert len(periodic_sync) == 1 and periodic_sync[0].stopped_by_loop


def test_kernel_pacer_answers_an_old_sync_when_told_to() -> None:
    now = time.time()
    tp, hooks = Sent([_sync_at(now - 0.0035)]), Hooks()
    pacer = KernelSyncPacer(tp, lambda frames, period: _NoTask(), 0, _Mono(), PERIOD_NS, 0.5, max_age_ns=10**9)
    pacer.start()
    s = pacer.next_slot(hooks)
    assert s.lost == 0 and s.sync_ns <= time.monotonic_ns() - 3 * PERIOD_NS
