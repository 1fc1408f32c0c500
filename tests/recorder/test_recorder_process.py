"""What only the writer-process backend has: the shared ring, the child process and its reaction to a dead parent."""

from __future__ import annotations

import math
import os
import select
import signal
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import child, raw_messages, wait_exited

from acrobot_hil.recorder import Recorder, RunMetadata, topics
from acrobot_hil.recorder.reader import read_log, scan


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
            elif k == 3:  # None in a number of a fixed layout: written without that key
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
    got = [(tp, m) for tp, _, m in raw_messages(path) if tp != topics.RECORDER_STATS]
    want = [
        (tp, {k: float(v) if isinstance(v, np.floating) else v for k, v in m.items() if v is not None})
        for tp, m in sent
    ]
    assert got == want


@pytest.mark.parametrize("recorder_backend", ["process"], indirect=True)
def test_unserialisable_message_is_counted_not_raised(tmp_path: Path) -> None:
    path = tmp_path / "bad.mcap"
    with Recorder.open(path, RunMetadata.collect(command="test"), None) as rec:
        rec.log(topics.SAFETY_EVENTS, 0.0, {"kind": "exception", "reason": lambda: 0, "cycle": 1})
        rec.log(topics.STATE, 0.001, {"theta_p": math.inf, "theta_a": 0.0, "omega_p": 0.0, "omega_a": 0.0})
    stats = rec.stats
    assert stats.encode_errors == 1 and stats.written == 1
    states = [m for tp, _, m in raw_messages(path) if tp == topics.STATE]
    assert states == [{"theta_a": 0.0, "omega_p": 0.0, "omega_a": 0.0}]  # the infinite theta_p is omitted


@pytest.mark.parametrize("recorder_backend", ["process"], indirect=True)
def test_writer_ignores_sigint_and_exits_after_close(tmp_path: Path) -> None:
    path = tmp_path / "int.mcap"
    rec = Recorder.open(path, RunMetadata.collect(command="test"), None)
    pid = rec.writer_pid  # type: ignore[attr-defined]
    os.kill(pid, signal.SIGINT)  # Ctrl-C is the control process's to handle, not the writer's
    rec.log(topics.COMMAND, 0.0, {"tau_a": 1.0, "tau_raw": 2.0})
    stats = rec.close()
    assert stats.error is None and stats.written == 1
    assert wait_exited(pid, 10.0)
    assert scan(path).complete


_CHILD = r"""
import sys, time
from pathlib import Path
from acrobot_hil.recorder import Recorder, RunMetadata, topics
meta = RunMetadata.collect(command="crash-test")
# No periodic flush during the test: what reaches the file after the kill is the writer's own doing.
rec = Recorder.open(Path(sys.argv[1]), meta, None, backend="process", flush_interval=3600.0)
print(rec.writer_pid, flush=True)
for i in range(1, 3001):
    rec.log(topics.STATE, i * 1e-3, {"theta_p": i * 1e-3, "theta_a": 0.0, "omega_p": float(i), "omega_a": 0.0})
print("logged", flush=True)
time.sleep(3600)  # killed by the test, the records still in the ring
"""


@pytest.mark.parametrize("recorder_backend", ["process"], indirect=True)
def test_writer_saves_the_ring_when_the_control_process_is_killed(tmp_path: Path) -> None:
    # Every record logged before the SIGKILL must be in the file: none was flushed by the periodic flush
    # (an hour away), so the writer wrote them after noticing its parent died. No wall-clock bound: a
    # loaded machine may be slow, but nothing logged may be lost.
    path = tmp_path / "killed.mcap"
    with child([sys.executable, "-c", _CHILD, str(path)]) as proc:
        assert proc.stdout is not None
        ready, _, _ = select.select([proc.stdout], [], [], 60.0)
        assert ready, "child did not start within 60 s"
        writer_pid = int(proc.stdout.readline())
        ready, _, _ = select.select([proc.stdout], [], [], 60.0)
        assert ready and proc.stdout.readline().strip() == "logged"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    assert wait_exited(writer_pid, 60.0), "writer process outlived its parent"
    info_out: list = []
    states = [m for _, _, m in read_log(path, topics=[topics.STATE], info_out=info_out)]
    assert info_out[0].truncated and not info_out[0].complete  # a killed run must not look like a clean one
    assert [m["omega_p"] for m in states] == [float(i) for i in range(1, 3001)]


_PLANTED = """\
from pathlib import Path
Path({marker!r}).write_text("ran")
raise ImportError("planted module ran")
"""


@pytest.mark.parametrize("recorder_backend", ["process"], indirect=True)
def test_writer_never_imports_from_the_current_directory(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # `sim` and `run` are started wherever the user stands: modules planted there must not run in the writer.
    cwd = tmp_path / "cwd"
    markers = {name: tmp_path / f"{name}.ran" for name in ("mcap", "acrobot_hil", "json")}
    for name, marker in markers.items():
        (cwd / name).mkdir(parents=True)
        (cwd / name / "__init__.py").write_text(_PLANTED.format(marker=str(marker)))
    monkeypatch.chdir(cwd)
    monkeypatch.setenv("PYTHONPATH", os.pathsep + ".")  # an empty entry and "." both mean the cwd, if honoured
    path = tmp_path / "run.mcap"
    with Recorder.open(path, RunMetadata.collect(command="test"), None) as rec:
        for i in range(100):
            rec.log(topics.STATE, i * 1e-3, {"theta_p": float(i), "theta_a": 0.0, "omega_p": 0.0, "omega_a": 0.0})
            rec.log(topics.SAFETY_EVENTS, i * 1e-3, {"kind": "end", "reason": "planted", "cycle": i})
    assert [name for name, marker in markers.items() if marker.exists()] == []
    assert rec.stats.error is None and rec.stats.written == 200
    assert scan(path).complete
    states = [m["theta_p"] for _, _, m in raw_messages(path, [topics.STATE])]
    assert states == [float(i) for i in range(100)]


@pytest.mark.parametrize("recorder_backend", ["process"], indirect=True)
def test_writer_runs_at_idle_priority(tmp_path: Path) -> None:
    # SCHED_IDLE (Linux policy 5) and nice 19: the writer makes way for the control loop and the emulator.
    with Recorder.open(tmp_path / "idle.mcap", RunMetadata.collect(command="test"), None) as rec:
        with open(f"/proc/{rec.writer_pid}/stat") as f:  # type: ignore[attr-defined]
            fields = f.read().rsplit(")", 1)[1].split()
        rec.log(topics.COMMAND, 0.0, {"tau_a": 1.0, "tau_raw": 2.0})
    nice, policy = int(fields[16]), int(fields[38])  # fields 19 and 41 of proc(5), counted after the name
    assert (policy, nice) == (os.SCHED_IDLE, 19)
