"""The Fig. 4 push (5 N at the tip, upright start) over the bus.

The emulator's true plant applies the scenario's tip forces (``emulator.disturbances``, by
default ``sim.disturbances``) on its own clock, sub-step by sub-step as the offline simulator
does. The controller side is unaware of the force; the test checks that the on-bus trajectory
is the bus model's with the same force, bit for bit, and that the push visibly moved the Acrobot.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from rt_helpers import perfect_paper_config, run

from acrobot_hil.cia.scaling import Scaling
from acrobot_hil.config import AcrobotConfig
from acrobot_hil.control import make_controller
from acrobot_hil.dynamics import AcrobotModel, JointState, rk4_step
from acrobot_hil.sim import tip_force_at
from acrobot_hil.sim.paper import FIG4_FORCE

DURATION = 1.0


def _reference(cfg: AcrobotConfig, cycles: int) -> np.ndarray:
    sc = Scaling.from_bus(cfg.bus)
    model = AcrobotModel.from_params(cfg.plant)
    ctrl = make_controller(cfg.controller.kind, cfg)
    T, h = cfg.bus.cycle_period, cfg.sim.step
    n = round(T / h)
    x, applied, t = JointState(0.0, 0.0, 0.0, 0.0), 0.0, 0.0
    out = []
    for k in range(cycles):
        seen = JointState(
            sc.encoder_counts_to_rad(sc.rad_to_encoder_counts(x.theta_p)),
            sc.drive_counts_to_rad(sc.rad_to_drive_counts(x.theta_a)),
            sc.encoder_speed_to_rad_s(sc.rad_s_to_encoder_speed(x.omega_p)),
            sc.drive_velocity_to_rad_s(sc.rad_s_to_drive_velocity(x.omega_a)),
        )
        tau = max(-cfg.limits.torque, min(cfg.limits.torque, ctrl.torque(seen, k * T)))
        out.append(list(x))
        for j in range(n):
            fx, fy = tip_force_at(cfg.sim.disturbances, t + j * (T / n))
            x = rk4_step(model, x, applied, T / n, fx, fy)
        t += T
        applied = sc.permille_to_torque(sc.torque_to_permille(tau))
    return np.array(out)


def test_fig4_push_over_the_bus(tmp_path: Path) -> None:
    cfg = perfect_paper_config(runtime={"duration": DURATION})
    sim: dict[str, Any] = {"initial": {"theta_p": 0.0, "theta_a": 0.0}, "disturbances": [FIG4_FORCE.model_dump()]}
    cfg = cfg.model_validate({**cfg.model_dump(), "sim": {**cfg.sim.model_dump(), **sim}})
    out, logs = run(cfg, tmp_path / "run.mcap")
    assert out.exit_code == 0, out.message
    n = round(DURATION * cfg.bus.cycle_rate)
    truth = np.array([[m[k] for k in ("theta_p", "theta_a", "omega_p", "omega_a")] for _, m in logs["/emulator/truth"]])
    ref = _reference(cfg, n)
    np.testing.assert_allclose(truth[:n], ref, rtol=0, atol=1e-12)
    # The push moved the Acrobot off the upright (it starts exactly there), and the law answered it.
    assert np.abs(truth[:n, 0]).max() > 1e-3
    assert max(abs(m["tau_a"]) for _, m in logs["/acrobot/command"]) > 1.0
