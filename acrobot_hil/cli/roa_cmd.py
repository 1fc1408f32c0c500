"""`acrobot-hil roa`: region-of-attraction map of a controller (PNG, CSV, JSON summary)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from acrobot_hil.cli.common import announce, resolve_config
from acrobot_hil.cli.controllers import CONTROLLER_NAMES, check_controllers
from acrobot_hil.cli.errors import fail
from acrobot_hil.sweeps.executors import EXECUTOR_HELP

if TYPE_CHECKING:
    from concurrent.futures import Executor


def roa(
    controller: Annotated[str, typer.Option(help=f"Controller kind: {', '.join(CONTROLLER_NAMES)}.")] = "kapitza",
    config: Annotated[
        Path | None, typer.Option(help="Config file (default configs/paper.yaml, else the packaged copy).")
    ] = None,
    grid: Annotated[int, typer.Option(help="Grid points per axis (θ_p in ±90°, θ_a in ±180°).")] = 61,
    duration: Annotated[float, typer.Option(help="Simulated time per case (s).")] = 10.0,
    torque_limit: Annotated[float | None, typer.Option(help="|τ_a| limit (N·m); default limits.torque.")] = None,
    workers: Annotated[int, typer.Option(help="Worker processes (see --executor); 0 = this process.")] = 0,
    executor: Annotated[str, typer.Option(help=EXECUTOR_HELP)] = "process",
    chunk: Annotated[int, typer.Option(help="Cases per chunk (bounds memory; one executor task each).")] = 1024,
    out: Annotated[Path, typer.Option(help="Output directory.")] = Path("roa"),
    progress: Annotated[bool, typer.Option(help="Show a progress bar.")] = True,
) -> None:
    """Sweep initial postures at rest and classify each: converged, diverged, or helicopter.

    Runs as chunks on a concurrent.futures executor; the library call
    ``run_roa(..., executor=...)`` accepts any Executor, e.g. Dask's ``Client().get_executor()``.
    """
    from contextlib import ExitStack
    from dataclasses import replace

    from acrobot_hil.roa import RoaGrid, plot_map, roa_settings, run_roa, summary, write_csv
    from acrobot_hil.sweeps.executors import ExecutorError, open_executor, resolve_executor

    check_controllers([controller])
    if grid < 2 or grid > 1001:
        fail(f"--grid must be between 2 and 1001, got {grid}")
    if not (0.0 < duration <= 3600.0) or not math.isfinite(duration):
        fail(f"--duration must be in (0, 3600] s, got {duration}")
    if torque_limit is not None and not torque_limit > 0.0:
        fail(f"--torque-limit must be positive, got {torque_limit}")
    if workers < 0 or chunk < 1:
        fail("--workers must be >= 0 and --chunk >= 1")
    try:
        where = resolve_executor(executor, workers)
    except ExecutorError as err:
        fail(str(err))
    cfg, source = resolve_config(config)
    limit = cfg.limits.torque if torque_limit is None else torque_limit
    settings = replace(roa_settings(cfg, duration), chunk_size=chunk)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        fail(f"{out}: cannot create output directory: {err}")
    announce(source)
    from acrobot_hil.control.torque_bound import sweep_bound_note

    if (note := sweep_bound_note(cfg, controller, limit)) is not None:
        typer.echo(note, err=True)

    stack = ExitStack()  # closes the pool or the Dask cluster on every exit path
    try:
        pool: Executor | None = stack.enter_context(open_executor(where, workers))
    except ExecutorError as err:
        fail(str(err))
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    bar = Progress(
        TextColumn(f"roa {controller}"),
        BarColumn(),
        TextColumn("{task.percentage:>5.1f}%"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        disable=not progress,
        transient=True,
    )
    with stack, bar:
        task = bar.add_task("sweep", total=1.0)
        result = run_roa(
            cfg,
            controller,
            RoaGrid.regular(grid, grid),
            settings,
            limit,
            executor=pool,
            progress=lambda f: bar.update(task, completed=f),
        )
    stem = out / f"roa-{controller}"
    s = summary(result)
    write_csv(result, stem.with_suffix(".csv"))
    plot_map(result, stem.with_suffix(".png"))
    stem.with_suffix(".json").write_text(json.dumps(s, indent=2) + "\n", encoding="utf-8")
    f = s["fractions"]
    pk = s["peak_torque_nm_all"]
    typer.echo(
        f"{controller}: {s['cases']} cases, {duration:g} s, |τ_a| <= {limit:g} N·m: converged {f['converged']:.1%}, "
        f"diverged {f['diverged']:.1%}, helicopter {f['helicopter']:.1%}; peak |τ_a| median {pk['p50']:.1f} N·m, "
        f"max {pk['max']:.1f} N·m; {result.wall_time:.1f} s wall"
    )
    typer.echo(f"wrote {stem}.png, {stem}.csv, {stem}.json")
