"""The "none" controller: τ_a = 0 (passive plant; baselines, drop tests)."""

from __future__ import annotations

import numpy as np

from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.control.batch import BatchController
from acrobot_hil.dynamics.state import JointState


class ZeroController(BatchController):
    name = "none"

    def __init__(self, cfg: AcrobotConfig | None = None) -> None:
        pass

    def torque(self, state: JointState, t: float) -> float:
        return 0.0

    def torque_batch(self, state: JointState, t: float) -> np.ndarray:
        return np.zeros(np.shape(np.asarray(state[0], dtype=float)))
