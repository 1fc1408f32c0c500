"""Controller names for the commands' option help, known without importing the controllers.

Importing ``acrobot_hil.control`` pulls in numpy and scipy (hundreds of ms, seconds on a slow
VM), which `acrobot-hil --help` must not pay. Help text uses the names below; the check of a
name the user gave imports the registry, so an unknown or new controller is judged by the
registry itself (tests/cli keeps the two lists equal).
"""

from __future__ import annotations

from collections.abc import Iterable

from acrobot_hil.cli.errors import fail

CONTROLLER_NAMES: tuple[str, ...] = (
    "kapitza",
    "kapitza-literal",
    "lqr",
    "pfl",
    "none",
    "lqr-integral",
    "mpc",
    "sysid",
)
HELP = "|".join(CONTROLLER_NAMES)


def registered() -> tuple[str, ...]:
    """The controller kinds ``make_controller`` accepts (imports the controllers)."""
    from acrobot_hil.control import CONTROLLER_KINDS

    return CONTROLLER_KINDS


def check_controllers(kinds: Iterable[str], option: str = "--controller") -> None:
    """One-line error (exit 2) unless every name is a registered controller."""
    valid = registered()
    names = list(kinds)
    unknown = [k for k in names if k not in valid]
    if unknown or not names:
        fail(
            f"{option}: unknown controller {', '.join(map(repr, unknown)) or '(none given)'}; "
            f"choose one of {', '.join(valid)}"
        )
