"""Run an offline simulation with the MCAP recorder attached, and summarise it."""

from __future__ import annotations

import math
from pathlib import Path

from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.control.base import Controller
from acrobot_hil.recorder import Recorder, RecorderStats, RunMetadata
from acrobot_hil.sim.offline import SimResult, simulate
from acrobot_hil.sim.record import SimRecorderTap


def run_logged_sim(cfg: AcrobotConfig, controller: Controller, path: Path) -> tuple[SimResult, RecorderStats]:
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = RunMetadata.collect(command="sim", interface=None, channel=None, rate_hz=cfg.sim.control_rate)
    with Recorder.open(path, metadata=meta, config=cfg, declare=SimRecorderTap.topics_for(controller)) as rec:
        result = simulate(cfg, controller, sink=SimRecorderTap(rec, cfg))
    return result, rec.stats


def summary_lines(cfg: AcrobotConfig, r: SimResult) -> list[str]:
    f = r.final
    if cfg.controller.kind == "sysid":  # an identification experiment swings about hanging on purpose
        verdict = "n/a (identification experiment; `acrobot-hil identify` the log)"
    elif r.converged:
        verdict = f"converged to upright, settling time {r.settling_time:.2f} s"
    elif r.diverged:
        verdict = "DIVERGED (state left the simulation envelope)"
    else:
        verdict = f"did NOT converge within {cfg.sim.duration:g} s"
    emu = cfg.emulator
    plant = "emulator.plant" if emu.plant is not None else f"{emu.twin.kind} twin (emulator.twin, docs/twin.md)"
    return [
        f"controller: {cfg.controller.kind}",
        f"true plant: {plant}",
        f"result: {verdict}",
        f"peak |tau_a|: {r.peak_torque:.1f} N·m (limit {cfg.limits.torque:g} N·m)",
        "final state: "
        f"theta_p={math.degrees(f.theta_p):.2f}°, theta_a={math.degrees(f.theta_a):.2f}°, "
        f"omega_p={f.omega_p:.3f} rad/s, omega_a={f.omega_a:.3f} rad/s",
    ]
