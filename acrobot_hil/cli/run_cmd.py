"""`acrobot-hil run`: the real-time controller service (built-in emulator when no bus is named).

Exit codes: 0 clean run (also a stop by SIGINT/SIGTERM), 1 exception inside the loop
(torque was switched off), 2 bad input (config, options), 3 boot failure (bus, node,
SDO, CiA-402), 4 safety stop (envelope, fault, EMCY, lost TPDOs or heartbeats).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from acrobot_hil.cli.common import announce, default_log_path, resolve_config, with_overrides
from acrobot_hil.cli.controllers import HELP, check_controllers
from acrobot_hil.cli.errors import fail

EXPERIMENTS = ("balance", "sysid")
SYSID_DURATION = 30.0  # s: enough windows for the identification's condition number and a held-out quarter


def sysid_overrides(cfg: Any) -> dict[str, Any]:
    """What `--experiment sysid` changes: the excitation as controller, the envelope measured from hanging, and
    (for the built-in emulator) a start hanging at rest. A config that sets emulator.initial keeps its own."""
    import math

    out: dict[str, Any] = {"controller": {"kind": "sysid"}, "limits": {"posture": "hanging"}}
    if cfg.emulator.initial is None:
        hanging = {"theta_p": math.pi, "theta_a": 0.0, "omega_p": 0.0, "omega_a": 0.0}
        out["emulator"] = {"initial": hanging}
    return out


def run(
    config: Annotated[
        Path | None,
        typer.Option("--config", "-c", help="Config file (default configs/paper.yaml, else the packaged copy)."),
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
    experiment: Annotated[
        str,
        typer.Option(
            help="balance (default), or sysid: hanging at rest, the identification multisine "
            "(controller.sysid), angle limits measured from hanging, 30 s unless --duration."
        ),
    ] = "balance",
    live: Annotated[
        bool,
        typer.Option(
            "--live", help="Serve the run's topics over the Foxglove WebSocket protocol at [HOST:PORT] (loopback)."
        ),
    ] = False,
    # typer has no option with an optional value: `--live [HOST:PORT]` is a flag and an optional argument.
    live_at: Annotated[
        str | None,
        typer.Argument(
            metavar="HOST:PORT",
            help="Address for --live (default 127.0.0.1:8765; port 0: any free port).",
            show_default=False,
        ),
    ] = None,
) -> None:
    """Boot the drive and encoder, balance the Acrobot, stop safely, and log everything to MCAP."""
    from acrobot_hil.cli.emulator import builtin_emulator
    from acrobot_hil.live.server import LiveAddress, parse_address
    from acrobot_hil.runtime.service import RunOptions, run_service
    from acrobot_hil.runtime.service_summary import format_summary

    live_address: LiveAddress | None = None
    if live_at is not None and not live:
        fail(f"unexpected argument {live_at!r} (an address is for --live: `run --live {live_at}`)")
    if live:
        try:
            live_address = parse_address(live_at or "")
        except ValueError as err:
            fail(f"--live: {err}")
    if experiment not in EXPERIMENTS:
        fail(f"--experiment: expected {' or '.join(EXPERIMENTS)}, got {experiment!r}")
    if experiment == "sysid" and controller is not None:
        fail("--controller: --experiment sysid drives the elbow with its own excitation (controller.kind: sysid)")
    cfg, source = resolve_config(config)
    overrides: dict[str, Any] = {}
    runtime: dict[str, Any] = {}
    if controller is not None:
        check_controllers([controller])
        overrides["controller"] = {"kind": controller}
    if experiment == "sysid":
        overrides.update(sysid_overrides(cfg))
        if duration is None:
            runtime["duration"] = SYSID_DURATION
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
    announce(source)
    from acrobot_hil.control.torque_bound import torque_bound_note

    if (note := torque_bound_note(cfg)) is not None:
        typer.echo(note, err=True)  # the controller's own |τ_a| bound is below limits.torque
    opts = RunOptions(
        interface=interface,
        channel=iface,
        out=path,
        dry_run=dry_run,
        show_status=status,
        live=live_address,
        emulator_factory=builtin_emulator,  # used only when no bus is named
    )
    outcome = run_service(cfg, opts, echo=lambda line: typer.echo(line, err=True))
    if outcome.summary:
        typer.echo(format_summary(outcome.summary))
    if outcome.exit_code != 0:
        fail(outcome.message or "run failed", outcome.exit_code)
    typer.echo(f"log: {outcome.log_path}")
