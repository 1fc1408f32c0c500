"""A fixed linear law tuned on NONLINEAR closed-loop simulations of the study's model levels (scenario design).

Why. ``lqr.design: robust`` scores the LINEAR closed loop; the starts it still loses at ±3 % (l_p 0.97,
l_a 1.03) are lost to the elbow's 30–55° swing, where the plant is no longer linear (docs/controllers.md).
Here the score is the batch integrator's (``sim.batch``): the nonlinear plant, 1 ms steps, the study's
150 N·m, from seeded starts in the study's box, on a TRAINING set of model levels.

What is designed. The study scales the controller's MODEL (one parameter at a time) with the plant nominal,
and a law is a function of its model. So the design variable is four factors z on the LQR gain of whatever
model the controller is given, K(model) = K_lqr(model) ⊙ exp(z); the result is shipped as
``controller.lqr.gain_factors`` (= exp(z)) and applied when the controller is built (no search then). The
study then measures the rule honestly: at its level l_p 0.97 the law is K_lqr(model with l_p × 0.97) ⊙ exp(z).
(An explicit gain in a config would ignore the study's model scaling: every level would be the nominal one.)

Training set (never the study's starts: seed 0 and seed 1 are its test sets): the model and each of m_p,
m_a, l_p, l_a scaled by ``TRAIN_FACTORS``, plus the 16 corners of ±``CORNER`` (1.5 %) in all four, each
from ``TRAIN_STARTS`` starts of ``seeded_starts`` at each of the seeds ``TRAIN_SEEDS``, ``HORIZON`` s. The
plant of every case is the config's plant, as in the study. Cost per case (:func:`case_cost`): the peak
|θ_a| in degrees (capped at 90°: a fall), plus 30 if the case fell (blown up or |θ_a| past 90°) or is not
inside the convergence band at the horizon, else plus the size of the final state in degrees and deg/s;
the cost of a gain is the mean over the cases.
Optimiser: Nelder–Mead on z from ``z0`` (0 = the LQR; deterministic, no random start), each |z| within
log ``GAIN_BOUND``. The module runs two stages: from the LQR on that set, then (``CORNER_MAXITER``
iterations, simplex ``CORNER_STEP``) from stage 1's factors with the box's four corners added to every
model's starts: the same-sign corners are where the test starts stage 1 lost lie (docs/controllers.md).
Exact state (no estimator): the per-case gain is one array operation per step; the
Kalman stage is checked afterwards (docs/controllers.md), not designed against.

    .venv/bin/python -m acrobot_hil.control.scenario_gain --config configs/evidence-150.yaml --out G.yaml
"""

from __future__ import annotations

import argparse
import copy
import itertools
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray
from scipy.optimize import minimize

from acrobot_hil.config.models import AcrobotConfig, PlantParams
from acrobot_hil.control.batch import BatchLaw, wrap_array
from acrobot_hil.control.linearise import upright_linearisation
from acrobot_hil.control.lqr import lqr_gain
from acrobot_hil.dynamics import AcrobotModel, JointState
from acrobot_hil.sim.batch import BatchResult, BatchSettings, CaseParams, simulate_batch

Matrix = NDArray[np.float64]

PARAMS: tuple[str, ...] = ("m_p", "m_a", "l_p", "l_a")
TRAIN_FACTORS = (0.96, 0.97, 0.98, 1.02, 1.03, 1.04)  # one parameter at a time, on the model
CORNER = 0.015  # the 16 corners of ±1.5 % in all four at once (±2 %: the three with l_p short and l_a long all fall)
TRAIN_SEEDS = (2, 3)  # the study's test sets are seed 0 and seed 1
TRAIN_STARTS = 4  # per seed and model
BOX = (math.radians(0.5), math.radians(1.0))  # the study's start box (θ_p, θ_a)
HORIZON = 4.0  # s (the runaway is over within ~1 s; what settles slowly is scored by the final state)
GAIN_BOUND = 3.0  # each factor within ×/÷ this
FALL = math.radians(90.0)
_FALL_COST = 30.0
CORNER_MAXITER = 60  # stage 2: Nelder–Mead iterations with the box corners added to the starts
CORNER_STEP = 0.02  # stage 2's simplex step in log-factor (it starts near an optimum)
_BAND = (math.radians(2.0), 0.1)  # the convergence band (angle, rate), checked at the horizon


