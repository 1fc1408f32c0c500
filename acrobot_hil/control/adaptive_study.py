"""The measurements behind docs/adaptive.md: ``adaptive-lqr`` against fixed laws, and its cost per tick.

``python -m acrobot_hil.control.adaptive_study [--config F] [--param m_p ...] [--factor 0.875 ...] [--starts 8]
[--duration 10] [--torque-limit 150]``: the ±12.5 % model levels, scalar runs (below).

``... --category fine --category "velocity noise" [--controller lqr ...] [--seed 0]``: the robust study
itself (``robustness.study.run_study``, the batch integrator, exactly what ``acrobot-hil robust`` runs) on
only the categories named (and the shared nominal level); ``fine`` names the four "±5 %" model categories.
Prints the starts kept per level, and which starts failed, how.

``... --tick-cost``: CPU time of one ``adaptive-lqr`` tick, replaying the measurements of one seeded 10 s run.

Each level scales one parameter of the CONTROLLER's model (the plant stays the config's, as in
``robustness.study``); each start is one of the robust study's ``seeded_starts`` (seed 0, |θ_p| ≤ 0.5°,
|θ_a| ≤ 1°, at rest); each run is one scalar ``sim.offline.simulate`` (the closed-loop core, with the config's
twin and sensing) and succeeds when it ends converged (``closedloop.success``). Per level it also prints the
largest real part of the eigenvalues of the nominal LQR's linear closed loop on the true plant (Coulomb friction
left out), i.e. how fast the nominal gain diverges. Scalar and slow (about 10-30 s of CPU per 10 s run).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from acrobot_hil.config.emulator import true_plant
from acrobot_hil.config.loader import load_config
from acrobot_hil.config.models import AcrobotConfig, ControllerConfig, InitialState
from acrobot_hil.control.adaptive import AdaptiveLqrController
from acrobot_hil.control.batch import wrap
from acrobot_hil.control.linearise import upright_linearisation, without_coulomb
from acrobot_hil.control.lqr import LqrController
from acrobot_hil.dynamics import AcrobotModel
from acrobot_hil.dynamics.state import JointState
from acrobot_hil.estimation.stage import with_estimator
from acrobot_hil.robustness.report import level_label
from acrobot_hil.robustness.study import Level, StudyResult, default_levels, run_study, seeded_starts
from acrobot_hil.sim.offline import SimResult, simulate
from acrobot_hil.sim.outcome import Outcome

PARAMS = ("m_p", "m_a", "l_p", "l_a")
FACTORS = (0.875, 1.125)
FINE = ("mass m_p ±5 %", "mass m_a ±5 %", "length l_p ±5 %", "length l_a ±5 %")
"""The robust study's fine model categories, which ``--category fine`` stands for."""


def level_config(
    base: AcrobotConfig, name: str, factor: float, start: tuple[float, float], duration: float, torque_limit: float
) -> AcrobotConfig:
    """``base`` with the controller's model's ``name`` × ``factor``, started at rest at ``start`` (rad)."""
    ctl = ControllerConfig(**{**base.controller.__dict__, "kind": "lqr", "model": base.plant.scaled(**{name: factor})})
    init = InitialState(theta_p=start[0], theta_a=start[1])
    sim = base.sim.model_copy(update={"duration": duration, "initial": init})
    limits = base.limits.model_copy(update={"torque": torque_limit})
    return base.model_copy(update={"controller": ctl, "sim": sim, "limits": limits})


def nominal_divergence(cfg: AcrobotConfig) -> float:
    """max Re λ(A − B K) (1/s): the nominal-model LQR on the true plant's upright linearisation."""
    A, B = upright_linearisation(AcrobotModel.from_params(without_coulomb(true_plant(cfg))))
    return float(np.max(np.linalg.eigvals(A - B @ LqrController(cfg).K).real))


def last_second(res: SimResult) -> tuple[float, float]:
    """The largest |θ_p| or |θ_a| (°, θ_p wrapped) and the largest |ω_p| or |ω_a| (rad/s) over a run's last
    second (the window ``closedloop.success`` judges; bands 2° and 0.1 rad/s)."""
    t_end = res.samples[-1].t
    tail = [s.true for s in res.samples if s.t > t_end - 1.0]
    angle = max(max(abs(wrap(x.theta_p)), abs(x.theta_a)) for x in tail)
    rate = max(max(abs(x.omega_p), abs(x.omega_a)) for x in tail)
    return math.degrees(angle), rate


