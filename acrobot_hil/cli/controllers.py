"""Controller names for the commands' option help and checks, known without importing the controllers.

Importing ``acrobot_hil.control`` pulls in numpy and scipy (hundreds of ms, seconds on a slow
VM), which `acrobot-hil --help` must not pay. The names come from the one list,
``acrobot_hil.controller_names``, which the registry checks itself against at import.
"""

from __future__ import annotations

from collections.abc import Iterable

from acrobot_hil.cli.errors import fail
from acrobot_hil.controller_names import CONTROLLER_NAMES

__all__ = ["CONTROLLER_NAMES", "HELP", "check_controllers"]

HELP = "|".join(CONTROLLER_NAMES)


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
