"""The Fig. 4 push (5 N at the tip, upright start) over the bus, on the default config.

The emulator's true plant (the realistic twin) applies the scenario's tip forces (``emulator.disturbances``,
by default ``sim.disturbances``) on its own clock, sub-step by sub-step as the closed-loop core does. The
controller side (the Kalman stage and the default law) is unaware of the force; the test checks that the
on-bus trajectory is the bus model's (``rt_bus_model``, on the core) with the same force, bit for bit, that
the same reference without the push differs, and that the push visibly moved the Acrobot.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from rt_bus_model import bus_reference
from rt_helpers import paper_config, run

from acrobot_hil.config import AcrobotConfig
from acrobot_hil.recorder import topics
from acrobot_hil.sim.paper import FIG4_FORCE

DURATION = 1.0


def _reference(cfg: AcrobotConfig, cycles: int) -> np.ndarray:
    """The true state at SYNC k < cycles of the lockstep bus run of ``cfg`` (tests/runtime/test_mpc_service.py
    compares its MPC runs with it)."""
    return bus_reference(cfg, cycles).truth


def test_fig4_push_over_the_bus(tmp_path: Path) -> None:
    cfg = paper_config(runtime={"duration": DURATION})
    assert cfg.emulator.twin.kind == "realistic" and cfg.estimator.kind == "kalman"
    sim: dict[str, Any] = {"initial": {"theta_p": 0.0, "theta_a": 0.0}, "disturbances": [FIG4_FORCE.model_dump()]}
    cfg = cfg.model_validate({**cfg.model_dump(), "sim": {**cfg.sim.model_dump(), **sim}})
    out, logs = run(cfg, tmp_path / "run.mcap")
    assert out.exit_code == 0, out.message
    n = round(DURATION * cfg.bus.cycle_rate)
    truth = np.array(
        [[m[k] for k in ("theta_p", "theta_a", "omega_p", "omega_a")] for _, m in logs[topics.EMULATOR_TRUTH]]
    )
    ref = bus_reference(cfg, n)
    np.testing.assert_allclose(truth[:n], ref.truth, rtol=0, atol=1e-12)
    applied = np.array([m["tau_applied"] for _, m in logs[topics.EMULATOR_TRUTH]][:n])
    np.testing.assert_allclose(applied, ref.tau_applied, rtol=0, atol=1e-12)
    # The push is what the reference models, not a coincidence: without it the model ends elsewhere.
    calm = bus_reference(
        cfg.model_validate({**cfg.model_dump(), "sim": {**cfg.sim.model_dump(), "disturbances": []}}), n
    )
    assert np.abs(calm.truth[:, 0] - truth[:n, 0]).max() > 1e-3
    # The push moved the Acrobot off the upright (it starts exactly there), and the law answered it.
    assert np.abs(truth[:n, 0]).max() > 1e-3
    assert max(abs(m["tau_a"]) for _, m in logs[topics.COMMAND]) > 1.0
