"""The default controller's measured robustness, rerunnable (the figures of docs/controllers.md).

    .venv/bin/python -m acrobot_hil.control.evidence corners [--config configs/paper.yaml]
    .venv/bin/python -m acrobot_hil.control.evidence levels [--controller kapitza] [--starts 8] [--lqr-design robust]
    .venv/bin/python -m acrobot_hil.control.evidence seeds [--seeds 8]

``corners``: the configured controller (the default: kapitza on the Kalman estimate) from the config's start
(Fig. 3) through ``sim.offline.simulate`` on the realistic twin with each of the 16 corners of ±1 % on
l_p, l_a, m_p, m_a (the twin's other effects kept: CoM short of the tip, link inertias, friction, rotor,
quantised and differenced velocity, motor lag and ripple), the controller built on the nominal model. Prints
each corner's last-second maxima (|θ_p|, |θ_a| unwrapped in degrees, rates in rad/s) and whether it converged
(twin-spec part 3).

``levels``: ``robustness.study.run_study`` with finer model levels (±1, 2, 3, 5 % on each of m_p, m_a, l_p,
l_a, one at a time, on the controller's model), velocity noise (0.01–0.2 rad/s) and Coulomb friction
(0.1–1 N·m at both joints): the success fraction per level and the category scores, as ``acrobot-hil robust``
counts them (the nominal row counts in every category).

``seeds``: which seeded ±20 % hidden plants (the draw of tests/e2e/test_workflow.py: lengths and masses uniform
in ±20 %, viscous and Coulomb friction at both joints) kapitza and lqr balance from the config's start (Fig. 3)
in 5 s when their model is the hidden plant without its friction: the best an identification can give them.
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
from pathlib import Path

import numpy as np

from acrobot_hil.config import AcrobotConfig, load_config

REPO = Path(__file__).resolve().parents[2]
FINE = (0.95, 0.97, 0.98, 0.99, 1.01, 1.02, 1.03, 1.05)


def corners(cfg: AcrobotConfig) -> int:
    from acrobot_hil.control.registry import make_controller
    from acrobot_hil.sim.offline import simulate

    failed = 0
    for f in itertools.product((0.99, 1.01), repeat=4):
        twin = cfg.emulator.twin
        scale = twin.scale.model_copy(update=dict(zip(("l_p", "l_a", "m_p", "m_a"), f, strict=True)))
        emu = cfg.emulator.model_copy(update={"twin": twin.model_copy(update={"scale": scale})})
        c = cfg.model_copy(update={"emulator": emu})
        res = simulate(c, make_controller(c.controller.kind, c))
        a = res.arrays()
        tail = a["t"] >= a["t"][-1] - 1.0
        tp = np.remainder(a["theta_p"][tail] + math.pi, 2.0 * math.pi) - math.pi
        m = [
            math.degrees(float(np.max(np.abs(tp)))),
            math.degrees(float(np.max(np.abs(a["theta_a"][tail])))),
            float(np.max(np.abs(a["omega_p"][tail]))),
            float(np.max(np.abs(a["omega_a"][tail]))),
        ]
        ok = res.converged and m[0] <= 2.0 and m[1] <= 2.0 and m[2] <= 0.1 and m[3] <= 0.1
        failed += not ok
        print(
            f"l_p×{f[0]:g} l_a×{f[1]:g} m_p×{f[2]:g} m_a×{f[3]:g}: last second |θ_p| {m[0]:.2f}°, |θ_a| {m[1]:.2f}°, "
            f"|θ̇_p| {m[2]:.3f}, |θ̇_a| {m[3]:.3f} rad/s, peak {res.peak_torque:.0f} N·m: "
            f"{'converged' if ok else 'FAILED'}",
            flush=True,
        )
    print(f"{16 - failed}/16 corners converged")
    return 0 if failed == 0 else 1


def levels(cfg: AcrobotConfig, controller: str, starts: int, seed: int = 0) -> int:
    from acrobot_hil.robustness.study import Level, run_study

    lv = [Level("nominal", 1.0, "")]
    for name in ("m_p", "m_a", "l_p", "l_a"):
        lv += [Level(name, f, "× nominal", model_scale={name: f}) for f in FINE]
    lv += [Level("velocity noise", s, "rad/s", case={"velocity_noise_std": s}) for s in (0.01, 0.05, 0.1, 0.2)]
    lv += [Level("Coulomb friction", c, "N·m", friction=(0.0, c)) for c in (0.1, 0.25, 0.5, 1.0)]
    r = run_study(cfg, controller, levels=lv, starts=starts, seed=seed)
    for level, row in zip(r.levels, r.success, strict=True):
        print(f"{level.category:18s} {level.value:6g}  {float(np.mean(row)):.2f}")
    print("scores: " + ", ".join(f"{k} {v:.3f}" for k, v in r.category_scores().items()))
    return 0


def hidden_plant(seed: int) -> dict[str, object]:
    """The workflow test's seeded hidden plant (lengths, masses in ±20 % of the paper's; friction)."""
    f = np.random.default_rng([seed, 12]).uniform(0.8, 1.2, 4)
    return {
        "l_p": 0.75 * float(f[0]),
        "l_a": 0.5 * float(f[1]),
        "m_p": 7.0 * float(f[2]),
        "m_a": 8.0 * float(f[3]),
        "g": 9.81,
        "friction": {
            "viscous_p": 0.04,
            "viscous_a": 0.12,
            "coulomb_p": 0.05,
            "coulomb_a": 0.1,
            "coulomb_smoothing": 0.01,
        },
    }


def seeds(cfg: AcrobotConfig, n: int) -> int:
    from acrobot_hil.config.models import Friction, PlantParams
    from acrobot_hil.control.registry import make_controller
    from acrobot_hil.sim.offline import simulate

    wins = {"kapitza": 0, "lqr": 0}
    for seed in range(n):
        truth = PlantParams.model_validate(hidden_plant(seed))
        emu = cfg.emulator.model_copy(update={"plant": truth})
        sim = cfg.sim.model_copy(update={"duration": 5.0})
        c = cfg.model_copy(
            update={"plant": truth.model_copy(update={"friction": Friction()}), "emulator": emu, "sim": sim}
        )
        row = []
        for kind in wins:
            res = simulate(c, make_controller(kind, c))
            wins[kind] += res.converged
            row.append(f"{kind} {'converged' if res.converged else 'no'} (peak {res.peak_torque:.0f} N·m)")
        f = [truth.l_p / 0.75, truth.l_a / 0.5, truth.m_p / 7.0, truth.m_a / 8.0]
        print(f"seed {seed}: factors {', '.join(f'{v:.3f}' for v in f)}: " + "; ".join(row), flush=True)
    print(", ".join(f"{k} {v}/{n}" for k, v in wins.items()))
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m acrobot_hil.control.evidence", description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=("corners", "levels", "seeds"))
    ap.add_argument("--config", type=Path, default=REPO / "configs" / "paper.yaml")
    ap.add_argument("--controller", default=None, help="levels only (default: the config's controller.kind)")
    ap.add_argument("--starts", type=int, default=8, help="levels only: seeded starts per level")
    ap.add_argument("--start-seed", type=int, default=0, help="levels only: the starts' seed (0 = the study's)")
    ap.add_argument("--seeds", type=int, default=8, help="seeds only: how many hidden plants")
    ap.add_argument("--lqr-design", choices=("nominal", "robust"), default=None, help="override controller.lqr.design")
    args = ap.parse_args(argv)
    if args.starts < 1 or args.start_seed < 0 or args.seeds < 1:
        print("error: --starts and --seeds must be ≥ 1 and --start-seed ≥ 0", file=sys.stderr)
        return 2
    from acrobot_hil.config.loader import ConfigError

    try:
        cfg = load_config(args.config)
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    if args.lqr_design is not None:
        lqr = cfg.controller.lqr.model_copy(update={"design": args.lqr_design})
        cfg = cfg.model_copy(update={"controller": cfg.controller.model_copy(update={"lqr": lqr})})
    if args.what == "corners":
        return corners(cfg)
    if args.what == "seeds":
        return seeds(cfg, args.seeds)
    return levels(cfg, args.controller or cfg.controller.kind, args.starts, args.start_seed)


if __name__ == "__main__":
    raise SystemExit(main())
