"""`sim` a sysid experiment on a hidden plant, then `identify` it from the MCAP log, as a user would."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from acrobot_hil.config.loader import load_config


def cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "acrobot_hil.cli", *args], capture_output=True, text=True, timeout=240)


def experiment_config(tmp: Path, name: str, **sysid: float) -> Path:
    raw = yaml.safe_load(Path("configs/sysid.yaml").read_text())
    # A hidden plant: every length and mass off the paper's by up to 20 %, friction at both joints.
    raw["plant"] = {
        "l_p": 0.75 * 1.13,
        "l_a": 0.5 * 0.86,
        "m_p": 7.0 * 0.91,
        "m_a": 8.0 * 1.18,
        "g": 9.81,
        "friction": {
            "viscous_p": 0.04,
            "viscous_a": 0.12,
            "coulomb_p": 0.25,
            "coulomb_a": 0.4,
            "coulomb_smoothing": 0.01,
        },
    }
    raw["emulator"] = {"plant": raw["plant"]}  # the TRUE plant, not the realistic twin built from it
    raw["controller"]["sysid"].update(sysid)
    raw["sim"]["duration"] = 20.0
    path = tmp / name
    path.write_text(yaml.safe_dump(raw))
    return path


def test_identify_writes_the_hidden_plant_into_the_base_config(tmp_path: Path) -> None:
    hidden_cfg = experiment_config(tmp_path, "hidden.yaml")
    log = tmp_path / "sysid.mcap"
    sim = cli("sim", "--config", str(hidden_cfg), "--out", str(log))
    assert sim.returncode == 0, sim.stderr
    assert "result: n/a (identification experiment" in sim.stdout + sim.stderr  # not "did NOT converge"
    out = tmp_path / "identified.yaml"
    base = tmp_path / "base.yaml"
    base.write_text(Path("configs/paper.yaml").read_text())
    run = cli("identify", str(log), "--config", str(base), "--out", str(out))
    assert run.returncode == 0, run.stderr
    assert "± " in run.stdout and "condition number" in run.stdout
    ident = load_config(out)
    truth = load_config(hidden_cfg).plant
    for name in ("m_p", "m_a", "l_p", "l_a"):
        assert getattr(ident.plant, name) == pytest.approx(getattr(truth, name), rel=0.01), name
    assert ident.plant.friction.coulomb_a == pytest.approx(0.4, rel=0.1)
    # Everything but the plant is the base's: the paper's controller and start, not the experiment's.
    paper = load_config(base)
    assert ident.controller == paper.controller and ident.sim == paper.sim
    assert out.with_suffix(".png").stat().st_size > 10_000


def test_identify_refuses_a_log_that_is_not_a_sysid_run(tmp_path: Path) -> None:
    log = tmp_path / "lqr.mcap"
    sim = cli("sim", "--controller", "lqr", "--duration", "0.5", "--out", str(log))
    assert sim.returncode == 0, sim.stderr
    run = cli("identify", str(log), "--out", str(tmp_path / "x.yaml"))
    assert run.returncode == 2
    assert run.stderr.strip().splitlines()[-1].startswith("error:") and "not a sysid run" in run.stderr
    assert not (tmp_path / "x.yaml").exists()


def test_identify_refuses_poor_excitation(tmp_path: Path) -> None:
    cfg = experiment_config(tmp_path, "weak.yaml", amplitude=1e-6, spring=0.0, damping=0.0)
    raw = yaml.safe_load(cfg.read_text())
    raw["sim"]["duration"] = 4.0
    cfg.write_text(yaml.safe_dump(raw))
    log = tmp_path / "weak.mcap"
    assert cli("sim", "--config", str(cfg), "--out", str(log)).returncode == 0
    run = cli("identify", str(log), "--out", str(tmp_path / "x.yaml"))
    assert run.returncode == 2 and "excitation too poor" in run.stderr
    assert len(run.stderr.strip().splitlines()) == 2  # the config line, then one error line
