"""What only the writer-process backend has: the shared ring, the child process and its reaction to a dead parent."""

from __future__ import annotations

import math
import os
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from acrobot_hil.recorder import Recorder, RunMetadata, topics
from acrobot_hil.recorder.reader import read_log, scan


def _exited(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] in ("Z", "X")  # a zombie has finished its work
    except FileNotFoundError:
        return True


def _wait_exited(pid: int, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if _exited(pid):
            return True
        time.sleep(0.05)
    return False


@pytest.mark.parametrize("recorder_backend", ["process"], indirect=True)
def test_ring_wraps_many_times_and_keeps_every_kind_of_message(tmp_path: Path) -> None:
    path = tmp_path / "wrap.mcap"
    sent: list[tuple[str, dict[str, object]]] = []
    # queue_size=64 gives the smallest ring (64 KiB): ~3 MB of records wrap it dozens of times.
    with Recorder.open(path, RunMetadata.collect(command="test"), None, queue_size=64) as rec:
        for i in range(20000):
            t = i * 1e-3
            k = i % 5
            if k == 0:  # fixed numeric layout
                msg: dict[str, object] = {"theta_p": float(i), "theta_a": -1.5, "omega_p": 2.0, "omega_a": 0.25}
                topic = topics.STATE
            elif k == 1:  # strings: pickled
                msg = {"kind": "exception", "reason": "x" * (i % 300), "cycle": i}
                topic = topics.SAFETY_EVENTS
            elif k == 2:  # a numpy scalar and a bool in a fixed layout
                msg = {"cycle": i, "wakeup_jitter": np.float64(1e-5), "sync_to_rpdo": 0.0, "deadline_miss": i % 2 == 0}
                topic = topics.LOOP_TIMING
            elif k == 3:  # None in a nullable number of a fixed layout
                msg = {"theta_s": 0.5, "r_s": 1.0, "omega_s": 0.0, "r_dot": 0.0, "T_s": None, "R_s": float(i)}
                topic = topics.COM
            else:  # an extra field leaves the fixed layout: pickled, still written as given
                msg = {"tau_a": 1.0, "tau_raw": float(i), "note": "extra"}
                topic = topics.COMMAND
            deadline = time.monotonic() + 10.0
            while rec.pending >= 48 and time.monotonic() < deadline:
                time.sleep(0.001)  # a generator may wait; a real-time loop would drop instead
            rec.log(topic, t, msg)
            sent.append((topic, msg))
    stats = rec.stats
    assert stats.dropped == 0 and stats.encode_errors == 0 and stats.written == 20000
    got = [(tp, m) for tp, _, m in read_log(path) if tp != topics.RECORDER_STATS]
    want = [(tp, {k: float(v) if isinstance(v, np.floating) else v for k, v in m.items()}) for tp, m in sent]
    assert got == want


@pytest.mark.parametrize("recorder_backend", ["process"], indirect=True)
def test_unserialisable_message_is_counted_not_raised(tmp_path: Path) -> None:
    path = tmp_path / "bad.mcap"
    with Recorder.open(path, RunMetadata.collect(command="test"), None) as rec:
        rec.log(topics.SAFETY_EVENTS, 0.0, {"kind": "exception", "reason": lambda: 0, "cycle": 1})
        rec.log(topics.STATE, 0.001, {"theta_p": math.inf, "theta_a": 0.0, "omega_p": 0.0, "omega_a": 0.0})
    stats = rec.stats
    assert stats.encode_errors == 1 and stats.written == 1
    states = [m for tp, _, m in read_log(path) if tp == topics.STATE]
    assert states == [{"theta_p": None, "theta_a": 0.0, "omega_p": 0.0, "omega_a": 0.0}]


@pytest.mark.parametrize("recorder_backend", ["process"], indirect=True)
def test_writer_ignores_sigint_and_exits_after_close(tmp_path: Path) -> None:
    path = tmp_path / "int.mcap"
    rec = Recorder.open(path, RunMetadata.collect(command="test"), None)
    pid = rec.writer_pid  # type: ignore[attr-defined]
    os.kill(pid, signal.SIGINT)  # Ctrl-C is the control process's to handle, not the writer's
    rec.log(topics.COMMAND, 0.0, {"tau_a": 1.0, "tau_raw": 2.0})
    stats = rec.close()
    assert stats.error is None and stats.written == 1
    assert _wait_exited(pid, 10.0)
    assert scan(path).complete


_CHILD = r"""
import sys, time
from pathlib import Path
from acrobot_hil.recorder import Recorder, RunMetadata, topics
meta = RunMetadata.collect(command="crash-test")
rec = Recorder.open(Path(sys.argv[1]), meta, None, backend="process", flush_interval=5.0)
print(meta.start_ns, rec.writer_pid, flush=True)
t0 = time.monotonic()
i = 0
while i < 60000:
    i += 1
    deadline = t0 + i * 1e-3
    delay = deadline - time.monotonic()
    if delay > 0:
        time.sleep(delay)
    t = time.monotonic() - t0
    rec.log(topics.STATE, t, {"theta_p": t, "theta_a": 0.0, "omega_p": float(i), "omega_a": 0.0})
"""


@pytest.mark.parametrize("recorder_backend", ["process"], indirect=True)
def test_writer_saves_the_ring_when_the_control_process_is_killed(tmp_path: Path) -> None:
    # flush_interval=5 s: what survives beyond the last periodic flush is the writer's own doing.
    path = tmp_path / "killed.mcap"
    proc = subprocess.Popen([sys.executable, "-c", _CHILD, str(path)], stdout=subprocess.PIPE, text=True)
    try:
        ready, _, _ = select.select([proc.stdout], [], [], 30.0)
        assert ready, "child did not start within 30 s"
        assert proc.stdout is not None
        start_ns, writer_pid = (int(x) for x in proc.stdout.readline().split())
        time.sleep(2.0)
        kill_ns = time.time_ns()
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
    assert _wait_exited(writer_pid, 20.0), "writer process outlived its parent"
    info_out: list = []
    states = [m for _, _, m in read_log(path, topics=[topics.STATE], info_out=info_out)]
    assert info_out[0].truncated and not info_out[0].complete  # a killed run must not look like a clean one
    assert [m["omega_p"] for m in states] == [float(i) for i in range(1, len(states) + 1)]
    last_ns = start_ns + round(states[-1]["theta_p"] * 1e9)
    assert 0 <= kill_ns - last_ns < 1.0e9, f"lost {(kill_ns - last_ns) / 1e9:.2f} s although flush_interval is 5 s"
