"""`acrobot-hil run`: the real-time controller service (built-in emulator when no bus is named).

Exit codes: 0 clean run (also a stop by SIGINT/SIGTERM), 1 exception inside the loop
(torque was switched off), 2 bad input (config, options), 3 boot failure (bus, node,
SDO, CiA-402), 4 safety stop (envelope, fault, EMCY, lost TPDOs or heartbeats).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from acrobot_hil.cli.common import default_log_path, resolve_config, with_overrides
from acrobot_hil.cli.controllers import HELP, check_controllers
from acrobot_hil.cli.errors import fail


def run(
    config: Annotated[
        Path | None, typer.Option("--config", "-c", help="Config file (default configs/paper.yaml).")
    ] = None,
    interface: Annotated[
        str | None, typer.Option("--interface", help="python-can interface: socketcan, pcan, kvaser, virtual, ...")
    ] = None,
    iface: Annotated[str | None, typer.Option("--iface", help="CAN channel, e.g. can0 or vcan0.")] = None,
    controller: Annotated[str | None, typer.Option(help=f"Controller: {HELP}.")] = None,
    duration: Annotated[float | None, typer.Option(help="Balance phase length (s).")] = None,
    rate: Annotated[float | None, typer.Option(help="SYNC / control rate (Hz), e.g. 1000 or 500.")] = None,
    out: Annotated[Path | None, typer.Option(help="Output MCAP (default logs/run-<UTC>.mcap).")] = None,
    dry_run: Annotated[
        bool, typer.Option("--dry-run", help="Commissioning: boot and enable, command zero torque, show angles.")
    ] = False,
    pacing: Annotated[
        str | None,
        typer.Option(help="wall | lockstep | auto (default: lockstep with the built-in lockstep emulator, else wall)."),
    ] = None,
    realtime: Annotated[
        bool | None, typer.Option("--realtime/--no-realtime", help="Try SCHED_FIFO, mlockall, frozen GC.")
    ] = None,
    status: Annotated[bool, typer.Option("--status/--no-status", help="Live one-line status.")] = True,
) -> None:
    """Boot the drive and encoder, balance the Acrobot, stop safely, and log everything to MCAP."""
    from acrobot_hil.runtime.service import RunOptions, format_summary, run_service

    cfg = resolve_config(config)
    overrides: dict[str, Any] = {}
    runtime: dict[str, Any] = {}
    if controller is not None:
        check_controllers([controller])
        overrides["controller"] = {"kind": controller}
    if rate is not None:
        overrides["bus"] = {"cycle_rate": rate}
    if duration is not None:
        runtime["duration"] = duration
    if pacing is not None:
        if pacing not in ("wall", "lockstep", "auto"):
            fail(f"--pacing: expected wall, lockstep or auto, got {pacing!r}")
        runtime["pacing"] = pacing
    if realtime is not None:
        runtime["scheduling"] = {"realtime": realtime}
    if runtime:
        overrides["runtime"] = runtime
    cfg = with_overrides(cfg, overrides)
    if interface is not None and iface is None:
        iface = cfg.bus.channel
    if iface is not None and interface is None:
        interface = cfg.bus.interface if cfg.bus.interface != "virtual" else "socketcan"
    path = out if out is not None else default_log_path("run")
    opts = RunOptions(interface=interface, channel=iface, out=path, dry_run=dry_run, show_status=status)
    outcome = run_service(cfg, opts, echo=lambda line: typer.echo(line, err=True))
    if outcome.summary:
        typer.echo(format_summary(outcome.summary))
    if outcome.exit_code != 0:
        fail(outcome.message or "run failed", outcome.exit_code)
    typer.echo(f"log: {outcome.log_path}")
