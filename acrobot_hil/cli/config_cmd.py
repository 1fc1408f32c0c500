"""`acrobot-hil config validate|show FILE`."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from acrobot_hil.cli.errors import fail

config_app = typer.Typer(help="Validate and show configuration files.", no_args_is_help=True)

FileArg = Annotated[Path, typer.Argument(help="Config file (YAML).")]


@config_app.command("validate")
def validate(file: FileArg) -> None:
    """Check a config file and print the resolved config (SI units, defaults filled in)."""
    from acrobot_hil.config import ConfigError, dump_config, load_config

    try:
        cfg = load_config(file)
    except ConfigError as err:
        fail(str(err))
    typer.echo(dump_config(cfg), nl=False)
    typer.echo(f"# {file}: valid", err=True)


@config_app.command("show")
def show(file: FileArg) -> None:
    """Print the resolved config as YAML."""
    from acrobot_hil.config import ConfigError, dump_config, load_config

    try:
        cfg = load_config(file)
    except ConfigError as err:
        fail(str(err))
    typer.echo(dump_config(cfg), nl=False)
