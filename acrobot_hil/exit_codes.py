"""The exit codes of both programs, `acrobot-hil` and `firmware-sim`: one table, printed in their --help.

A module of its own (no imports) so that `firmware-sim` and the runtime can use it without
importing the command line.
"""

from __future__ import annotations

from typing import Final

OK: Final = 0
FAILURE: Final = 1
USAGE: Final = 2
BOOT: Final = 3
SAFETY: Final = 4
INTERRUPTED: Final = 130

TABLE: Final[tuple[tuple[int, str], ...]] = (
    (OK, "success; audit: every check passed; run: also a stop by SIGINT/SIGTERM"),
    (FAILURE, "audit: a violation; run: the loop raised (torque off); internal error"),
    (USAGE, "bad input: options, arguments, config, EDS, log or capture file"),
    (BOOT, "the CAN interface would not open, or the boot failed (node, SDO, CiA-402)"),
    (SAFETY, "run: safety stop (envelope, drive fault, EMCY, lost TPDOs/heartbeats)"),
    (INTERRUPTED, "interrupted (Ctrl-C outside a run's controlled stop)"),
)


def table_text(indent: str = "  ") -> str:
    """The table as plain text lines, one code per line."""
    return "\n".join(f"{indent}{code:>3}  {meaning}" for code, meaning in TABLE)
