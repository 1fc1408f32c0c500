"""`acrobot-hil robust`: robustness scores per category for each controller (table + plot)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated

import typer

from acrobot_hil.cli.common import announce, resolve_config
from acrobot_hil.cli.controllers import check_controllers
from acrobot_hil.cli.errors import fail
from acrobot_hil.sweeps.executors import EXECUTOR_HELP


def robust(
    controller: Annotated[
        list[str] | None,
        typer.Option(help="Controller kind (repeatable); default kapitza, kapitza-literal, lqr, pfl, lqr-integral."),
    ] = None,
    config: Annotated[
        Path | None, typer.Option(help="Config file (default configs/paper.yaml, else the packaged copy).")
    ] = None,
    starts: Annotated[int, typer.Option(help="Seeded starts per level.")] = 8,
    seed: Annotated[int, typer.Option(help="Seed of the starts, noise and pulses.")] = 0,
    duration: Annotated[float, typer.Option(help="Simulated time per case (s).")] = 10.0,
    torque_limit: Annotated[
        float, typer.Option(help="|τ_a| limit (N·m) of every category but 'torque limit'.")
    ] = 150.0,
    workers: Annotated[
        int, typer.Option(help="Worker processes, one study each (see --executor); 0 = this process.")
    ] = 0,
    executor: Annotated[str, typer.Option(help=EXECUTOR_HELP)] = "process",
    out: Annotated[Path, typer.Option(help="Output directory.")] = Path("robustness"),
    progress: Annotated[bool, typer.Option(help="Show a progress bar.")] = True,
) -> None:
    """Model mismatch, friction, noise, delay, torque limit, control rate and torque pulses."""
    from contextlib import ExitStack

    from rich.progress import BarColumn, Progress, TaskID, TextColumn, TimeElapsedColumn

    from acrobot_hil.robustness import markdown_table, plot_study
    from acrobot_hil.robustness.study import run_studies
    from acrobot_hil.sweeps.executors import ExecutorError, open_executor, resolve_executor

    kinds = controller or ["kapitza", "kapitza-literal", "lqr", "pfl", "lqr-integral"]
    check_controllers(kinds)
    if not 1 <= starts <= 1000:
        fail(f"--starts must be between 1 and 1000, got {starts}")
    if not (0.0 < duration <= 600.0) or not math.isfinite(duration):
        fail(f"--duration must be in (0, 600] s, got {duration}")
    if not torque_limit > 0.0:
        fail(f"--torque-limit must be positive, got {torque_limit}")
    if workers < 0:
        fail(f"--workers must be >= 0, got {workers}")
    try:
        where = resolve_executor(executor, workers)
    except ExecutorError as err:
        fail(str(err))
    cfg, source = resolve_config(config)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        fail(f"{out}: cannot create output directory: {err}")
    announce(source)
    from acrobot_hil.control.torque_bound import sweep_bound_note

    for note in filter(None, (sweep_bound_note(cfg, kind, torque_limit) for kind in dict.fromkeys(kinds))):
        typer.echo(note, err=True)
    stack = ExitStack()  # closes the pool or the Dask cluster on every exit path
    try:
        pool = stack.enter_context(open_executor(where, workers))
    except ExecutorError as err:
        fail(str(err))

    bar = Progress(
        TextColumn("{task.description}"), BarColumn(), TimeElapsedColumn(), disable=not progress, transient=True
    )
    with stack, bar:
        tasks: dict[str, TaskID] = {kind: bar.add_task(f"robust {kind}", total=1.0) for kind in dict.fromkeys(kinds)}
        results = run_studies(
            cfg,
            kinds,
            starts=starts,
            seed=seed,
            duration=duration,
            torque_limit=torque_limit,
            executor=pool,
            progress=lambda kind, f: bar.update(tasks[kind], completed=f),
        )
    table = markdown_table(results)
    (out / "robustness.md").write_text(table, encoding="utf-8")
    (out / "robustness.json").write_text(
        json.dumps({r.controller: r.category_scores() for r in results}, indent=2) + "\n", encoding="utf-8"
    )
    plot_study(results, out / "robustness.png")
    typer.echo(table, nl=False)
    typer.echo(f"wrote {out}/robustness.md, robustness.json, robustness.png")
