"""Where a sweep's tasks run: this process, a local process pool, or Dask (a loopback cluster or a scheduler).

Both sweeps take any ``concurrent.futures.Executor``: the ROA sweep submits one task per chunk of
cases, the robustness study one task per controller. :func:`parse_executor` reads the CLI's
``--executor`` value and :func:`open_executor` turns it into an executor that is closed on every
exit path (an error, Ctrl-C, a failed start), so no worker process or cluster outlives the command.

Dask is an optional extra (``pip install acrobot-hil[dask]``): it is imported only when asked for.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterator
from concurrent.futures import Executor, ProcessPoolExecutor
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass
from typing import Any, Literal

EXECUTOR_HELP = (
    "Where the tasks run: process (a process pool of --workers; 0 = this process), dask (a loopback "
    "dask.distributed LocalCluster of --workers processes) or dask:ADDRESS (a running scheduler, e.g. "
    "dask:tcp://127.0.0.1:8786)."
)
LOOPBACK = "127.0.0.1"
CONNECT_TIMEOUT_S = 10.0  # to reach a scheduler, and then for it to have a worker


class ExecutorError(Exception):
    """A bad ``--executor`` value or an executor that cannot start; the message is one line."""


@dataclass(frozen=True)
class ExecutorSpec:
    kind: Literal["process", "dask"] = "process"
    address: str | None = None  # a Dask scheduler ("tcp://host:port"); None = start a LocalCluster


def parse_executor(text: str) -> ExecutorSpec:
    """``process``, ``dask`` or ``dask:[tcp://|tls://]HOST:PORT``; anything else raises ExecutorError."""
    if text == "process":
        return ExecutorSpec("process")
    if text == "dask":
        return ExecutorSpec("dask")
    if not text.startswith("dask:"):
        raise ExecutorError(f"--executor: {text!r} is not an executor; choose process, dask or dask:HOST:PORT")
    rest = text[len("dask:") :]
    scheme = "tcp"
    if "://" in rest:
        scheme, rest = rest.split("://", 1)
        if scheme not in ("tcp", "tls"):
            raise ExecutorError(f"--executor: {text!r}: scheme {scheme!r} is not supported; use tcp:// or tls://")
    host, sep, port_text = rest.rpartition(":")
    if not sep or not host or not port_text.isdigit() or not 1 <= int(port_text) <= 65535:
        raise ExecutorError(f"--executor: {text!r} is not dask:HOST:PORT (e.g. dask:tcp://127.0.0.1:8786)")
    if any(c.isspace() or c in "/?#@" for c in host) or host.strip("[]") == "":
        raise ExecutorError(f"--executor: {text!r}: {host!r} is not a host name or address")
    return ExecutorSpec("dask", f"{scheme}://{host}:{int(port_text)}")


def check_workers(spec: ExecutorSpec, workers: int) -> None:
    """``--workers`` must fit the executor: a LocalCluster needs one, a scheduler brings its own."""
    if workers < 0:
        raise ExecutorError(f"--workers must be >= 0, got {workers}")
    if spec.kind == "dask" and spec.address is None and workers < 1:
        raise ExecutorError("--executor dask starts a LocalCluster of --workers processes: give --workers 1 or more")
    if spec.kind == "dask" and spec.address is not None and workers != 0:
        raise ExecutorError(f"--workers sizes a LocalCluster; the scheduler at {spec.address} has its own workers")


def resolve_executor(text: str, workers: int) -> ExecutorSpec:
    """:func:`parse_executor` then :func:`check_workers`: every usage error before any work starts."""
    spec = parse_executor(text)
    check_workers(spec, workers)
    return spec


def balanced_chunk(cases: int, workers: int, *, tasks_per_worker: int = 4, largest: int = 1024) -> int:
    """A chunk size that gives every worker several tasks (so the last round is short) but no more
    than ``largest`` cases per task (memory). Results do not depend on it for noise-free sweeps."""
    if cases < 1 or workers < 1 or tasks_per_worker < 1 or largest < 1:
        raise ValueError("cases, workers, tasks_per_worker and largest must be at least 1")
    return max(1, min(largest, math.ceil(cases / (workers * tasks_per_worker))))


def _import_distributed() -> Any:
    try:
        import distributed
    except ImportError as err:
        raise ExecutorError(
            f"--executor dask needs dask.distributed ({err}); install it with: pip install 'acrobot-hil[dask]'"
        ) from None
    return distributed


@contextmanager
def open_executor(
    spec: ExecutorSpec, workers: int, *, connect_timeout: float = CONNECT_TIMEOUT_S
) -> Iterator[Executor | None]:
    """The executor of ``spec`` (None = run in this process), shut down when the block exits.

    ``workers`` sizes the process pool or the LocalCluster; with a scheduler address its own
    workers run the tasks and ``workers`` must be 0. Raises ExecutorError before yielding when
    the executor cannot be had; whatever was started by then is closed first.
    """
    check_workers(spec, workers)
    if spec.kind == "process":
        if workers == 0:
            yield None
            return
        pool = ProcessPoolExecutor(max_workers=workers)
        try:
            yield pool
        finally:
            # Pending chunks are dropped on an error or Ctrl-C rather than run to completion.
            pool.shutdown(wait=True, cancel_futures=True)
        return
    distributed = _import_distributed()
    with ExitStack() as stack:
        try:
            if spec.address is None:
                cluster = distributed.LocalCluster(
                    host=LOOPBACK,  # scheduler, nannies and workers listen on loopback only
                    n_workers=workers,
                    threads_per_worker=1,  # one numpy/CasADi case stream per process, as in the pool
                    processes=True,
                    dashboard_address=None,  # no HTTP server at all
                    silence_logs=logging.ERROR,
                )
                stack.callback(cluster.close)
                client = distributed.Client(cluster)
            else:
                client = distributed.Client(spec.address, timeout=connect_timeout)
            stack.callback(client.close)
            if spec.address is not None:
                # A scheduler without workers would take the tasks and never run them.
                client.wait_for_workers(1, timeout=connect_timeout)
        except (OSError, TimeoutError) as err:
            where = spec.address or f"a LocalCluster on {LOOPBACK}"
            detail = " ".join(str(err).split()) or type(err).__name__
            raise ExecutorError(f"dask: cannot use {where}: {detail}") from None
        yield client.get_executor()
