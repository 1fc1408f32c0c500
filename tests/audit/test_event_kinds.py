"""The audit names safety-event kinds only from the runtime's one list (acrobot_hil.safety.events).

The recorder's schema enum is checked against the list in tests/recorder/test_schema_single_types.py;
here: every kind the audit's checks look for is a kind the runtime can log, so no check can
silently find nothing after a kind is renamed.
"""

from __future__ import annotations

import ast
from pathlib import Path

import acrobot_hil.audit
from acrobot_hil.audit import checks, emcy
from acrobot_hil.safety.events import EVENT_KINDS, EVENT_ROLES

AUDIT = Path(acrobot_hil.audit.__file__).parent


def _counted_kinds() -> list[tuple[str, int, str]]:
    """Every ``ctx.count("<kind>")`` in the audit's sources: (file, line, kind)."""
    found = []
    for path in sorted(AUDIT.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if (
                isinstance(node, ast.Call)
                and isinstance(node.func, ast.Attribute)
                and node.func.attr == "count"
                and isinstance(node.func.value, ast.Name)
                and node.func.value.id == "ctx"
                and node.args
                and isinstance(node.args[0], ast.Constant)
            ):
                found.append((path.name, node.lineno, str(node.args[0].value)))
    return found


def test_the_audits_kind_sets_are_drawn_from_the_one_list() -> None:
    assert {k for k in EVENT_KINDS if EVENT_ROLES[k] == "trip"} == checks.TRIP_KINDS
    assert checks.TORQUE_OFF_KINDS and set(EVENT_KINDS) >= checks.TORQUE_OFF_KINDS
    assert emcy.REACTION_KINDS and set(EVENT_KINDS) >= emcy.REACTION_KINDS
    # The kinds that answer an EMCY are trips; the torque-off kinds mark a stop, never start one.
    assert all(EVENT_ROLES[k] == "trip" for k in emcy.REACTION_KINDS)
    assert all(EVENT_ROLES[k] == "stop" for k in checks.TORQUE_OFF_KINDS)


def test_every_kind_a_check_counts_is_a_kind_the_runtime_logs() -> None:
    counted = _counted_kinds()
    assert {k for _, _, k in counted} >= {"tpdo_timeout", "drive_fault", "emcy"}  # the scan sees them
    assert [c for c in counted if c[2] not in EVENT_KINDS] == []