@dataclass(frozen=True)
class Scenarios:
    """The training cases: one controller model and one start per case (the plant is the config's)."""

    models: tuple[PlantParams, ...]  # per case
    start: JointState  # arrays, one entry per case


def training_models(model: PlantParams) -> list[PlantParams]:
    """The model; each of m_p, m_a, l_p, l_a scaled by ``TRAIN_FACTORS``; the 16 corners of ±``CORNER``."""
    out = [model]
    for name in PARAMS:
        out += [model.scaled(**{name: f}) for f in TRAIN_FACTORS]
    for signs in itertools.product((1.0 - CORNER, 1.0 + CORNER), repeat=4):
        out.append(model.scaled(**dict(zip(PARAMS, signs, strict=True))))
    return out


def box_corners() -> JointState:
    """The start box's four corners at rest: (θ_p, θ_a) = (+, +), (+, −), (−, +), (−, −) of ``BOX``."""
    p, a = BOX
    z = np.zeros(4)
    return JointState(np.array([p, p, -p, -p]), np.array([a, -a, a, -a]), z, z.copy())


def scenarios(
    model: PlantParams,
    seeds: Sequence[int] = TRAIN_SEEDS,
    starts: int = TRAIN_STARTS,
    models: Sequence[PlantParams] | None = None,
    corners: bool = False,
) -> Scenarios:
    """Every model of ``models`` (default :func:`training_models`) from the same seeded starts (then the
    box's corners, with ``corners``)."""
    from acrobot_hil.robustness.study import seeded_starts

    ms = list(training_models(model) if models is None else models)
    parts = [seeded_starts(starts, s, *BOX) for s in seeds] + ([box_corners()] if corners else [])
    s0 = JointState(*(np.concatenate([np.asarray(p[i]) for p in parts]) for i in range(4)))
    k = len(s0.theta_p)
    per_case = tuple(m for m in ms for _ in range(k))
    return Scenarios(per_case, JointState(*(np.tile(np.asarray(v, dtype=float), len(ms)) for v in s0)))


class GainTable(BatchLaw):
    """u = −K_i x_i with one gain row per case (exact state, angles wrapped as ``lqr`` does)."""

    name = "gain-table"

    def __init__(self, K: Matrix) -> None:
        self.K = np.asarray(K, dtype=float)

    def torque_batch(self, state: JointState, t: float) -> NDArray[np.float64]:
        tp, ta, wp, wa = (np.asarray(v, dtype=float) for v in state)
        k = self.K
        return np.asarray(-(k[:, 0] * wrap_array(tp) + k[:, 1] * wrap_array(ta) + k[:, 2] * wp + k[:, 3] * wa))


def lqr_gains(cfg: AcrobotConfig, models: Sequence[PlantParams]) -> Matrix:
    """The nominal LQR gain (``controller.lqr`` weights) of each model, one row each."""
    w = cfg.controller.lqr
    dt = 1.0 / cfg.sim.control_rate if w.discrete else None
    cache: dict[str, Matrix] = {}
    rows = []
    for m in models:
        key = m.model_dump_json()
        if key not in cache:
            A, B = upright_linearisation(AcrobotModel.from_params(m))
            cache[key] = lqr_gain(np.asarray(A), np.asarray(B), np.diag(w.q), np.array([[w.r]]), dt)[0]
        rows.append(cache[key])
    return np.array(rows)


def rollout(
    cfg: AcrobotConfig, K: Matrix, start: JointState, horizon: float = HORIZON, torque_limit: float = 150.0
) -> BatchResult:
    """The batch integrator's closed loop of :class:`GainTable` ``K`` on the config's plant (the study's
    settings: 1 ms steps at 1 kHz, ``torque_limit``), θ_a recorded every 10 ms."""
    n = len(start.theta_p)
    st = BatchSettings(
        duration=horizon,
        step=1.0 / cfg.sim.control_rate,
        control_rate=cfg.sim.control_rate,
        seed=0,
        chunk_size=10**9,
        record_every=max(1, round(0.01 * cfg.sim.control_rate)),
    )
    cases = CaseParams.uniform(n, cfg.plant, st, torque_limit=torque_limit)
    return simulate_batch(cfg.plant, lambda: GainTable(K), start, st, cases)


