"""ROA sweep throughput (cases/s) against worker count, on a Dask LocalCluster and on the process pool.

Usage: .venv/bin/python bench/bench_dask.py [--controller mpc] [--grid 9] [--duration 2]
       [--workers 1,2] [--executors dask,process] [--chunk N] [--config configs/evidence-150.yaml]
       [--json out.json]

The scaling demonstration of the 61×61 × 10 s MPC sweep (`acrobot-hil roa --controller mpc`), reduced
to a grid a busy machine finishes in minutes: the same controller, config, torque bound (150 N·m)
and classification, on a smaller grid and a shorter time (``--grid 61 --duration 10`` is the full
sweep, about half an hour on two cores). Every run uses the same chunk size, by default the one
``balanced_chunk`` picks for the largest worker count (four tasks per worker, so the last round is
short), and the script checks that every run's results are bit-identical; a mismatch exits 1.

Each figure is one sweep's wall time, without the executor's start-up (timed separately: a
LocalCluster's spawn and imports take seconds); before it, tasks that build the controller warm
each worker, so both executors are timed in steady state. The 1-minute load average before and after each
run is recorded: on a shared machine the figures are only as good as the host was idle, so rerun
it on a quiet machine before quoting a scaling factor.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from acrobot_hil.config import ConfigError, load_config
from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.control import CONTROLLER_KINDS, make_controller
from acrobot_hil.roa import RoaGrid, roa_settings, run_roa
from acrobot_hil.sim.batch import BatchResult
from acrobot_hil.sweeps.executors import ExecutorError, ExecutorSpec, balanced_chunk, open_executor

REPO = Path(__file__).resolve().parents[1]


class UsageError(Exception):
    pass


def _int_list(text: str, name: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",")]
    except ValueError:
        raise UsageError(f"{name}: {text!r} is not a comma-separated list of integers") from None
    if not values or any(v < 1 or v > 64 for v in values):
        raise UsageError(f"{name}: every worker count must be between 1 and 64, got {text!r}")
    return sorted(set(values))


def _parse(argv: list[str] | None) -> argparse.Namespace:
    class Parser(argparse.ArgumentParser):
        def error(self, message: str) -> Any:  # one line, exit 2 (argparse would print the usage too)
            raise UsageError(message)

    p = Parser(description=__doc__.splitlines()[0] if __doc__ else None)
    p.add_argument("--controller", default="mpc")
    p.add_argument("--config", type=Path, default=REPO / "configs" / "evidence-150.yaml")
    p.add_argument("--grid", type=int, default=9)
    p.add_argument("--duration", type=float, default=2.0)
    p.add_argument("--torque-limit", type=float, default=150.0)
    p.add_argument("--workers", default="1,2")
    p.add_argument("--executors", default="dask,process")
    p.add_argument("--chunk", type=int, default=0, help="cases per task; 0 = balanced_chunk(cases, max workers)")
    p.add_argument("--json", type=Path, default=None)
    a = p.parse_args(argv)
    a.workers = _int_list(a.workers, "--workers")
    a.executors = [e for e in a.executors.split(",") if e]
    if not a.executors or any(e not in ("dask", "process") for e in a.executors):
        raise UsageError(f"--executors: choose from dask,process, got {','.join(a.executors) or '(none)'}")
    if a.controller not in CONTROLLER_KINDS:
        raise UsageError(f"--controller: unknown {a.controller!r}; choose one of {', '.join(CONTROLLER_KINDS)}")
    if not 2 <= a.grid <= 101:
        raise UsageError(f"--grid must be between 2 and 101, got {a.grid}")
    if not (math.isfinite(a.duration) and 0.0 < a.duration <= 60.0):
        raise UsageError(f"--duration must be in (0, 60] s, got {a.duration}")
    if not (math.isfinite(a.torque_limit) and a.torque_limit > 0.0):
        raise UsageError(f"--torque-limit must be a positive number, got {a.torque_limit}")
    if a.chunk < 0:
        raise UsageError(f"--chunk must be >= 0, got {a.chunk}")
    return a


def _warm(controller: str, cfg: AcrobotConfig) -> int:
    """Builds the controller once in a worker (imports, CasADi set-up), so the timed sweep is steady state."""
    make_controller(controller, cfg)
    return os.getpid()


def _same(a: BatchResult, b: BatchResult) -> bool:
    return (
        all(np.array_equal(u, v) for u, v in zip(a.final, b.final, strict=True))
        and np.array_equal(a.outcome, b.outcome)
        and np.array_equal(a.peak_torque_raw, b.peak_torque_raw)
        and np.array_equal(a.peak_torque, b.peak_torque)
    )


def run(a: argparse.Namespace) -> tuple[dict[str, Any], bool]:
    cfg = load_config(a.config)
    cases = a.grid * a.grid
    chunk = a.chunk or balanced_chunk(cases, max(a.workers))
    settings = replace(roa_settings(cfg, a.duration), chunk_size=chunk)
    grid = RoaGrid.regular(a.grid, a.grid)
    rows: list[dict[str, Any]] = []
    reference: BatchResult | None = None
    identical = True
    # Executors interleaved per worker count, so a change in the host's load between runs
    # biases the worker-count comparison, not the executor comparison, as little as possible.
    for workers in a.workers:
        for kind in a.executors:
            load_before = os.getloadavg()[0]
            t0 = time.perf_counter()
            with open_executor(ExecutorSpec(kind), workers) as ex:  # type: ignore[arg-type]
                warmed: set[int] = set()
                if ex is not None:
                    # A process pool starts its processes, and every worker imports, on first use.
                    warmed = {f.result() for f in [ex.submit(_warm, a.controller, cfg) for _ in range(4 * workers)]}
                t1 = time.perf_counter()
                r = run_roa(cfg, a.controller, grid, settings, a.torque_limit, executor=ex)
            t2 = time.perf_counter()
            if reference is None:
                reference = r.result
            same = _same(reference, r.result)
            identical &= same
            row = {
                "executor": kind,
                "workers": workers,
                "startup_s": t1 - t0,
                "warmed_workers": len(warmed),
                "sweep_s": r.wall_time,
                "close_s": t2 - t1 - r.wall_time,
                "cases_per_s": cases / r.wall_time,
                "converged": int(np.count_nonzero(r.result.outcome == 0)),
                "identical_to_first": same,
                "load1_before": load_before,
                "load1_after": os.getloadavg()[0],
            }
            rows.append(row)
            print(
                f"{kind:8s} workers {workers}: {row['cases_per_s']:.2f} cases/s ({r.wall_time:.1f} s sweep, "
                f"{row['startup_s']:.1f} s start); load {load_before:.1f} -> {row['load1_after']:.1f}; "
                f"converged {row['converged']}/{cases}; identical {same}",
                flush=True,
            )
    for kind in a.executors:
        base = next(r for r in rows if r["executor"] == kind)
        for r in rows:
            if r["executor"] == kind:
                r["speedup_vs_fewest"] = r["cases_per_s"] / base["cases_per_s"]
    result = {
        "controller": a.controller,
        "config": str(a.config),
        "grid": a.grid,
        "duration_s": a.duration,
        "torque_limit_nm": a.torque_limit,
        "cases": cases,
        "chunk": chunk,
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
        "runs": rows,
        "all_identical": identical,
    }
    return result, identical


def main(argv: list[str] | None = None) -> int:
    try:
        a = _parse(argv)
        result, identical = run(a)
    except (UsageError, ConfigError, ExecutorError, OSError) as err:
        print(f"error: {' '.join(str(err).split())}", file=sys.stderr)
        return 2
    if a.json is not None:
        a.json.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    if not identical:
        print("error: the runs' results differ (they must be bit-identical)", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
