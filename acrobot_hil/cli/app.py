"""The `acrobot-hil` command line."""

from __future__ import annotations

import os
import sys

import typer

from acrobot_hil import __version__, exit_codes
from acrobot_hil.cli.config_cmd import config_app
from acrobot_hil.cli.usage import OneLineGroup

# Rich help joins single newlines; each code is its own paragraph so the table keeps one line per code.
EPILOG = "Exit codes (acrobot-hil and firmware-sim):\n\n" + "\n\n".join(
    f"{code}: {meaning}" for code, meaning in exit_codes.TABLE
)

app = typer.Typer(
    name="acrobot-hil",
    cls=OneLineGroup,
    help="Hardware-in-the-loop balance control of an Acrobot over CANopen (CiA-402).",
    epilog=EPILOG,
    no_args_is_help=True,
    add_completion=True,
    pretty_exceptions_enable=False,
)
app.add_typer(config_app, name="config")

# --- command registrations (one line each, owned by the module named) ---
from acrobot_hil.cli.analyze_cmd import analyze  # noqa: E402

app.command("analyze")(analyze)
from acrobot_hil.cli.audit_cmd import audit  # noqa: E402

app.command("audit")(audit)
from acrobot_hil.cli.log_cmd import log_app  # noqa: E402

app.add_typer(log_app, name="log")
from acrobot_hil.cli.sim_cmd import reproduce, sim  # noqa: E402

app.command("sim")(sim)
app.command("reproduce")(reproduce)
from acrobot_hil.cli.run_cmd import run  # noqa: E402

app.command("run")(run)
from acrobot_hil.cli.roa_cmd import roa  # noqa: E402

app.command("roa")(roa)
from acrobot_hil.cli.robust_cmd import robust  # noqa: E402

app.command("robust")(robust)
from acrobot_hil.cli.margins_cmd import margins  # noqa: E402

app.command("margins")(margins)
from acrobot_hil.cli.identify_cmd import identify  # noqa: E402

app.command("identify")(identify)
from acrobot_hil.cli.controllers import controllers  # noqa: E402

app.command("controllers")(controllers)


def _version_callback(value: bool) -> None:
    if value:
        typer.echo(__version__)
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(
        False, "--version", callback=_version_callback, is_eager=True, help="Print the version."
    ),
) -> None:
    """Hardware-in-the-loop balance control of an Acrobot over CANopen (CiA-402)."""


def main() -> None:
    """Console entry point: one-line errors, never a traceback (ACROBOT_HIL_DEBUG=1 shows one)."""
    try:
        app()
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        sys.exit(exit_codes.INTERRUPTED)
    except Exception as err:
        if os.environ.get("ACROBOT_HIL_DEBUG"):
            raise
        print(f"error: {type(err).__name__}: {err} (set ACROBOT_HIL_DEBUG=1 for a traceback)", file=sys.stderr)
        sys.exit(exit_codes.FAILURE)
