"""Offline simulation of the closed loop."""

from acrobot_hil.dynamics.disturbance import tip_force_at
from acrobot_hil.sim.offline import Sample, SimResult, is_upright, simulate, wrap_angle

__all__ = ["Sample", "SimResult", "is_upright", "simulate", "tip_force_at", "wrap_angle"]
