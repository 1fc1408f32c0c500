"""Tip-force disturbance schedules, shared by the offline simulator and the emulator's plant."""

from __future__ import annotations

from acrobot_hil.config.models import TipForce


def tip_force_at(schedule: tuple[TipForce, ...], t: float) -> tuple[float, float]:
    """Total Cartesian tip force (N) at time ``t`` (s); each entry acts on [t_start, t_end)."""
    fx = fy = 0.0
    for f in schedule:
        if f.t_start <= t < f.t_end:
            fx += f.fx
            fy += f.fy
    return fx, fy
