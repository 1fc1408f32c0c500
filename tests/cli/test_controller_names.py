"""One list of controller names: the config's Literal, the registry and the command line agree.

``acrobot_hil.controller_names`` is the source; each consumer is checked against it here, so a
name added to one place only fails a test (and the registry fails at import).
"""

from __future__ import annotations

import ast
import subprocess
import sys
import typing
from pathlib import Path

import pytest
from pydantic import ValidationError

import acrobot_hil
from acrobot_hil.cli.controllers import HELP
from acrobot_hil.config.models import ControllerConfig
from acrobot_hil.control import CONTROLLER_KINDS, CONTROLLERS
from acrobot_hil.controller_names import ALIASES, CANONICAL_NAMES, CONTROLLER_NAMES, ControllerKind

PACKAGE = Path(acrobot_hil.__file__).parent


def test_the_list_is_the_literal_and_has_no_duplicates() -> None:
    assert typing.get_args(ControllerKind) == CONTROLLER_NAMES
    assert len(set(CONTROLLER_NAMES)) == len(CONTROLLER_NAMES) >= 8


def test_the_config_model_accepts_exactly_the_names() -> None:
    assert typing.get_args(ControllerConfig.model_fields["kind"].annotation) == CONTROLLER_NAMES
    for name in CONTROLLER_NAMES:
        assert ControllerConfig.model_validate({"kind": name}).kind == name
    with pytest.raises(ValidationError):
        ControllerConfig.model_validate({"kind": "not-a-controller"})


def test_the_registry_builds_exactly_the_canonical_names_and_accepts_the_aliases() -> None:
    assert tuple(CONTROLLERS) == CANONICAL_NAMES
    assert CONTROLLER_KINDS == CONTROLLER_NAMES == (*CANONICAL_NAMES, *ALIASES)
    assert set(ALIASES.values()) <= set(CANONICAL_NAMES)


def test_the_command_line_help_lists_exactly_the_names() -> None:
    # Each entry: a canonical name, then "(alias old, ...)" for the names that build it.
    shown = [entry.split(" (alias ") for entry in HELP.split("|")]
    assert tuple(e[0] for e in shown) == CANONICAL_NAMES
    aliases = {a: e[0] for e in shown if len(e) == 2 for a in e[1].rstrip(")").split(", ")}
    assert aliases == ALIASES


def test_the_registry_refuses_to_import_when_the_list_has_a_name_it_does_not_build() -> None:
    # A name added to the list only: the registry's import-time check must fail, not a later lookup.
    script = (
        "import acrobot_hil.controller_names as n\n"
        "n.CANONICAL_NAMES = (*n.CANONICAL_NAMES, 'new-law')\n"
        "try:\n"
        "    import acrobot_hil.control\n"
        "except ImportError as exc:\n"
        "    print('refused:', exc)\n"
        "else:\n"
        "    print('imported')\n"
    )
    res = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120, check=False)
    assert res.returncode == 0, res.stderr
    assert res.stdout.startswith("refused:") and "new-law" in res.stdout


def _copies(path: Path) -> list[int]:
    """Lines where a tuple, list, set, Literal or dict's keys name all controllers but at most one.

    A default subset (``robust``'s five balance laws) is a choice, not a copy; a container that
    names (nearly) every controller is a second list that will drift from the first."""
    names = set(CANONICAL_NAMES)  # an alias counts as the name it stands for
    lines = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        items: list[ast.expr | None] = []
        if isinstance(node, ast.Tuple | ast.List | ast.Set):
            items = list(node.elts)
        elif isinstance(node, ast.Dict):
            items = list(node.keys)
        strings = {i.value for i in items if isinstance(i, ast.Constant) and isinstance(i.value, str)}
        found = {ALIASES.get(v, v) for v in strings} & names
        if len(found) >= len(names) - 1:
            lines.append(node.lineno)
    return lines


def test_no_module_keeps_a_second_copy_of_the_list() -> None:
    # Only the source and the registry's factory table (checked against it at import) may list them.
    allowed = {PACKAGE / "controller_names.py", PACKAGE / "control" / "registry.py"}
    copies = [
        f"{path.relative_to(PACKAGE)}:{line}"
        for path in sorted(PACKAGE.rglob("*.py"))
        if path not in allowed
        for line in _copies(path)
    ]
    assert copies == []
    # The scan itself finds a list where there is one.
    assert _copies(PACKAGE / "controller_names.py") != []


def test_the_controllers_command_lists_each_name_with_its_aliases() -> None:
    from typer.testing import CliRunner

    from acrobot_hil.cli.app import app

    res = CliRunner().invoke(app, ["controllers"])
    assert res.exit_code == 0, res.output
    rows = [line.split() for line in res.output.splitlines() if line.strip()]
    assert tuple(r[0] for r in rows) == CANONICAL_NAMES
    shown = {alias.rstrip(","): r[0] for r in rows if len(r) > 1 for alias in r[2:]}
    assert all(r[1] == "alias:" for r in rows if len(r) > 1)
    assert shown == ALIASES


def test_the_controllers_command_as_json_and_a_bad_format() -> None:
    import json

    from typer.testing import CliRunner

    from acrobot_hil.cli.app import app

    res = CliRunner().invoke(app, ["controllers", "--format", "json"])
    assert res.exit_code == 0, res.output
    rows = json.loads(res.output)
    assert [r["name"] for r in rows] == list(CANONICAL_NAMES)
    assert {a: r["name"] for r in rows for a in r["aliases"]} == ALIASES
    bad = CliRunner().invoke(app, ["controllers", "--format", "yaml"])
    assert bad.exit_code == 2
    assert [ln for ln in bad.output.splitlines() if ln.strip()] == ["error: --format: 'yaml' is not one of text, json"]
