"""Every usage error of every `acrobot-hil` command is one line, ``error: ...``, exit 2.

The commands come from the app itself (the click tree typer builds), so a new command is
checked without being listed here. Which options take numbers comes from the commands'
Python signatures, not from the CLI's own code.
"""

from __future__ import annotations

import subprocess
import sys
import types
import typing
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import typer
from typer.testing import CliRunner

from acrobot_hil import exit_codes
from acrobot_hil.cli.app import app

REPO = Path(__file__).resolve().parents[2]


def _callbacks(t: typer.Typer, prefix: tuple[str, ...] = ()) -> Iterator[tuple[tuple[str, ...], Callable[..., Any]]]:
    for info in t.registered_commands:
        assert info.callback is not None
        yield (*prefix, info.name or info.callback.__name__.replace("_", "-")), info.callback
    for group in t.registered_groups:
        assert group.typer_instance is not None and group.name is not None
        yield from _callbacks(group.typer_instance, (*prefix, group.name))


CALLBACKS = dict(_callbacks(app))


def _leaves(cmd: Any, path: tuple[str, ...] = ()) -> Iterator[tuple[tuple[str, ...], Any]]:
    subs = getattr(cmd, "commands", None)
    if subs is None:
        yield path, cmd
        return
    for name, sub in subs.items():
        yield from _leaves(sub, (*path, name))


LEAVES = dict(_leaves(typer.main.get_command(app)))
IDS = [" ".join(p) for p in LEAVES]


def _number_type(callback: Callable[..., Any], name: str) -> type | None:
    hint = typing.get_type_hints(callback, include_extras=True)[name]
    if typing.get_origin(hint) is typing.Annotated:
        hint = typing.get_args(hint)[0]
    if isinstance(hint, types.UnionType) or typing.get_origin(hint) is typing.Union:
        hint = next(a for a in typing.get_args(hint) if a is not type(None))
    return hint if hint in (float, int) else None


def _arguments(cmd: Any) -> list[str]:
    """Placeholder values for the positional arguments (never read: parsing fails first)."""
    return ["placeholder.mcap" for p in cmd.params if p.param_type_name == "argument"]


def _invoke(args: list[str]) -> tuple[int, list[str]]:
    res = CliRunner().invoke(app, args)
    assert "Traceback" not in res.output
    return res.exit_code, [ln for ln in res.output.splitlines() if ln.strip()]


def test_the_tree_and_the_registrations_agree() -> None:
    assert set(LEAVES) == set(CALLBACKS)
    assert len(LEAVES) >= 11  # run, sim, reproduce, analyze, audit, roa, robust, log x2, config x2


@pytest.mark.parametrize("path", list(LEAVES), ids=IDS)
def test_unknown_option(path: tuple[str, ...]) -> None:
    code, lines = _invoke([*path, *_arguments(LEAVES[path]), "--no-such-option"])
    assert code == exit_codes.USAGE
    assert len(lines) == 1 and lines[0].startswith("error: ") and "--no-such-option" in lines[0], lines


@pytest.mark.parametrize("path", list(LEAVES), ids=IDS)
def test_missing_argument_or_option_value(path: tuple[str, ...]) -> None:
    cmd = LEAVES[path]
    arguments = [p for p in cmd.params if p.param_type_name == "argument" and p.required]
    valued = [p for p in cmd.params if p.param_type_name == "option" and not p.is_flag and not p.count]
    assert arguments or valued, "a command with neither arguments nor valued options: nothing to check"
    if arguments:
        code, lines = _invoke(list(path))
        assert code == exit_codes.USAGE
        assert lines == [f"error: {arguments[0].name.upper()}: missing argument"], lines
    for opt in valued:
        longest = max(opt.opts, key=len)
        code, lines = _invoke([*path, *_arguments(cmd), longest])
        assert code == exit_codes.USAGE, longest
        assert len(lines) == 1 and lines[0].startswith("error: ") and longest in lines[0], lines


NUMBER_OPTIONS = [
    (path, opt)
    for path, cmd in LEAVES.items()
    for opt in cmd.params
    if opt.param_type_name == "option" and _number_type(CALLBACKS[path], opt.name) is not None
]


def test_there_are_number_options_to_check() -> None:
    names = {(" ".join(p), max(o.opts, key=len)) for p, o in NUMBER_OPTIONS}
    assert {("run", "--duration"), ("sim", "--seed"), ("roa", "--grid"), ("analyze", "--f-sep")} <= names


@pytest.mark.parametrize(
    ("path", "opt"), NUMBER_OPTIONS, ids=[f"{' '.join(p)} {max(o.opts, key=len)}" for p, o in NUMBER_OPTIONS]
)
def test_bad_number(path: tuple[str, ...], opt: Any) -> None:
    longest = max(opt.opts, key=len)
    kind = _number_type(CALLBACKS[path], opt.name)
    bad = ["abc", "1.5"] if kind is int else ["abc", "nan", "inf", "-inf"]
    for value in bad:
        code, lines = _invoke([*path, *_arguments(LEAVES[path]), longest, value])
        assert code == exit_codes.USAGE, (longest, value)
        if value == "abc" or kind is int:
            expected = f"error: {longest}: {value!r} is not {'a number' if kind is float else 'an integer'}"
        else:
            expected = f"error: {longest}: {value!r} is not a finite number"
        assert lines == [expected], lines


def test_unknown_command_and_extra_argument() -> None:
    for args in (["no-such-command"], ["log", "no-such-command"], ["analyze", "a.mcap", "b.mcap"]):
        code, lines = _invoke(args)
        assert code == exit_codes.USAGE
        assert len(lines) == 1 and lines[0].startswith("error: "), lines


def test_run_duration_abc_from_the_console_script() -> None:
    exe = Path(sys.executable).with_name("acrobot-hil")
    res = subprocess.run([str(exe), "run", "--duration", "abc"], capture_output=True, text=True, timeout=60)
    assert res.returncode == 2
    assert res.stderr == "error: --duration: 'abc' is not a number\n"
    assert res.stdout == ""


def test_help_still_works_and_shows_the_exit_code_table() -> None:
    res = CliRunner().invoke(app, ["--help"])
    assert res.exit_code == 0
    flat = " ".join(res.output.split())
    for code, meaning in exit_codes.TABLE:
        assert " ".join(f"{code}: {meaning}".split()) in flat


def test_version() -> None:
    from acrobot_hil import __version__

    res = CliRunner().invoke(app, ["--version"])
    assert (res.exit_code, res.output.strip()) == (0, __version__)


def test_shell_completion_is_on(monkeypatch: pytest.MonkeyPatch) -> None:
    exe = Path(sys.executable).with_name("acrobot-hil")
    env = {"_ACROBOT_HIL_COMPLETE": "complete_bash", "COMP_WORDS": "acrobot-hil ro", "COMP_CWORD": "1"}
    res = subprocess.run([str(exe)], capture_output=True, text=True, timeout=60, env=env, check=False)
    assert res.returncode == 0, res.stderr
    assert set(res.stdout.split()) == {"roa", "robust"}
    # Name the shell instead of letting typer detect it from the process tree: a CI job has no shell
    # ancestor for shellingham to find (typer's own tests switch detection off the same way).
    monkeypatch.setenv("_TYPER_COMPLETE_TEST_DISABLE_SHELL_DETECTION", "1")
    shown = CliRunner().invoke(app, ["--show-completion", "bash"])
    assert shown.exit_code == 0 and "_ACROBOT_HIL_COMPLETE" in shown.output
