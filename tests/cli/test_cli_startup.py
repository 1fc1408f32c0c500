"""`acrobot-hil --help` and every command's own `--help` load no numerical or CAN library.

The CLI registers every command at start-up; a command module that imports numpy, scipy,
python-can or mcap at module level makes every invocation, even `--help`, pay for it
(seconds in the vcan VM). Each help is rendered in a fresh interpreter that then reports
which heavy modules its `sys.modules` holds.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from typer.testing import CliRunner

from acrobot_hil.cli.app import app
from acrobot_hil.cli.controllers import CONTROLLER_NAMES
from acrobot_hil.control import CONTROLLER_KINDS

HEAVY = ("numpy", "scipy", "can", "canopen", "mcap", "matplotlib", "yaml")
COMMANDS = (
    [],
    ["run"],
    ["sim"],
    ["reproduce"],
    ["roa"],
    ["robust"],
    ["analyze"],
    ["audit"],
    ["log"],
    ["log", "info"],
    ["log", "recover"],
    ["log", "export"],
    ["log", "import"],
    ["config"],
    ["config", "show"],
    ["config", "validate"],
)

# Renders each help in turn, in one interpreter, and reports after each one what is newly
# imported: a command that loads a heavy module is named even if another loaded it first.
PROBE = """
import contextlib, io, json, sys
heavy = {heavy!r}
from acrobot_hil.cli.app import app
report = {{"after_import": sorted(m for m in heavy if m in sys.modules), "commands": []}}
for args in {commands!r}:
    out = io.StringIO()
    code = None
    with contextlib.redirect_stdout(out):
        try:
            app([*args, "--help"], prog_name="acrobot-hil")
        except SystemExit as exc:
            code = exc.code
    report["commands"].append(
        {{"args": args, "exit": code, "help": out.getvalue(), "heavy": sorted(m for m in heavy if m in sys.modules)}}
    )
print(json.dumps(report))
"""


@pytest.fixture(scope="module")
def probe() -> dict[str, object]:
    script = PROBE.format(heavy=HEAVY, commands=COMMANDS)
    res = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120, check=False)
    assert res.returncode == 0, res.stderr
    report: dict[str, object] = json.loads(res.stdout.strip().splitlines()[-1])
    return report


def test_importing_the_app_loads_no_heavy_module(probe: dict[str, object]) -> None:
    assert probe["after_import"] == []


@pytest.mark.parametrize("args", COMMANDS, ids=lambda a: " ".join(a) or "acrobot-hil")
def test_help_renders_without_heavy_imports(probe: dict[str, object], args: list[str]) -> None:
    commands = probe["commands"]
    assert isinstance(commands, list)
    entry = next(c for c in commands if c["args"] == args)
    assert entry["exit"] == 0
    assert "Usage:" in entry["help"] and "--help" in entry["help"]
    if args:
        assert args[-1] in entry["help"].split("Usage:", 1)[1].splitlines()[0]
    assert entry["heavy"] == [], f"`acrobot-hil {' '.join(args)} --help` imported {entry['heavy']}"


def test_console_script_help_runs_in_a_subprocess() -> None:
    res = subprocess.run(
        [sys.executable, "-m", "acrobot_hil.cli", "--help"], capture_output=True, text=True, timeout=60, check=False
    )
    assert res.returncode == 0, res.stderr
    for command in ("run", "sim", "analyze", "audit", "roa", "robust", "log", "config"):
        assert command in res.stdout


def test_help_controller_names_match_the_registry() -> None:
    # The help text lists controllers without importing them; a new controller must be added there too.
    assert CONTROLLER_NAMES == CONTROLLER_KINDS


@pytest.mark.parametrize(
    ("args", "option"),
    [
        (["roa", "--controller", "bogus", "--grid", "3"], "--controller"),
        (["robust", "--controller", "lqr", "--controller", "bogus"], "--controller"),
        (["reproduce", "--controllers", "lqr,bogus"], "--controllers"),
        (["reproduce", "--controllers", ","], "--controllers"),
    ],
)
def test_unknown_controller_is_a_one_line_error(args: list[str], option: str) -> None:
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 2
    lines = res.output.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith(f"error: {option}: unknown controller")
    assert "'bogus'" in lines[0] or "(none given)" in lines[0]
    assert "lqr-integral" in lines[0]  # the valid kinds come from the registry