def case_cost(res: BatchResult) -> tuple[Matrix, NDArray[np.bool_]]:
    """(per-case cost (module text), per-case lost: fell or outside the band at the horizon), from the raw
    trajectory and final state (nothing clamped but the cap). Lost is its own output: a kept case whose
    swing peaked past 30° costs as much as a lost one with a small swing."""
    ta = res.trajectory[:, :, 1] if res.trajectory.size else np.zeros((1, len(res.blown_up)))
    peak = np.where(res.blown_up, FALL, np.minimum(np.max(np.abs(ta), axis=0), FALL))
    f = res.final
    tp = np.remainder(np.asarray(f.theta_p) + math.pi, 2.0 * math.pi) - math.pi
    ang = np.maximum(np.abs(tp), np.abs(np.asarray(f.theta_a)))
    rate = np.maximum(np.abs(np.asarray(f.omega_p)), np.abs(np.asarray(f.omega_a)))
    fell = res.blown_up | (peak >= FALL) | ~np.isfinite(ang) | (ang > _BAND[0]) | (rate > _BAND[1])
    size = np.where(np.isfinite(ang + rate), np.degrees(np.minimum(ang, FALL) + np.minimum(rate, 10.0)), 90.0)
    return np.asarray(np.degrees(peak) + _FALL_COST * fell + np.where(fell, 0.0, size)), np.asarray(fell)


def gain_cost(
    cfg: AcrobotConfig, base: Matrix, z: Matrix, sc: Scenarios, horizon: float = HORIZON
) -> tuple[float, int]:
    """(cost, cases lost) of the factors exp(``z``) on the per-case LQR gains ``base``."""
    res = rollout(cfg, base * np.exp(np.asarray(z, dtype=float))[None, :], sc.start, horizon)
    c, lost = case_cost(res)
    return float(np.mean(c)), int(np.sum(lost))


def design(
    cfg: AcrobotConfig,
    z0: Sequence[float] = (0.0, 0.0, 0.0, 0.0),
    maxiter: int = 120,
    sc: Scenarios | None = None,
    log: bool = False,
    horizon: float = HORIZON,
    step: float = 0.05,
) -> tuple[Matrix, dict[str, float]]:
    """The factors exp(z) minimising :func:`gain_cost` on the training set, and a summary."""
    sc = scenarios(cfg.controller_model) if sc is None else sc
    base = lqr_gains(cfg, sc.models)
    bound = math.log(GAIN_BOUND)
    t0 = time.perf_counter()
    calls = [0]

    def cost(z: Matrix) -> float:
        over = float(np.sum(np.maximum(0.0, np.abs(z) - bound)))
        if over > 0.0:
            return 1e6 * (1.0 + over)
        calls[0] += 1
        c, lost = gain_cost(cfg, base, z, sc, horizon)
        if log:
            print(f"  {calls[0]:4d} z={np.round(z, 4).tolist()} cost {c:.3f} lost {lost}", flush=True)
        return c

    start = np.asarray(z0, dtype=float)
    c0 = cost(start)
    # Nelder–Mead's default first simplex steps 5 % of each non-zero entry (0.00025 for 0): too small to see
    # the discrete part of the cost, so the simplex is given explicitly (``step`` in each log-factor).
    simplex = np.vstack([start] + [start + step * np.eye(4)[i] for i in range(4)])
    res = minimize(
        cost,
        start,
        method="Nelder-Mead",
        options={"maxiter": maxiter, "initial_simplex": simplex, "xatol": 1e-3, "fatol": 1e-3},
    )
    z = np.asarray(res.x) if float(res.fun) < c0 else start
    if not np.all(np.isfinite(z)):
        raise ValueError("scenario design: the optimiser returned factors that are not finite")
    c1, lost1 = gain_cost(cfg, base, z, sc, horizon)
    _, lost0 = gain_cost(cfg, base, start, sc, horizon)
    summary = {
        "cases": float(len(sc.models)),
        "cost_start": c0,
        "cost": c1,
        "lost_start": float(lost0),
        "lost": float(lost1),
        "evaluations": float(calls[0]),
        "seconds": time.perf_counter() - t0,
    }
    return np.exp(z), summary


