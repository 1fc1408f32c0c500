"""Usage errors as one line: ``error: --duration: 'abc' is not a number``, exit 2.

Typer renders click's usage errors in a multi-line rich box. ``OneLineGroup`` (the root
command's class) runs the command with ``standalone_mode=False`` and prints each usage
error itself, on one line; ``harden`` makes every number parameter of every command answer
a non-number or a non-finite value (nan, inf) with such an error too.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Iterator, Sequence
from typing import Any, NoReturn

import typer
from typer.core import TyperGroup

from acrobot_hil import exit_codes

# The click that typer uses: its own vendored copy in recent releases, the click package before.
_click_exc: Any = sys.modules[typer.BadParameter.__module__]


def _commands(cmd: Any) -> Iterator[Any]:
    yield cmd
    for sub in getattr(cmd, "commands", {}).values():
        yield from _commands(sub)


def param_hint(param: Any) -> str:
    """How the user spells the parameter: the long option (``--duration``) or the argument (``LOG``)."""
    opts = [o for o in getattr(param, "opts", []) if o.startswith("--")]
    if getattr(param, "param_type_name", "") == "option" and opts:
        return str(max(opts, key=len))
    name = getattr(param, "human_readable_name", None) or getattr(param, "name", "?")
    return str(name).upper() if getattr(param, "param_type_name", "") == "argument" else str(name)


def _number_kind(param: Any) -> type[float] | type[int] | None:
    """float or int when the parameter takes a number, else None."""
    annotation: object = getattr(getattr(param, "type_descriptor", None), "annotation", None)
    name: object = getattr(getattr(param, "type", None), "name", "")  # plain click: FLOAT / INT param types
    if annotation is float or name == "float":
        return float
    if annotation is int or name == "integer":
        return int
    return None


def _check_finite(param: Any, raw: Any, value: Any, ctx: Any) -> None:
    items = value if isinstance(value, list | tuple) else (value,)
    for item in items:
        if isinstance(item, float) and not math.isfinite(item):
            shown = raw if isinstance(raw, str) else item
            raise _click_exc.BadParameter(f"{shown!r} is not a finite number", ctx=ctx, param=param)


def _wrap(param: Any) -> None:
    original: Callable[[Any, Any], Any] = param.process_value
    kind = _number_kind(param)

    def process_value(ctx: Any, value: Any) -> Any:
        try:
            out = original(ctx, value)
        except _click_exc.MissingParameter:
            raise
        except _click_exc.BadParameter:
            if kind is None or not isinstance(value, str):
                raise
            what = "a number" if kind is float else "an integer"
            raise _click_exc.BadParameter(f"{value!r} is not {what}", ctx=ctx, param=param) from None
        _check_finite(param, value, out, ctx)
        return out

    param.process_value = process_value
    param._acrobot_hardened = True


def harden(root: Any) -> None:
    """Wrap every parameter of every (sub)command once; idempotent."""
    for cmd in _commands(root):
        for param in getattr(cmd, "params", []):
            if not getattr(param, "_acrobot_hardened", False):
                _wrap(param)


def one_line(err: Any) -> str:
    """The usage error as ``error: <param>: <message>`` (or ``error: <message>``), one line."""
    param = getattr(err, "param", None)
    if isinstance(err, _click_exc.MissingParameter) and param is not None:
        what = "argument" if getattr(param, "param_type_name", "") == "argument" else "option"
        text = f"{param_hint(param)}: missing {what}"
    elif isinstance(err, _click_exc.BadParameter) and param is not None:
        text = f"{param_hint(param)}: {err.message}"
    else:
        text = err.format_message()
        ctx = getattr(err, "ctx", None)
        if ctx is not None and getattr(ctx, "command_path", None):
            text = f"{ctx.command_path}: {text}"
    return "error: " + " ".join(str(text).split())


class OneLineGroup(TyperGroup):
    """The root command: one-line usage errors (exit 2), the rest of typer's behaviour unchanged."""

    def main(  # type: ignore[override]
        self,
        args: Sequence[str] | None = None,
        prog_name: str | None = None,
        complete_var: str | None = None,
        standalone_mode: bool = True,
        **extra: Any,
    ) -> Any:
        harden(self)
        try:
            rv = super().main(args=args, prog_name=prog_name, complete_var=complete_var, standalone_mode=False, **extra)
            code = rv if isinstance(rv, int) else exit_codes.OK
            if code == exit_codes.INTERRUPTED:  # typer turns Ctrl-C into a silent exit 130
                print("error: interrupted", file=sys.stderr)
        except _click_exc.NoArgsIsHelpError as err:
            # A group named without a subcommand: its help (a request for help, not a mistake in one).
            print(err.ctx.get_help(), file=sys.stderr)
            code = exit_codes.USAGE
        except _click_exc.UsageError as err:
            print(one_line(err), file=sys.stderr)
            code = exit_codes.USAGE
        except _click_exc.ClickException as err:
            print("error: " + " ".join(err.format_message().split()), file=sys.stderr)
            code = err.exit_code
        except typer.Abort:
            print("error: aborted", file=sys.stderr)
            code = exit_codes.FAILURE
        if standalone_mode:
            _exit(code)
        return code


def _exit(code: int) -> NoReturn:
    sys.exit(code)
