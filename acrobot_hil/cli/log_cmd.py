"""`acrobot-hil log info LOG.mcap` and `acrobot-hil log recover IN.mcap OUT.mcap`."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import typer

from acrobot_hil.cli.errors import fail

log_app = typer.Typer(help="Inspect and repair MCAP logs.", no_args_is_help=True)
# log export / log import: implemented in cli/capture_cmd.py (the CLI engineer's).
from acrobot_hil.cli.capture_cmd import export as _export  # noqa: E402
from acrobot_hil.cli.capture_cmd import import_ as _import  # noqa: E402

log_app.command("export")(_export)
log_app.command("import")(_import)


@log_app.command("info")
def info(
    log: Annotated[Path, typer.Argument(help="MCAP log.")],
    as_json: Annotated[bool, typer.Option("--json", help="Print as JSON.")] = False,
) -> None:
    """Topics, message counts, duration, run metadata, and whether the file is truncated."""
    from acrobot_hil.recorder.reader import LogError, scan

    try:
        li = scan(log)
    except LogError as err:
        fail(str(err))
    start = li.start_ns
    topics: dict[str, Any] = {}
    for name, ti in sorted(li.topics.items()):
        topics[name] = {
            "count": ti.count,
            "first_s": None if ti.first_ns is None else (ti.first_ns - start) / 1e9,
            "last_s": None if ti.last_ns is None else (ti.last_ns - start) / 1e9,
        }
    lasts = [ti.last_ns for ti in li.topics.values() if ti.last_ns is not None]
    firsts = [ti.first_ns for ti in li.topics.values() if ti.first_ns is not None]
    data = {
        "log": str(log),
        "bytes": li.size,
        "complete": li.complete,
        "verified": li.verified,
        "truncated": li.truncated,
        "truncated_at": li.truncated_at,
        "problem": li.problem,
        "problems": li.problems,
        "checked": li.checked,
        "duration_s": (max(lasts) - min(firsts)) / 1e9 if lasts else 0.0,
        "run": li.run_raw,
        "config": "present" if li.config_yaml else (li.config_problem or "absent"),
        "recorder": li.recorder,
        "attachments": li.attachments,
        "topics": topics,
    }
    if as_json:
        typer.echo(json.dumps(data, indent=2))
        return
    # "complete" only when the footer was reached and every applicable cross-check and CRC agreed.
    if li.truncated:
        state = li.describe_truncation()
    elif not li.complete:
        state = "incomplete: no footer"
    elif li.problems:
        state = f"NOT intact: {li.describe_problems()}"
    else:
        state = "complete"
    typer.echo(f"{log}: {li.size} bytes, {state}")
    if li.checked:
        typer.echo(f"checked: {', '.join(dict.fromkeys(li.checked))}")
    typer.echo(f"duration: {data['duration_s']:.3f} s; config: {data['config']}")
    for key in ("command", "version", "git_commit", "start_time_utc", "interface", "channel", "rate_hz"):
        if li.run_raw.get(key):
            typer.echo(f"{key}: {li.run_raw[key]}")
    if li.recorder:
        typer.echo(f"recorder: written {li.recorder.get('written')}, dropped {li.recorder.get('dropped')}")
    width = max((len(t) for t in topics), default=5)
    for name, t in topics.items():
        span = "" if t["first_s"] is None else f"{t['first_s']:.3f} … {t['last_s']:.3f} s"
        typer.echo(f"  {name.ljust(width)}  {t['count']:>10}  {span}")


@log_app.command("recover")
def recover_cmd(
    src: Annotated[Path, typer.Argument(help="Truncated or damaged MCAP log.")],
    dst: Annotated[Path, typer.Argument(help="Where to write the repaired, indexed log.")],
) -> None:
    """Rewrite every readable record of a truncated log into a valid, indexed MCAP file."""
    from acrobot_hil.recorder.reader import LogError
    from acrobot_hil.recorder.recover import recover

    try:
        res = recover(src, dst)
    except LogError as err:
        fail(str(err))
    where = (
        "input was complete" if res.truncated_at is None else f"input stopped at byte {res.truncated_at}: {res.problem}"
    )
    typer.echo(f"{dst}: {res.messages} messages recovered ({where})")
    for problem in res.problems:
        typer.echo(f"warning: input: {problem}")
