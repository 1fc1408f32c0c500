"""Executors shared by the sweeps (ROA, robustness): a process pool or Dask, closed on every exit path."""

from acrobot_hil.sweeps.executors import (
    EXECUTOR_HELP,
    ExecutorError,
    ExecutorSpec,
    balanced_chunk,
    check_workers,
    open_executor,
    parse_executor,
    resolve_executor,
)

__all__ = [
    "EXECUTOR_HELP",
    "ExecutorError",
    "ExecutorSpec",
    "balanced_chunk",
    "check_workers",
    "open_executor",
    "parse_executor",
    "resolve_executor",
]
