"""Largest tip push each controller recovers from: the Fig. 4 case with the force scaled.

    .venv/bin/python bench/evidence/push_sweep.py                       # mpc, lqr-integral, lqr
    .venv/bin/python bench/evidence/push_sweep.py --controllers mpc --forces 5,10,15,20

Each case is configs/paper.yaml's offline simulation (RK4 at 0.1 ms, 1 kHz zero-order hold),
started upright at rest, with a horizontal force along +x at the distal tip for ``--push-s``
seconds (Fig. 4: 5 N for 3 s) and |τ_a| ≤ ``--torque-limit``. A case recovers if the run ends
converged (within 2° and 0.1 rad/s of upright, angles modulo 2π). Prints a markdown table:
per case, converged or not, settling time, peak |τ_a| and the largest |θ_a| on the way.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from acrobot_hil.config import load_config
from acrobot_hil.config.models import AcrobotConfig, InitialState, TipForce
from acrobot_hil.control import CONTROLLER_KINDS, make_controller
from acrobot_hil.sim import simulate

REPO = Path(__file__).resolve().parents[2]


def case_config(base: AcrobotConfig, kind: str, force: float, push_s: float, limit: float) -> AcrobotConfig:
    data = base.model_dump()
    data["limits"]["torque"] = limit
    data["controller"]["kind"] = kind
    push = TipForce(t_start=0.0, t_end=push_s, fx=force, fy=0.0)
    data["sim"].update({"initial": InitialState().model_dump(), "disturbances": [push.model_dump()]})
    return AcrobotConfig.model_validate(data)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--controllers", default="mpc,lqr-integral,lqr")
    ap.add_argument("--forces", default="1,5,7.5,10", help="push magnitudes (N), comma-separated")
    ap.add_argument("--push-s", type=float, default=3.0, help="push duration (s)")
    ap.add_argument("--torque-limit", type=float, default=150.0, help="|τ_a| bound (N·m)")
    ap.add_argument("--config", type=Path, default=REPO / "configs" / "paper.yaml")
    args = ap.parse_args(argv)
    kinds = [k.strip() for k in args.controllers.split(",") if k.strip()]
    unknown = [k for k in kinds if k not in CONTROLLER_KINDS]
    if unknown:
        print(f"error: unknown controller {unknown[0]!r}; choose from {', '.join(CONTROLLER_KINDS)}", file=sys.stderr)
        return 2
    try:
        forces = [float(f) for f in args.forces.split(",") if f.strip()]
    except ValueError:
        print(f"error: --forces must be numbers, got {args.forces!r}", file=sys.stderr)
        return 2
    base = load_config(args.config)
    print(f"push along +x at the tip for {args.push_s:g} s from upright, |τ_a| <= {args.torque_limit:g} N·m")
    columns = ("controller", "push (N)", "recovered", "settling time (s)", "peak abs(τ_a) (N·m)", "max abs(θ_a) (rad)")
    print("| " + " | ".join((*columns, "wall (s)")) + " |")
    print("|---|---:|---|---:|---:|---:|---:|")
    for kind in kinds:
        for force in forces:
            cfg = case_config(base, kind, force, args.push_s, args.torque_limit)
            t0 = time.perf_counter()
            res = simulate(cfg, make_controller(kind, cfg))
            wall = time.perf_counter() - t0
            a = res.arrays()
            verdict = "yes" if res.converged else ("diverged" if res.diverged else "no")
            settle = f"{res.settling_time:.2f}" if res.settling_time is not None else "—"
            theta_a = float(np.nanmax(np.abs(a["theta_a"])))
            print(
                f"| {kind} | {force:g} | {verdict} | {settle} | {res.peak_torque:.1f} | {theta_a:.2f} | {wall:.1f} |",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
