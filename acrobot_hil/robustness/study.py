"""Robustness study in the style of the double-pendulum benchmarks: one factor at a time.

Each category sweeps one imperfection over a few levels; every level runs the same fixed,
seeded set of starts near upright; a start succeeds when it ends converged (2°, 0.1 rad/s).
A category's score is its fraction of successes over all levels and starts.

All levels of all categories of one controller run as a single batch: imperfections of
the plant or the loop (friction, noise, delay, torque limit, pulses) are per-case arrays of
the batch integrator; those that change the controller (model mismatch, control rate) get
their own controller instance inside a :class:`GroupedController`.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from concurrent.futures import Executor, Future, as_completed
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from acrobot_hil.config.models import AcrobotConfig, ControllerConfig
from acrobot_hil.control import make_controller
from acrobot_hil.control.batch import BatchLaw
from acrobot_hil.dynamics import JointState
from acrobot_hil.sim.batch import BatchResult, BatchSettings, CaseParams, Outcome, simulate_batch

MISMATCH = (0.75, 0.875, 1.125, 1.25)  # the nominal 1.0 level is shared with every category
# What a careful identification leaves (issue 12 section 4: no fixed law survives ±12.5 %, the target is ±3 %).
FINE_MISMATCH = (0.95, 0.97, 0.98, 0.99, 1.01, 1.02, 1.03, 1.05)
ENCODER_COUNTS = 131072  # the drive's counts per revolution (bus.drive_counts_per_rev)
ENCODER_SAMPLE_TIME = 1e-3  # s: the firmware differences positions at 1 kHz


@dataclass(frozen=True)
class Level:
    category: str
    value: float
    unit: str
    model_scale: dict[str, float] = field(default_factory=dict)  # controller-model mismatch
    control_rate: float | None = None
    case: dict[str, Any] = field(default_factory=dict)  # CaseParams.uniform keyword overrides
    friction: tuple[float, float] = (0.0, 0.0)  # (viscous, Coulomb) at both joints of the plant
    note: str = ""  # how the per-level table names the level, when its value alone does not say


MODEL_PARAMS = (("m_p", "mass m_p"), ("m_a", "mass m_a"), ("l_p", "length l_p"), ("l_a", "length l_a"))


def default_levels(torque_limit: float) -> list[Level]:
    """Every category's levels. Today's categories keep today's levels (their scores stay comparable with
    earlier tables); the finer model levels are categories of their own ("mass m_p ±5 %", ...), and the
    velocity from a 131072-count encoder differenced at 1 kHz is one more "velocity noise" level, valued at
    its step size 2π/131072·1000 = 0.048 rad/s (the closed-loop core's ``DifferenceVelocity``, not a
    Gaussian stand-in)."""
    lv: list[Level] = [Level("nominal", 1.0, "")]
    for name, label in MODEL_PARAMS:
        lv += [Level(label, f, "× nominal", model_scale={name: f}) for f in MISMATCH]
    for name, label in MODEL_PARAMS:
        lv += [Level(f"{label} ±5 %", f, "× nominal", model_scale={name: f}) for f in FINE_MISMATCH]
    lv += [Level("viscous friction", v, "N·m·s/rad", friction=(v, 0.0)) for v in (0.05, 0.1, 0.2, 0.5)]
    lv += [Level("Coulomb friction", c, "N·m", friction=(0.0, c)) for c in (0.1, 0.25, 0.5, 1.0)]
    lv += [Level("velocity noise", s, "rad/s", case={"velocity_noise_std": s}) for s in (0.01, 0.05, 0.1, 0.2)]
    lv += [encoder_velocity_level()]
    lv += [Level("torque noise", s, "N·m", case={"torque_noise_std": s}) for s in (1.0, 2.0, 5.0, 10.0)]
    lv += [Level("measurement delay", d, "s", case={"measurement_delay": d}) for d in (0.005, 0.01, 0.015, 0.02)]
    lv += [Level("command delay", d, "s", case={"command_delay": d}) for d in (0.005, 0.01, 0.015, 0.02)]
    lv += [Level("torque limit", u, "N·m", case={"torque_limit": u}) for u in (20.0, 50.0, 100.0, 200.0)]
    lv += [Level("control rate", r, "Hz", control_rate=r) for r in (100.0, 200.0, 500.0)]
    lv += [Level("torque pulses", a, "N·m", case={"pulse_amplitude": a}) for a in (2.0, 5.0, 10.0, 20.0)]
    return lv


def encoder_velocity_level(counts: int = ENCODER_COUNTS, sample_time: float = ENCODER_SAMPLE_TIME) -> Level:
    """Both joints read through a ``counts``-count encoder, velocity its raw difference over ``sample_time``."""
    return Level(
        "velocity noise",
        2.0 * math.pi / (counts * sample_time),
        "rad/s",
        case={"counts_per_rev": counts, "difference_velocity": True},
        note=f"{counts}-count encoder differenced at {1.0 / sample_time:g} Hz",
    )


def seeded_starts(n: int, seed: int, theta_p_max: float, theta_a_max: float) -> JointState:
    """Fixed starts at rest, uniform in ±theta_p_max × ±theta_a_max (rad)."""
    rng = np.random.default_rng([seed, 0x57A2])
    z = np.zeros(n)
    return JointState(rng.uniform(-theta_p_max, theta_p_max, n), rng.uniform(-theta_a_max, theta_a_max, n), z, z)


class GroupedController(BatchLaw):
    """Splits a batch into groups, each with its own controller and, optionally, a slower sample rate.

    A slower group is re-evaluated only every ``1/rate`` s and held in between: a zero-order
    hold at that rate on the integrator's (faster) control grid. A batch law only, not a scalar
    ``Controller``: one state has no group.
    """

    name = "grouped"

    def __init__(self, groups: Sequence[tuple[NDArray[np.int64], BatchLaw, float | None]], n: int) -> None:
        self.groups = list(groups)
        self.n = n
        self._held = np.zeros(n)
        self._due = [0.0] * len(self.groups)

    def reset(self) -> None:
        for _, c, _ in self.groups:
            c.reset()
        self._held = np.zeros(self.n)
        self._due = [0.0] * len(self.groups)

    def torque_batch(self, state: JointState, t: float) -> NDArray[np.float64]:
        for k, (idx, ctrl, rate) in enumerate(self.groups):
            if rate is not None and t < self._due[k] - 1e-9:
                continue
            sub = JointState(*(np.asarray(v)[idx] for v in state))
            self._held[idx] = np.asarray(ctrl.torque_batch(sub, t), dtype=float)
            if rate is not None:
                self._due[k] += 1.0 / rate
        return self._held.copy()


@dataclass
class StudyResult:
    controller: str
    levels: list[Level]
    success: NDArray[np.bool_]  # (levels, starts)
    peak_torque: NDArray[np.float64]
    torque_limit: float = 150.0
    control_rate: float = 1000.0
    result: BatchResult | None = field(default=None, repr=False)  # the raw batch: final states, raw peaks

    def category_scores(self) -> dict[str, float]:
        scores: dict[str, list[bool]] = {}
        nominal = self.success[0]
        for lv, row in zip(self.levels, self.success, strict=True):
            scores.setdefault(lv.category, list(nominal) if lv.category != "nominal" else [])
            scores[lv.category].extend(bool(v) for v in row)
        return {k: float(np.mean(v)) for k, v in scores.items()}


def run_study(
    cfg: AcrobotConfig,
    controller: str,
    *,
    starts: int = 8,
    seed: int = 0,
    duration: float = 10.0,
    torque_limit: float = 150.0,
    theta_p_max: float = math.radians(0.5),
    theta_a_max: float = math.radians(1.0),
    levels: list[Level] | None = None,
    progress: Callable[[float], None] | None = None,
) -> StudyResult:
    levels = default_levels(torque_limit) if levels is None else levels
    settings = BatchSettings(
        duration=duration,
        step=1.0 / cfg.sim.control_rate,
        control_rate=cfg.sim.control_rate,
        seed=seed,
        chunk_size=10**9,
        pulse_count=2,
        pulse_duration=0.1,
        pulse_window=(1.0, max(1.0, duration - 4.0)),
    )
    if any(lv.case.get("difference_velocity") for lv in levels):
        # The encoder level's sample time, on the plant's grid (one control period at the default 1 kHz).
        # (A whole number of plant steps: at another control rate, the nearest one, at least one step.)
        step = settings.step
        settings = replace(settings, velocity_sample_time=step * max(1, round(ENCODER_SAMPLE_TIME / step)))
    s0 = seeded_starts(starts, seed, theta_p_max, theta_a_max)
    n = starts * len(levels)
    init = JointState(*(np.tile(np.asarray(v), len(levels)) for v in s0))
    parts = []
    groups: dict[tuple[tuple[tuple[str, float], ...], float | None], list[int]] = {}
    for k, lv in enumerate(levels):
        kw: dict[str, Any] = {"torque_limit": torque_limit, **lv.case}
        cp = CaseParams.uniform(starts, cfg.plant, settings, **kw)
        if lv.friction != (0.0, 0.0):
            v, c = lv.friction
            cp = CaseParams(
                **{
                    **cp.__dict__,
                    "viscous_p": cp.viscous_p + v,
                    "viscous_a": cp.viscous_a + v,
                    "coulomb_p": cp.coulomb_p + c,
                    "coulomb_a": cp.coulomb_a + c,
                }
            )
        parts.append(cp)
        key = (tuple(sorted(lv.model_scale.items())), lv.control_rate)
        groups.setdefault(key, []).extend(range(k * starts, (k + 1) * starts))
    cases = CaseParams.concat(parts)

    def factory() -> BatchLaw:
        built = []
        for (scale, rate), idx in groups.items():
            model = cfg.controller_model.scaled(**dict(scale)) if scale else None
            ccfg = (
                cfg
                if model is None
                else cfg.model_copy(
                    update={"controller": ControllerConfig(**{**cfg.controller.__dict__, "model": model})}
                )
            )
            # A slower group's law is sampled at its own rate, so a stage with internal dynamics (the Kalman
            # filter's prediction, an observer) must be built for that period, not the batch's 1 kHz.
            period = None if rate is None else 1.0 / rate
            built.append((np.array(idx, dtype=np.int64), make_controller(controller, ccfg, period=period), rate))
        return GroupedController(built, n)

    res = simulate_batch(cfg.plant, factory, init, settings, cases, progress=progress)
    ok = (res.outcome == Outcome.CONVERGED).reshape(len(levels), starts)
    peaks = res.peak_torque.reshape(len(levels), starts)
    return StudyResult(controller, levels, ok, peaks, torque_limit, cfg.sim.control_rate, res)


def run_studies(
    cfg: AcrobotConfig,
    controllers: Sequence[str],
    *,
    starts: int = 8,
    seed: int = 0,
    duration: float = 10.0,
    torque_limit: float = 150.0,
    executor: Executor | None = None,
    progress: Callable[[str, float], None] | None = None,
) -> list[StudyResult]:
    """One :func:`run_study` per controller, in the order given.

    With an ``executor`` each study is one task. A study's batch is never split (its noise is
    one seeded stream over all its cases), so the results are bit-identical to running here;
    ``progress(controller, fraction)`` then reports each study only when it is done.
    """
    if executor is None:
        return [
            run_study(
                cfg,
                kind,
                starts=starts,
                seed=seed,
                duration=duration,
                torque_limit=torque_limit,
                progress=None if progress is None else functools.partial(progress, kind),
            )
            for kind in controllers
        ]
    futures: dict[Future[StudyResult], int] = {
        executor.submit(run_study, cfg, kind, starts=starts, seed=seed, duration=duration, torque_limit=torque_limit): i
        for i, kind in enumerate(controllers)
    }
    out: list[StudyResult | None] = [None] * len(controllers)
    for fut in as_completed(futures):
        i = futures[fut]
        out[i] = fut.result()
        if progress is not None:
            progress(controllers[i], 1.0)
    return [r for r in out if r is not None]
