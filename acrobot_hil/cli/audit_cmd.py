"""`acrobot-hil audit LOG.mcap [--limits FILE] [--json]`: exit 0 pass, 1 violation, 2 unreadable."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from acrobot_hil.cli.errors import fail


def audit(
    log: Annotated[Path, typer.Argument(help="MCAP log of a run or simulation.")],
    limits: Annotated[
        Path | None, typer.Option("--limits", help="Config YAML whose limits/audit sections are the reference.")
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the checks as JSON.")] = False,
) -> None:
    """Check a log against the safety limits; exit 0 when every check passes, 1 on a violation, 2 if unreadable."""
    from acrobot_hil.audit.runner import AuditInputError, audit_log
    from acrobot_hil.config import ConfigError, load_config
    from acrobot_hil.recorder.reader import LogError

    limits_cfg = None
    if limits is not None:
        try:
            limits_cfg = load_config(limits)
        except ConfigError as err:
            fail(str(err))
    try:
        report = audit_log(log, limits_cfg, str(limits) if limits is not None else None)
    except (LogError, AuditInputError) as err:
        fail(str(err))
    except (OSError, ValueError, MemoryError) as err:
        fail(f"{log}: audit failed: {type(err).__name__}: {err}")
    typer.echo(json.dumps(report.to_json(), indent=2) if as_json else report.table())
    raise typer.Exit(report.exit_code)
