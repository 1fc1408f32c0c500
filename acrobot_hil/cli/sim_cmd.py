"""`acrobot-hil sim`: offline closed-loop simulation to one MCAP file."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any

import typer

from acrobot_hil.cli.common import announce, default_log_path, resolve_config, with_overrides
from acrobot_hil.cli.controllers import HELP, check_controllers


def sim(
    config: Annotated[
        Path | None,
        typer.Option("--config", "-c", help="Config file (default configs/paper.yaml, else the packaged copy)."),
    ] = None,
    theta_p_deg: Annotated[float | None, typer.Option(help="Initial passive angle (deg).")] = None,
    theta_a_deg: Annotated[float | None, typer.Option(help="Initial active angle (deg).")] = None,
    controller: Annotated[str | None, typer.Option(help=f"Controller: {HELP}.")] = None,
    duration: Annotated[float | None, typer.Option(help="Simulated time (s).")] = None,
    seed: Annotated[int | None, typer.Option(help="Seed for measurement and torque noise.")] = None,
    out: Annotated[Path | None, typer.Option(help="Output MCAP (default logs/sim-<controller>-<UTC>.mcap).")] = None,
) -> None:
    """Simulate the Acrobot offline (RK4 plant, sampled controller) and log it to MCAP."""
    from acrobot_hil.control import make_controller
    from acrobot_hil.sim.run import run_logged_sim, summary_lines

    cfg, source = resolve_config(config)
    sim_over: dict[str, Any] = {}
    if theta_p_deg is not None or theta_a_deg is not None:
        init = cfg.sim.initial.model_dump()
        if theta_p_deg is not None:
            init["theta_p"] = math.radians(theta_p_deg)
        if theta_a_deg is not None:
            init["theta_a"] = math.radians(theta_a_deg)
        sim_over["initial"] = init
    if duration is not None:
        sim_over["duration"] = duration
    if seed is not None:
        sim_over["seed"] = seed
    overrides: dict[str, Any] = {"sim": sim_over} if sim_over else {}
    if controller is not None:
        check_controllers([controller])
        overrides["controller"] = {"kind": controller}
    cfg = with_overrides(cfg, overrides)
    path = out if out is not None else default_log_path(f"sim-{cfg.controller.kind}")
    announce(source)
    from acrobot_hil.control.torque_bound import torque_bound_note

    if (note := torque_bound_note(cfg)) is not None:
        typer.echo(note, err=True)  # the controller's own |τ_a| bound is below limits.torque
    result, stats = run_logged_sim(cfg, make_controller(cfg.controller.kind, cfg), path)
    for line in summary_lines(cfg, result):
        typer.echo(line)
    typer.echo(f"log: {path} ({stats.written} records, {stats.dropped} dropped)")


def reproduce(
    config: Annotated[
        Path | None,
        typer.Option("--config", "-c", help="Base config (default configs/paper.yaml, else the packaged copy)."),
    ] = None,
    out_dir: Annotated[Path, typer.Option(help="Where the logs, plots and table go.")] = Path("logs/paper"),
    controllers: Annotated[str, typer.Option(help="Comma-separated controllers.")] = "kapitza-literal,kapitza,lqr",
) -> None:
    """Rerun the paper's Fig. 3 and Fig. 4 examples: logs, PNG plots and a markdown table."""
    from acrobot_hil.sim.paper import markdown_table
    from acrobot_hil.sim.paper import reproduce as run_cases

    kinds = tuple(k.strip() for k in controllers.split(",") if k.strip())
    check_controllers(kinds, "--controllers")
    base, source = resolve_config(config)
    announce(source)
    rows = run_cases(base, kinds, out_dir)
    table = markdown_table(rows)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "results.md").write_text(table + "\n", encoding="utf-8")
    typer.echo(table)
    typer.echo(f"logs and plots: {out_dir}/")