def category_levels(categories: Sequence[str], torque_limit: float) -> list[Level]:
    """The robust study's nominal level, then every level of ``categories`` (``fine`` = the four of ``FINE``),
    in the study's order. ValueError names the valid categories when one is unknown."""
    every = default_levels(torque_limit)
    known = list(dict.fromkeys(lv.category for lv in every))
    wanted = {c for name in categories for c in (FINE if name == "fine" else (name,))}
    unknown = sorted(wanted - set(known))
    if unknown:
        raise ValueError(f"unknown category {unknown[0]!r}; valid: fine, " + ", ".join(repr(c) for c in known))
    return [lv for lv in every if lv.category == "nominal" or lv.category in wanted]


def level_rows(results: Sequence[StudyResult]) -> str:
    """Per level, each law's starts kept (k/n) and, where it lost some, which starts and how they ended."""
    head = "| category | level | " + " | ".join(r.controller for r in results) + " |\n"
    head += "|---|---:|" + "---|" * len(results) + "\n"
    rows = []
    for k, lv in enumerate(results[0].levels):
        name = level_label(lv)
        cells = []
        for r in results:
            ok = r.success[k]
            cell = f"{int(ok.sum())}/{ok.size}"
            if not ok.all() and r.result is not None:
                n = ok.size
                how = r.result.outcome[k * n : (k + 1) * n]
                cell += (
                    " (" + ", ".join(f"#{i} {Outcome(int(how[i])).name.lower()}" for i in range(n) if not ok[i]) + ")"
                )
            cells.append(cell)
        rows.append(f"| {lv.category} | {name} | " + " | ".join(cells) + " |\n")
    return head + "".join(rows)


def tick_cost(cfg: AcrobotConfig, make: Callable[[AcrobotConfig], AdaptiveLqrController], repeats: int = 5) -> float:
    """CPU seconds per ``torque`` call of ``make(cfg)``: the best of ``repeats`` replays of the measurements one
    seeded closed-loop run fed the law (the best, because load on the host only ever adds)."""
    seen: list[tuple[JointState, float]] = []
    simulate(cfg, make(cfg), sink=lambda sample, _law: seen.append((sample.measured, sample.t)))
    best = math.inf
    for _ in range(repeats):
        law = make(cfg)
        law.reset()
        t0 = time.process_time()
        for state, t in seen:
            law.torque(state, t)
        best = min(best, (time.process_time() - t0) / len(seen))
    return best


