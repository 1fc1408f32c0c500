"""The default config travels with the package, and every config-using command names its file.

From a folder without ``configs/paper.yaml`` the commands use the packaged copy (the paper's
Fig. 3 start, not the model defaults' upright start); the copy must stay byte-identical to
``configs/paper.yaml``.
"""

from __future__ import annotations

import importlib
import json
import math
import subprocess
import sys
import tomllib
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader
from typer.testing import CliRunner

from acrobot_hil.cli import common
from acrobot_hil.cli.app import app
from acrobot_hil.config import AcrobotConfig, load_config
from acrobot_hil.config.defaults import LOCAL_DEFAULT, default_config_source, packaged_default

REPO = Path(__file__).resolve().parents[2]
PACKAGED_LINE = f"config: {packaged_default()} (packaged default: no {LOCAL_DEFAULT} in this folder)"


def test_packaged_copy_is_byte_identical_to_configs_paper_yaml() -> None:
    packaged = packaged_default()
    assert packaged.is_file()
    assert packaged.read_bytes() == (REPO / "configs" / "paper.yaml").read_bytes()


def test_pyproject_ships_yaml_package_data() -> None:
    # A wheel only carries paper.yaml if setuptools is told to ship *.yaml inside the packages.
    data = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))
    package_data = data["tool"]["setuptools"]["package-data"]
    assert any(pattern in ("*.yaml", "paper.yaml") for pattern in package_data.get("*", []))
    assert packaged_default().relative_to(REPO) == Path("acrobot_hil/config/paper.yaml")


def test_packaged_default_is_the_paper_setup_not_the_model_defaults() -> None:
    cfg = load_config(packaged_default())
    assert cfg.sim.initial.theta_p == pytest.approx(math.radians(10.0))
    assert cfg != AcrobotConfig()


def test_lookup_order(tmp_path: Path) -> None:
    assert default_config_source(None, tmp_path).path == packaged_default()
    assert default_config_source(None, tmp_path).line() == PACKAGED_LINE
    (tmp_path / "configs").mkdir()
    (tmp_path / "configs" / "paper.yaml").write_text("sim:\n  duration: 1.0\n")
    local = default_config_source(None, tmp_path)
    assert (local.path, local.origin) == (tmp_path / "configs" / "paper.yaml", "local default")
    given = default_config_source(tmp_path / "x.yaml", tmp_path)
    assert given.line() == f"config: {tmp_path / 'x.yaml'}"


# /acrobot/state is the MEASURED state: the realistic twin's encoder quantises θ_p to 65536 counts per turn.
HALF_COUNT = math.pi / 65536


def _first_state(log: Path) -> dict[str, Any]:
    with log.open("rb") as fh:
        for _, _, msg in make_reader(fh).iter_messages(topics=["/acrobot/state"]):
            state: dict[str, Any] = json.loads(msg.data)
            return state
    raise AssertionError("no state")


def test_sim_from_an_empty_folder_names_and_uses_the_packaged_config(tmp_path: Path) -> None:
    exe = Path(sys.executable).with_name("acrobot-hil")
    res = subprocess.run(
        [str(exe), "sim", "--duration", "0.05", "--out", "s.mcap"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert res.returncode == 0, res.stderr
    assert res.stderr.splitlines() == [PACKAGED_LINE]
    assert _first_state(tmp_path / "s.mcap")["theta_p"] == pytest.approx(math.radians(10.0), abs=HALF_COUNT)


def test_a_local_configs_paper_yaml_wins(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "configs").mkdir()
    (tmp_path / "configs" / "paper.yaml").write_text("sim:\n  initial:\n    theta_p_deg: 3.0\n")
    res = CliRunner().invoke(app, ["sim", "--duration", "0.02", "--out", "s.mcap"])
    assert res.exit_code == 0, res.output
    assert "config: configs/paper.yaml (default: found in this folder)" in res.output.splitlines()
    assert _first_state(tmp_path / "s.mcap")["theta_p"] == pytest.approx(math.radians(3.0), abs=HALF_COUNT)


class _StopError(Exception):
    """Raised right after the config line: the command's work (seconds to minutes) never starts."""


@pytest.mark.parametrize(
    ("args", "module"),
    [
        (["run", "--no-status"], "run_cmd"),
        (["sim"], "sim_cmd"),
        (["reproduce"], "sim_cmd"),
        (["roa", "--no-progress"], "roa_cmd"),
        (["robust", "--no-progress"], "robust_cmd"),
    ],
)
def test_every_config_using_command_names_its_config(
    args: list[str], module: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The real announce prints the line; the command is stopped there, before its work starts.
    def announce_then_stop(source: Any) -> None:
        common.announce(source)
        raise _StopError

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(importlib.import_module(f"acrobot_hil.cli.{module}"), "announce", announce_then_stop)
    extra = ["--out-dir", "o"] if args[0] == "reproduce" else ["--out", "o"]
    res = CliRunner().invoke(app, [*args, *extra])
    assert isinstance(res.exception, _StopError), res.output
    assert res.output.splitlines() == [PACKAGED_LINE]
    given = tmp_path / "given.yaml"
    given.write_bytes(packaged_default().read_bytes())
    res = CliRunner().invoke(app, [*args, *extra, "--config", str(given)])
    assert isinstance(res.exception, _StopError), res.output
    assert res.output.splitlines() == [f"config: {given}"]
