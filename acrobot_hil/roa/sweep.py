"""Region-of-attraction sweep: a grid of initial postures at rest, simulated as one batch."""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from concurrent.futures import Executor
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.control import make_controller
from acrobot_hil.dynamics import JointState
from acrobot_hil.sim.batch import BatchResult, BatchSettings, CaseParams, simulate_batch


@dataclass(frozen=True)
class RoaGrid:
    """Initial angles (rad): θ_p along rows, θ_a along columns; all rates zero."""

    theta_p: NDArray[np.float64]
    theta_a: NDArray[np.float64]

    @classmethod
    def regular(
        cls, n_p: int = 61, n_a: int = 61, theta_p_max: float = math.pi / 2, theta_a_max: float = math.pi
    ) -> RoaGrid:
        if n_p < 1 or n_a < 1:
            raise ValueError("grid sizes must be at least 1")
        return cls(np.linspace(-theta_p_max, theta_p_max, n_p), np.linspace(-theta_a_max, theta_a_max, n_a))

    @property
    def shape(self) -> tuple[int, int]:
        return len(self.theta_p), len(self.theta_a)

    def initial_states(self) -> JointState:
        tp, ta = np.meshgrid(self.theta_p, self.theta_a, indexing="ij")
        z = np.zeros(tp.size)
        return JointState(tp.ravel(), ta.ravel(), z, z.copy())


@dataclass
class RoaResult:
    controller: str
    grid: RoaGrid
    settings: BatchSettings
    torque_limit: float | None
    result: BatchResult
    wall_time: float = 0.0

    def outcome_map(self) -> NDArray[np.int8]:
        return self.result.outcome.reshape(self.grid.shape)


def roa_settings(cfg: AcrobotConfig, duration: float = 10.0, step: float | None = None) -> BatchSettings:
    """Batch settings from the config's sim section; the plant step defaults to one control period.

    One RK4 step per 1 kHz control period is accurate for this plant (its open-loop poles
    are below 10 rad/s), and it is what makes a 61×61 × 10 s sweep take seconds.
    """
    dt = 1.0 / cfg.sim.control_rate if step is None else step
    return BatchSettings(duration=duration, step=dt, control_rate=cfg.sim.control_rate, seed=cfg.sim.seed)


def run_roa(
    cfg: AcrobotConfig,
    controller: str,
    grid: RoaGrid,
    settings: BatchSettings,
    torque_limit: float | None,
    *,
    executor: Executor | None = None,
    progress: Callable[[float], None] | None = None,
) -> RoaResult:
    import time

    init = grid.initial_states()
    n = len(init.theta_p)
    cases = CaseParams.uniform(n, cfg.plant, settings, torque_limit=torque_limit)
    factory = functools.partial(make_controller, controller, cfg)
    t0 = time.perf_counter()
    res = simulate_batch(cfg.plant, factory, init, settings, cases, executor=executor, progress=progress)
    return RoaResult(controller, grid, settings, torque_limit, res, time.perf_counter() - t0)