def _summary(s: dict[str, float], timing: bool = True) -> str:
    out = (
        f"{s['cases']:.0f} training cases, lost {s['lost_start']:.0f} → {s['lost']:.0f}, "
        f"cost {s['cost_start']:.3f} → {s['cost']:.3f}"
    )
    return out + (f", {s['evaluations']:.0f} evaluations, {s['seconds']:.0f} s" if timing else "")


def config_text(base: dict[str, Any], source: str, factors: Sequence[float], note: str) -> str:
    """``base`` (a config's YAML mapping) with controller.kind lqr and ``factors`` (rounded to 5 decimals, as
    shipped), as YAML with a header naming ``source`` and ``note``."""
    controller = base.setdefault("controller", {})
    if not isinstance(controller, dict):
        raise ValueError(f"{source}: controller is not a mapping")
    lqr = controller.setdefault("lqr", {})
    if not isinstance(lqr, dict):
        raise ValueError(f"{source}: controller.lqr is not a mapping")
    controller["kind"] = "lqr"
    lqr["gain_factors"] = [round(float(v), 5) for v in factors]
    header = (
        f"# {source} with controller.kind lqr and the factors of `python -m acrobot_hil.control.scenario_gain`\n"
        f'# (docs/controllers.md, "Fixed gains against the fine levels"): {note}\n'
    )
    return header + yaml.safe_dump(base, sort_keys=False, allow_unicode=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m acrobot_hil.control.scenario_gain", description=__doc__.splitlines()[0]
    )
    ap.add_argument("--config", type=Path, required=True, help="the config whose controller model is designed for")
    ap.add_argument("--out", type=Path, required=True, help="the config to write (the input with lqr.gain_factors)")
    ap.add_argument("--maxiter", type=int, default=120, help="Nelder–Mead iterations")
    ap.add_argument("--verbose", action="store_true", help="print every evaluation")
    args = ap.parse_args(argv)
    if args.maxiter < 1:
        print("error: --maxiter must be ≥ 1", file=sys.stderr)
        return 2
    from acrobot_hil.config.loader import ConfigError, load_config, parse_config_text, read_config_text

    try:
        cfg = load_config(args.config)
        base: dict[str, Any] = yaml.safe_load(read_config_text(args.config)) or {}
        config_text(copy.deepcopy(base), str(args.config), (1.0, 1.0, 1.0, 1.0), "")  # its shape, before the search
    except (ConfigError, yaml.YAMLError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    if cfg.controller.lqr.design != "nominal":
        print(
            "error: the factors are designed on the nominal LQR gain: set controller.lqr.design: nominal",
            file=sys.stderr,
        )
        return 2
    first, s1 = design(cfg, maxiter=args.maxiter, log=args.verbose)
    first = np.array([float(f"{v:.5f}") for v in first])  # stage 2 starts from stage 1 as it would be written
    print(f"stage 1: factors {', '.join(f'{v:.5f}' for v in first)}; {_summary(s1)}", flush=True)
    factors, s2 = design(
        cfg,
        z0=tuple(float(v) for v in np.log(first)),
        maxiter=CORNER_MAXITER,
        sc=scenarios(cfg.controller_model, corners=True),
        log=args.verbose,
        step=CORNER_STEP,
    )
    note = f"factors {', '.join(f'{v:.5f}' for v in factors)}; stage 2 (with the box corners): {_summary(s2, False)}"
    print(f"{note}; {s2['evaluations']:.0f} evaluations, {s2['seconds']:.0f} s")
    text = config_text(base, str(args.config), [float(v) for v in factors], note)
    try:
        parse_config_text(text, str(args.out))  # what is written must load as a config
        args.out.write_text(text, encoding="utf-8")
    except ConfigError as err:
        print(f"error: {args.out}: the written config would not validate: {err}", file=sys.stderr)
        return 2
    except OSError as err:
        print(f"error: {args.out}: cannot write: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
