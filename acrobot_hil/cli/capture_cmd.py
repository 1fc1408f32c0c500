"""`acrobot-hil log export LOG --format F --out FILE` and `acrobot-hil log import CAPTURE --out LOG.mcap`.

Registered on the `log` group by acrobot_hil/cli/log_cmd.py. python-can, numpy and the recorder
load inside the commands: `acrobot-hil --help` must not pay for them.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from acrobot_hil.cli.common import announce, resolve_config
from acrobot_hil.cli.errors import fail

FORMAT_NAMES = ("candump", "asc", "blf", "trc", "csv")  # acrobot_hil.capture.FORMATS (tests/capture keep them equal)
_HELP = "|".join(FORMAT_NAMES)


def export(
    log: Annotated[Path, typer.Argument(help="MCAP log with /can/frames (a `run` log).")],
    fmt: Annotated[str, typer.Option("--format", help=f"Capture format: {_HELP}.")],
    out: Annotated[Path, typer.Option("--out", help="Capture file to write.")],
) -> None:
    """Write every CAN frame of a log, in order, as candump, ASC, BLF, TRC or CSV (python-can's writers)."""
    from acrobot_hil.capture import CaptureError, export_log, format_for

    try:
        capture_format = format_for(out, fmt)
        res = export_log(log, capture_format, out)
    except CaptureError as err:
        fail(str(err))
    if res.truncated_at is not None:
        typer.echo(f"warning: {log} stops early at byte {res.truncated_at} ({res.problem}): frames before it", err=True)
    typer.echo(f"{out}: {res.frames} frames ({capture_format.name})")


def import_(
    capture: Annotated[Path, typer.Argument(help="CAN capture: .log (candump -L), .asc, .blf, .trc or .csv.")],
    out: Annotated[Path, typer.Option("--out", help="MCAP log to write.")],
    config: Annotated[
        Path | None,
        typer.Option(
            "--config", "-c", help="Config of the rig (bus section: node ids, PDO layout, EDS; default as `run`)."
        ),
    ] = None,
    fmt: Annotated[str | None, typer.Option("--format", help=f"{_HELP}; default: from the suffix.")] = None,
) -> None:
    """Decode a capture's CANopen frames into the topics `run` writes, so `audit` and `analyze` read it."""
    from acrobot_hil.capture import CaptureError, format_for, import_capture

    cfg, source = resolve_config(config)
    try:
        capture_format = format_for(capture, fmt)
    except CaptureError as err:
        fail(str(err))
    if not capture.is_file():
        fail(f"{capture}: no such file")
    announce(source)
    try:
        res = import_capture(capture, capture_format, cfg, out)
    except CaptureError as err:
        fail(str(err))
    kinds = ", ".join(f"{k} {v}" for k, v in sorted(res.by_function.items()))
    typer.echo(f"{capture}: {res.frames} frames ({kinds}), {res.cycles} SYNC cycles")
    if res.bad_frames or res.error_frames or res.backwards:
        typer.echo(
            f"warning: {res.bad_frames} malformed CANopen frames (logged, not decoded), {res.error_frames} error "
            f"frames (not logged), {res.backwards} timestamps before the previous frame's",
            err=True,
        )
    typer.echo(f"log: {out} ({res.written} records, {res.dropped} dropped)")
