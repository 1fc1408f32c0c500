"""`--executor` values, and the errors of executors that cannot be had (no cluster is started here)."""

from __future__ import annotations

import socket
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from acrobot_hil import exit_codes
from acrobot_hil.cli.app import app
from acrobot_hil.sweeps.executors import (
    ExecutorError,
    ExecutorSpec,
    balanced_chunk,
    open_executor,
    parse_executor,
    resolve_executor,
)


@pytest.mark.parametrize(
    ("text", "spec"),
    [
        ("process", ExecutorSpec("process")),
        ("dask", ExecutorSpec("dask")),
        ("dask:127.0.0.1:8786", ExecutorSpec("dask", "tcp://127.0.0.1:8786")),
        ("dask:tcp://127.0.0.1:8786", ExecutorSpec("dask", "tcp://127.0.0.1:8786")),
        ("dask:tls://sched.example:9000", ExecutorSpec("dask", "tls://sched.example:9000")),
        ("dask:tcp://[::1]:8786", ExecutorSpec("dask", "tcp://[::1]:8786")),
    ],
)
def test_good_values(text: str, spec: ExecutorSpec) -> None:
    assert parse_executor(text) == spec


@pytest.mark.parametrize(
    "text",
    [
        "",
        "Process",
        "processes",
        "dask:",
        "dask:8786",
        "dask::8786",
        "dask:127.0.0.1:",
        "dask:127.0.0.1:0",
        "dask:127.0.0.1:65536",
        "dask:127.0.0.1:-1",
        "dask:127.0.0.1:87a6",
        "dask:udp://127.0.0.1:8786",
        "dask:inproc://x:1",
        "dask:tcp://:8786",
        "dask:tcp://a/b:8786",
        "dask:tcp://user@h:8786",
        "dask:a b:8786",
        "dask:\n:8786",
        "ray",
    ],
)
def test_bad_values_are_one_line_errors(text: str) -> None:
    with pytest.raises(ExecutorError) as err:
        parse_executor(text)
    message = str(err.value)
    assert message.startswith("--executor: ") and "\n" not in message


def test_workers_must_fit_the_executor() -> None:
    assert resolve_executor("process", 0) == ExecutorSpec("process")
    assert resolve_executor("dask", 3) == ExecutorSpec("dask")
    assert resolve_executor("dask:127.0.0.1:8786", 0).address == "tcp://127.0.0.1:8786"
    for text, workers in (("dask", 0), ("dask:127.0.0.1:8786", 2), ("process", -1)):
        with pytest.raises(ExecutorError, match="--workers"):
            resolve_executor(text, workers)


def test_process_executor_with_no_workers_is_this_process() -> None:
    with open_executor(ExecutorSpec("process"), 0) as pool:
        assert pool is None


def test_balanced_chunk_gives_every_worker_several_tasks_within_the_cap() -> None:
    assert balanced_chunk(3721, 2) == 466  # 8 tasks: 4 per worker
    assert balanced_chunk(3721, 1) == 931
    assert balanced_chunk(100_000, 2) == 1024  # memory cap
    assert balanced_chunk(3, 8) == 1
    with pytest.raises(ValueError):
        balanced_chunk(0, 1)


def test_missing_dask_is_a_one_line_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)  # makes `import distributed` raise ImportError
    with pytest.raises(ExecutorError) as err, open_executor(ExecutorSpec("dask"), 1):
        pytest.fail("the block must not run without dask")
    assert "pip install 'acrobot-hil[dask]'" in str(err.value) and "\n" not in str(err.value)


def _closed_loopback_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])  # closed again on exit: nothing listens there


@pytest.mark.timeout(60)
def test_unreachable_scheduler_is_a_one_line_error() -> None:
    address = f"tcp://127.0.0.1:{_closed_loopback_port()}"
    with pytest.raises(ExecutorError) as err, open_executor(ExecutorSpec("dask", address), 0, connect_timeout=1.0):
        pytest.fail("the block must not run without a scheduler")
    assert str(err.value).startswith(f"dask: cannot use {address}: ") and "\n" not in str(err.value)


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["roa", "--executor", "spark"], "error: --executor: 'spark' is not an executor"),
        (["roa", "--executor", "dask"], "error: --executor dask starts a LocalCluster of --workers processes"),
        (["roa", "--executor", "dask:127.0.0.1:8786", "--workers", "2"], "error: --workers sizes a LocalCluster"),
        (["robust", "--executor", "dask:h:0"], "error: --executor: 'dask:h:0' is not dask:HOST:PORT"),
        (["robust", "--executor", "dask"], "error: --executor dask starts a LocalCluster of --workers processes"),
        (["robust", "--workers", "-1"], "error: --workers must be >= 0, got -1"),
    ],
)
def test_cli_usage_errors_come_before_any_work(tmp_path: Path, args: list[str], expected: str) -> None:
    out = tmp_path / "out"
    res = CliRunner().invoke(app, [*args, "--out", str(out), "--no-progress"])
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert res.exit_code == exit_codes.USAGE, res.output
    assert len(lines) == 1 and lines[0].startswith(expected), lines
    assert not out.exists()  # nothing was started or written
