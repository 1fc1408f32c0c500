"""Commissioning, end to end over the bus in lockstep: sysid run → identify → balance with the identified model.

A lab's first day on a rig it does not know, with the built-in emulator as the rig: a seeded hidden plant
(every length and mass off the paper's by up to ±20 %, explicit ``emulator.plant``, viscous and Coulomb friction
at both joints) behind the realistic sensing (quantised angles, the drive's differenced velocity, motor lag and
ripple). The three commands of docs/workflow.md, as a user types them:

1. ``acrobot-hil run --experiment sysid --config hidden.yaml`` (hanging, multisine on the elbow, logged);
2. ``acrobot-hil identify sysid.mcap --config hidden.yaml --out identified.yaml``;
3. ``acrobot-hil run --config identified.yaml``: the DEFAULT controller (kapitza on the Kalman estimate, posture
   gains derived from the identified model) from the Fig. 3 start, which must converge (twin-spec part 3), judged
   on the logged ``/acrobot/state`` (what the controller saw) with θ_a unwrapped, and on the emulator's truth.

The seed's plant is one the default law balances from Fig. 3 when it knows the plant (not every ±20 % draw is:
``python -m acrobot_hil.control.evidence seeds`` measures which; docs/workflow.md).
Durations are the shortest that keep the test honest: 12 s of excitation (identification to ~0.5 %), 6 s of
balance (Fig. 3 settles in ~2 s, the criterion is the last second).
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from acrobot_hil.config.loader import load_config
from acrobot_hil.control.evidence import hidden_plant
from acrobot_hil.recorder import topics
from acrobot_hil.recorder.columns import Columns, read_columns

REPO = Path(__file__).resolve().parents[2]
SEED = 4
SYSID_SECONDS = "12"
BALANCE_SECONDS = 6.0
ANGLE, RATE = math.radians(2.0), 0.1


def cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "acrobot_hil.cli", *args], capture_output=True, text=True, timeout=900, cwd=REPO
    )


def last_second(cols: Columns, t_end: float) -> dict[str, float]:
    tail = cols.t >= t_end - 1.0
    get = cols.__getitem__
    tp = np.remainder(get("theta_p")[tail] + math.pi, 2.0 * math.pi) - math.pi
    return {
        "theta_p": float(np.nanmax(np.abs(tp))),
        "theta_a": float(np.nanmax(np.abs(get("theta_a")[tail]))),  # unwrapped: a full elbow turn is a failure
        "omega_p": float(np.nanmax(np.abs(get("omega_p")[tail]))),
        "omega_a": float(np.nanmax(np.abs(get("omega_a")[tail]))),
    }


@pytest.mark.slow
def test_sysid_identify_then_balance_a_hidden_plant_from_fig3(tmp_path: Path) -> None:
    raw = yaml.safe_load((REPO / "configs" / "paper.yaml").read_text())
    truth = hidden_plant(SEED)
    raw["emulator"] = {"plant": truth, "lockstep_sync_timeout_s": 30.0}
    # Generous wall-clock watchdogs: a stall of this shared (CI) machine must not trip a healthy run; the
    # watchdogs have tests of their own (tests/firmware_sim, tests/runtime).
    raw["bus"] = {"heartbeat_consumer_ms": 10000, "sync_timeout_cycles": 10000, "rpdo_timeout_cycles": 10000}
    hidden = tmp_path / "hidden.yaml"
    hidden.write_text(yaml.safe_dump(raw))

    sysid_log = tmp_path / "sysid.mcap"
    run = cli("run", "--experiment", "sysid", "--config", str(hidden), "--duration", SYSID_SECONDS, "--no-status",
              "--out", str(sysid_log))  # fmt: skip
    assert run.returncode == 0, run.stdout + run.stderr

    identified = tmp_path / "identified.yaml"
    ident = cli("identify", str(sysid_log), "--config", str(hidden), "--out", str(identified))
    assert ident.returncode == 0, ident.stdout + ident.stderr
    cfg = load_config(identified)
    for name in ("m_p", "m_a", "l_p", "l_a"):
        assert getattr(cfg.plant, name) == pytest.approx(truth[name], rel=0.01), name
    # The identified model is what the controller gets; the hidden plant stays behind the bus.
    assert cfg.emulator.plant is not None and cfg.emulator.plant.l_a == pytest.approx(truth["l_a"], rel=1e-12)
    assert (
        cfg.controller.kind == "kapitza" and cfg.estimator.kind == "kalman" and cfg.controller.kapitza.posture.derived
    )

    log = tmp_path / "balance.mcap"
    bal = cli("run", "--config", str(identified), "--duration", str(BALANCE_SECONDS), "--no-status", "--out", str(log))
    assert bal.returncode == 0, bal.stdout + bal.stderr
    cols, info = read_columns(
        log,
        {
            topics.STATE: ["theta_p", "theta_a", "omega_p", "omega_a"],
            topics.EMULATOR_TRUTH: ["theta_p", "theta_a", "omega_p", "omega_a"],
        },
    )
    seen, true = cols[topics.STATE], cols[topics.EMULATOR_TRUTH]
    assert info.config().plant == cfg.plant  # the run used the identified model
    t_end = float(seen.t[-1])
    assert t_end >= BALANCE_SECONDS - 0.1, t_end  # ran to the end: no safety stop
    # Started from Fig. 3 (so the test is about balancing, not about holding still).
    assert math.degrees(float(seen["theta_a"][0])) == pytest.approx(-35.0, abs=0.5)
    m = last_second(seen, t_end)
    assert m["theta_p"] <= ANGLE and m["theta_a"] <= ANGLE, m
    assert m["omega_p"] <= RATE and m["omega_a"] <= RATE, m
    mt = last_second(true, float(true.t[-1]))
    assert max(mt.values()) <= RATE, mt  # the truth agrees (angles in rad, rates in rad/s: all ≤ 0.1 here)
