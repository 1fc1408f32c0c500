"""`acrobot-hil run --experiment sysid` over the bus on the built-in emulator (lockstep)."""

from __future__ import annotations

import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np

from acrobot_hil.recorder import topics
from acrobot_hil.recorder.columns import read_columns


def cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "acrobot_hil.cli", *args], capture_output=True, text=True, timeout=240)


def test_sysid_run_hangs_excites_and_logs_a_sysid_config(tmp_path: Path) -> None:
    log = tmp_path / "sysid.mcap"
    run = cli("run", "--experiment", "sysid", "--duration", "3", "--no-status", "--out", str(log))
    assert run.returncode == 0, run.stderr
    cols, info = read_columns(log, {topics.STATE: ["theta_p", "theta_a"], topics.COMMAND: ["tau_a"]})
    cfg = info.config()
    assert cfg.controller.kind == "sysid" and cfg.limits.posture == "hanging"
    assert math.isclose(cfg.runtime.duration, 3.0)
    tp = cols[topics.STATE]["theta_p"]
    tp = tp[np.isfinite(tp)]
    # Hanging throughout (|θ_p − π| small), and the elbow was driven.
    assert np.all(np.abs(np.remainder(tp, 2 * math.pi) - math.pi) < 0.6)
    tau = cols[topics.COMMAND]["tau_a"]
    assert np.nanmax(np.abs(tau)) > 5.0
    # The audit measures the angle envelope from hanging too, as the loop did.
    audit = cli("audit", str(log))
    assert audit.returncode == 0, audit.stdout + audit.stderr
    assert re.search(r"passive angle \|theta_p\|\s+PASS", audit.stdout), audit.stdout


def test_sysid_experiment_refuses_a_controller_and_unknown_experiments(tmp_path: Path) -> None:
    for args in (["--experiment", "sysid", "--controller", "lqr"], ["--experiment", "swing"]):
        res = cli("run", *args, "--out", str(tmp_path / "x.mcap"))
        assert res.returncode == 2
        lines = res.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: --")
        assert not (tmp_path / "x.mcap").exists()
