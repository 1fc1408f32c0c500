"""Dependencies point down the data path: the import graph of the package, read from its source.

Every import counts: module level, inside functions (lazy imports), and under ``TYPE_CHECKING``. A rule
names a layer and what it may not import; the exemptions are listed with their reason. The graph is
read with ``ast`` from the files, so the test needs nothing installed and imports nothing it checks.
"""

from __future__ import annotations

import ast
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[2] / "acrobot_hil"

# (importing layer, forbidden targets, why). A layer is a subpackage of acrobot_hil ("bus", "audit", ...).
RULES: list[tuple[str, frozenset[str], str]] = [
    ("bus", frozenset({"*"}), "the bus is the lowest layer: it names nothing else of the package"),
    (
        "audit",
        frozenset({"analysis", "runtime", "capture", "cli", "sim", "control"}),
        "the audit reads logs; kinematics come from dynamics, event kinds from safety",
    ),
    (
        "analysis",
        frozenset({"audit", "runtime", "capture", "cli", "sim"}),
        "the analysis reads logs",
    ),
    (
        "recorder",
        frozenset({"runtime", "control", "audit", "analysis", "capture", "cli", "sim", "bus", "cia"}),
        "the recorder writes and reads logs for whoever produces them",
    ),
    ("live", frozenset({"*"} - {"recorder"}), "the live view serves the recorder's topics, nothing else"),
    (
        "runtime",
        frozenset({"cli", "audit", "analysis", "capture", "sim", "roa", "robustness", "sweeps", "sysid"}),
        "the controller service sits below the tools that run it or review its logs",
    ),
]
# The live view may import only the recorder's topic table (it runs in the recorder's writer process).
LIVE_ALLOWED_MODULES = frozenset({"acrobot_hil.recorder.topics", "acrobot_hil.recorder"})
# (file, function): the one place a lower layer composes higher ones, on purpose.
EXEMPT_FUNCTIONS = {
    ("bus/cycle.py", "_main"),  # `python -m acrobot_hil.bus.cycle`: loads a config and its layout to print
}
# Who may name the emulator package: the top, which hands the service its emulator factory.
FIRMWARE_SIM_IMPORTERS = frozenset({"cli/emulator.py"})


def _module_name(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports(path: Path) -> Iterator[tuple[str, str | None]]:
    """(imported module, enclosing top-level function or None) for every import in ``path``."""
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    package = _module_name(path).rsplit(".", 1)[0] if path.name != "__init__.py" else _module_name(path)

    def visit(node: ast.AST, func: str | None) -> Iterator[tuple[str, str | None]]:
        for child in ast.iter_child_nodes(node):
            inner = func
            if func is None and isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef) and node is tree:
                inner = child.name
            if isinstance(child, ast.Import):
                for alias in child.names:
                    yield alias.name, inner
            elif isinstance(child, ast.ImportFrom):
                if child.level:
                    base = package.split(".")
                    base = base[: len(base) - (child.level - 1)]
                    module = ".".join([*base, child.module] if child.module else base)
                else:
                    module = child.module or ""
                yield module, inner
                # `from acrobot_hil import audit` imports the subpackage itself.
                for alias in child.names:
                    yield f"{module}.{alias.name}", inner
            yield from visit(child, inner)

    yield from visit(tree, None)


def _sources() -> list[Path]:
    return sorted(p for p in PACKAGE.rglob("*.py") if "__pycache__" not in p.parts)


def _layer(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[0] == "acrobot_hil" else None


def _is_module(module: str) -> bool:
    """A name that is a module or package of acrobot_hil (``from x import name`` also yields names)."""
    rel = Path(*module.split("."))
    return (PACKAGE.parent / rel).with_suffix(".py").is_file() or (PACKAGE.parent / rel / "__init__.py").is_file()


def violations() -> list[str]:
    found: list[str] = []
    for path in _sources():
        rel = path.relative_to(PACKAGE).as_posix()
        own = rel.split("/", 1)[0] if "/" in rel else None
        for module, func in _imports(path):
            if (rel, func) in EXEMPT_FUNCTIONS:
                continue
            top = module.split(".")[0]
            if top == "firmware_sim" and rel not in FIRMWARE_SIM_IMPORTERS:
                found.append(f"{rel}: imports {module} (only {sorted(FIRMWARE_SIM_IMPORTERS)} may)")
            if top != "acrobot_hil" or not _is_module(module):
                continue
            target = _layer(module)
            if target is None or target == own:
                continue
            if target == "cli" and own != "cli":
                found.append(f"{rel}: imports {module} (the CLI is the top: nothing imports it)")
            for layer, forbidden, why in RULES:
                if own != layer:
                    continue
                if layer == "live" and module in LIVE_ALLOWED_MODULES:
                    continue
                if "*" in forbidden or target in forbidden:
                    found.append(f"{rel}: imports {module} ({why})")
    return sorted(set(found))


def test_dependencies_point_down_the_data_path() -> None:
    assert violations() == []


def test_the_graph_is_read_from_every_kind_of_import(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The reader sees lazy, TYPE_CHECKING and relative imports, and a rule fires on each (so it can fail)."""
    pkg = tmp_path / "acrobot_hil"
    for sub in ("bus", "audit", "analysis", "runtime", "cli"):
        (pkg / sub).mkdir(parents=True)
        (pkg / sub / "__init__.py").write_text("")
        (pkg / sub / "x.py").write_text("")
    (pkg / "__init__.py").write_text("")
    (pkg / "bus" / "lazy.py").write_text("def f() -> None:\n    from acrobot_hil.runtime import x\n")
    (pkg / "audit" / "typed.py").write_text(
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from acrobot_hil.analysis.x import y\n"
    )
    (pkg / "runtime" / "rel.py").write_text("from ..cli import x\n")
    (pkg / "runtime" / "emu.py").write_text("def make() -> None:\n    import firmware_sim\n")
    monkeypatch.setattr(sys.modules[__name__], "PACKAGE", pkg)
    got = violations()
    assert any(v.startswith("bus/lazy.py: imports acrobot_hil.runtime") for v in got), got
    assert any(v.startswith("audit/typed.py: imports acrobot_hil.analysis") for v in got), got
    assert any(v.startswith("runtime/rel.py: imports acrobot_hil.cli") for v in got), got
    assert any(v.startswith("runtime/emu.py: imports firmware_sim") for v in got), got