def _run_categories(a: argparse.Namespace, base: AcrobotConfig) -> int:
    try:
        levels = category_levels(a.category, a.torque_limit)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    results = [
        run_study(
            base,
            kind,
            starts=a.starts,
            seed=a.seed,
            duration=a.duration,
            torque_limit=a.torque_limit,
            levels=levels,
        )
        for kind in a.controller or ["adaptive-lqr"]
    ]
    print(
        f"robust study, {a.config}: {a.starts} starts (seed {a.seed}), {a.duration:g} s, {a.torque_limit:g} N·m",
        flush=True,
    )
    print(level_rows(results), end="", flush=True)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m acrobot_hil.control.adaptive_study", description=__doc__)
    ap.add_argument("--config", type=Path, default=Path("configs/evidence-150.yaml"))
    ap.add_argument("--param", action="append", choices=PARAMS)
    ap.add_argument("--factor", action="append", type=float)
    ap.add_argument("--starts", type=int, default=8)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--torque-limit", type=float, default=150.0)
    ap.add_argument("--category", action="append", help="a robust-study category (repeatable); fine = the four ±5 %%")
    ap.add_argument("--controller", action="append", help="with --category: the laws (default adaptive-lqr)")
    ap.add_argument("--seed", type=int, default=0, help="with --category: the starts' and the noise's seed")
    ap.add_argument("--tick-cost", action="store_true", help="CPU time per adaptive-lqr tick (l_p × 0.875)")
    ap.add_argument(
        "--velocity-noise", type=float, default=0.0, help="scalar runs: Gaussian noise (rad/s) on the measured velocity"
    )
    ap.add_argument("--coulomb", type=float, default=0.0, help="scalar runs: Coulomb friction (N·m) at both joints")
    a = ap.parse_args(argv)
    factors = a.factor or list(FACTORS)
    numbers = [*factors, a.duration, a.torque_limit]
    if not all(math.isfinite(v) and v > 0.0 for v in numbers) or not 1 <= a.starts <= 64 or a.duration > 600.0:
        print(
            "error: factors, duration (≤ 600 s) and torque limit must be finite and > 0, starts 1-64", file=sys.stderr
        )
        return 2
    if a.seed < 0:
        print("error: --seed must be ≥ 0", file=sys.stderr)
        return 2
    if not (math.isfinite(a.velocity_noise) and 0.0 <= a.velocity_noise <= 10.0):
        print("error: --velocity-noise must be finite, 0-10 rad/s", file=sys.stderr)
        return 2
    if not (math.isfinite(a.coulomb) and 0.0 <= a.coulomb <= 100.0):
        print("error: --coulomb must be finite, 0-100 N·m", file=sys.stderr)
        return 2
    try:
        base = load_config(a.config)
    except Exception as exc:  # any unreadable or invalid config is one usage error, never a traceback
        print(f"error: {a.config}: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 2
    if a.controller and not a.category:
        print("error: --controller needs --category", file=sys.stderr)
        return 2
    if a.category:
        return _run_categories(a, base)
    if a.tick_cost:
        s0 = seeded_starts(1, 0, math.radians(0.5), math.radians(1.0))
        cfg = level_config(base, "l_p", 0.875, (float(s0.theta_p[0]), float(s0.theta_a[0])), 10.0, a.torque_limit)
        cost = tick_cost(cfg, AdaptiveLqrController)
        print(f"adaptive-lqr: {cost * 1e3:.4f} ms CPU per tick (best of 5 replays of a 10 s run, l_p × 0.875)")
        return 0
    s0 = seeded_starts(a.starts, 0, math.radians(0.5), math.radians(1.0))
    print(
        "| level | nominal LQR max Re λ (1/s) | lqr | adaptive-lqr | first trusted gain (s) "
        "| adaptive, last 1 s: peak θ (°), peak ω (rad/s) |"
    )
    print("|---|---:|---:|---:|---|---|")
    for name in a.param or list(PARAMS):
        for f in factors:
            ok = {"lqr": 0, "adaptive-lqr": 0}
            first: list[float] = []
            eig = math.nan
            worst = (0.0, 0.0)
            for i in range(a.starts):
                cfg = level_config(
                    base, name, f, (float(s0.theta_p[i]), float(s0.theta_a[i])), a.duration, a.torque_limit
                )
                if a.velocity_noise:
                    cfg = cfg.model_copy(
                        update={"sim": cfg.sim.model_copy(update={"velocity_noise_std": a.velocity_noise})}
                    )
                if a.coulomb:
                    # On the plant only, as the robust study's level (the controller's model was set above).
                    fr = cfg.plant.friction.model_copy(update={"coulomb_p": a.coulomb, "coulomb_a": a.coulomb})
                    cfg = cfg.model_copy(update={"plant": cfg.plant.model_copy(update={"friction": fr})})
                eig = nominal_divergence(cfg)
                # Both behind the config's estimator stage, as make_controller builds every law.
                ok["lqr"] += simulate(cfg, with_estimator(LqrController(cfg), cfg, None)).converged
                law = AdaptiveLqrController(cfg)
                res = simulate(cfg, with_estimator(law, cfg, None))
                ok["adaptive-lqr"] += res.converged
                angle, rate = last_second(res)
                worst = (max(worst[0], angle), max(worst[1], rate))
                if law.first_accepted is not None:
                    first.append(law.first_accepted)
            print(
                f"| {name} × {f:g} | {eig:+.3f} | {ok['lqr']}/{a.starts} | {ok['adaptive-lqr']}/{a.starts} | "
                f"{f'{min(first):.3f}–{max(first):.3f}' if first else '—'} | {worst[0]:.3f}, {worst[1]:.3f} |",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
