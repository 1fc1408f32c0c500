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
from acrobot_hil.controller_names import CONTROLLER_NAMES, ControllerKind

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


def test_the_registry_builds_exactly_the_names() -> None:
    assert tuple(CONTROLLERS) == CONTROLLER_KINDS == CONTROLLER_NAMES


def test_the_command_line_help_lists_exactly_the_names() -> None:
    assert tuple(HELP.split("|")) == CONTROLLER_NAMES


def test_the_registry_refuses_to_import_when_the_list_has_a_name_it_does_not_build() -> None:
    # A name added to the list only: the registry's import-time check must fail, not a later lookup.
    script = (
        "import acrobot_hil.controller_names as n\n"
        "n.CONTROLLER_NAMES = (*n.CONTROLLER_NAMES, 'new-law')\n"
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
    names = set(CONTROLLER_NAMES)
    lines = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        items: list[ast.expr | None] = []
        if isinstance(node, ast.Tuple | ast.List | ast.Set):
            items = list(node.elts)
        elif isinstance(node, ast.Dict):
            items = list(node.keys)
        found = {i.value for i in items if isinstance(i, ast.Constant) and isinstance(i.value, str)} & names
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
