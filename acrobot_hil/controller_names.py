"""The one list of controller names (``controller.kind``, ``--controller``), aliases included.

A module of its own, with no imports beyond ``typing``, for two reasons: the config model
(``config/models.py``) needs the names, and ``acrobot_hil.control`` imports the config model,
so the list cannot live in that package without a circular import; and `acrobot-hil --help`
lists the names without paying for numpy and scipy, which importing ``acrobot_hil.control``
does. The registry (``control/registry.py``) asserts at import that it builds exactly the
canonical names, the config model's ``kind`` is this ``Literal`` (so a config may say an alias),
and the command line's help and checks use ``CONTROLLER_NAMES``;
``tests/cli/test_controller_names.py`` fails when one drifts.

An alias builds the very controller of its canonical name. ``kapitza`` and ``kapitza-literal``
are the paper law's old names: the law balances the centre of mass as a variable-length inverted
pendulum, and the Kapitza mechanism the old name suggests is absent (docs/findings.md).
"""

from __future__ import annotations

from typing import Final, Literal, get_args

ControllerKind = Literal[
    "com-pendulum",
    "com-pendulum-literal",
    "lqr",
    "pfl",
    "none",
    "lqr-integral",
    "mpc",
    "sysid",
    "adaptive-lqr",
    "kapitza",
    "kapitza-literal",
]

CONTROLLER_NAMES: Final[tuple[str, ...]] = get_args(ControllerKind)
"""Every name a config or ``--controller`` accepts: the canonical names, then the aliases."""

ALIASES: Final[dict[str, str]] = {"kapitza": "com-pendulum", "kapitza-literal": "com-pendulum-literal"}
"""Old name → canonical name."""

CANONICAL_NAMES: Final[tuple[str, ...]] = tuple(n for n in CONTROLLER_NAMES if n not in ALIASES)


def canonical_name(name: str) -> str:
    """The canonical name of ``name`` (itself unless it is an alias); unknown names come back unchanged."""
    return ALIASES.get(name, name)


def describe_names() -> str:
    """The names for a help text: ``com-pendulum (alias kapitza)|...|sysid``."""
    old: dict[str, list[str]] = {}
    for alias, target in ALIASES.items():
        old.setdefault(target, []).append(alias)
    return "|".join(f"{n} (alias {', '.join(old[n])})" if n in old else n for n in CANONICAL_NAMES)
