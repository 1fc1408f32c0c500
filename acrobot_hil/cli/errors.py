"""One-line user errors: bad input never produces a traceback."""

from __future__ import annotations

import sys
from typing import NoReturn

import typer


def fail(message: str, exit_code: int = 2) -> NoReturn:
    """Print ``error: message`` to stderr and exit; multi-line messages keep one problem per line."""
    for line in message.splitlines() or [""]:
        print(f"error: {line}", file=sys.stderr)
    raise typer.Exit(exit_code)
