"""Controller names for the commands' option help and checks, known without importing the controllers.

Importing ``acrobot_hil.control`` pulls in numpy and scipy (hundreds of ms, seconds on a slow
VM), which `acrobot-hil --help` must not pay. The names come from the one list,
``acrobot_hil.controller_names``, which the registry checks itself against at import.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from typing import Annotated

import typer

from acrobot_hil.cli.errors import fail
from acrobot_hil.controller_names import ALIASES, CANONICAL_NAMES, CONTROLLER_NAMES, describe_names

__all__ = ["CONTROLLER_NAMES", "HELP", "check_controllers", "controllers"]

HELP = describe_names()  # the canonical names, each old name beside the name it is an alias of


def check_controllers(kinds: Iterable[str], option: str = "--controller") -> None:
    """One-line error (exit 2) unless every name is a registered controller."""
    valid = CONTROLLER_NAMES
    names = list(kinds)
    unknown = [k for k in names if k not in valid]
    if unknown or not names:
        fail(
            f"{option}: unknown controller {', '.join(map(repr, unknown)) or '(none given)'}; "
            f"choose one of {', '.join(valid)}"
        )


def controllers(
    fmt: Annotated[str, typer.Option("--format", help="text (one name a line) or json.")] = "text",
) -> None:
    """List the controller names (controller.kind, --controller), each with the old names it also accepts."""
    if fmt not in ("text", "json"):
        fail(f"--format: {fmt!r} is not one of text, json")
    rows = [(name, [alias for alias, target in ALIASES.items() if target == name]) for name in CANONICAL_NAMES]
    if fmt == "json":
        typer.echo(json.dumps([{"name": name, "aliases": old} for name, old in rows], indent=2))
        return
    width = max(map(len, CANONICAL_NAMES))
    for name, old in rows:
        typer.echo(f"{name:<{width}}  alias: {', '.join(old)}" if old else name)
