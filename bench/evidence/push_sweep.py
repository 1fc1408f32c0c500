"""Largest tip push each controller recovers from: the Fig. 4 case with the force scaled.

    .venv/bin/python bench/evidence/push_sweep.py                                  # mpc, lqr-integral, lqr
    .venv/bin/python bench/evidence/push_sweep.py --controllers mpc --twin perfect --forces 5,10,15
    .venv/bin/python bench/evidence/push_sweep.py --controllers mpc --twin perfect --disturbance none
    .venv/bin/python bench/evidence/push_sweep.py --controllers mpc --estimator kalman --accel-noise 0.01 \\
        --disturbance active --tracking                                            # the MPC on the rig (docs/mpc.md)
    .venv/bin/python bench/evidence/push_sweep.py --controllers mpc --estimator kalman --accel-noise 0.01 \\
        --disturbance active --tracking --forces 5 --scale l_p=1.05                # 5 % in l_p (it falls)
    .venv/bin/python bench/evidence/push_sweep.py --controllers mpc --twin perfect --plant twin --forces 5
                                                  # model error and friction alone, exact sensing

Each case is ``--config``'s offline simulation (``acrobot_hil.sim.simulate``: the closed-loop core's true
plant and sensing, RK4 at ``sim.step``, 1 kHz zero-order hold), started upright at rest, with a horizontal
force along +x at the distal tip for ``--push-s`` seconds (Fig. 4: 5 N for 3 s) and |τ_a| ≤ ``--torque-limit``.
``--twin realistic`` (the default, as ``sim`` and ``run``) is the realistic twin: ~1 % model error, friction,
distributed inertia, a rotor, angles quantised to the bus's counts, velocities differenced from them at 1 kHz,
the motor's lag and ripple; ``--twin perfect`` is the model itself with exact sensing (the only plant the MPC
results held on before issue 12). A case recovers if the run CONVERGES by the one criterion
(``acrobot_hil.closedloop.success``): over its last second within 2° and 0.1 rad/s of upright with θ_a taken
UNWRAPPED, so an elbow that made a full turn is a failure. Prints a markdown table: per case the verdict, the
settling time, the peak |τ_a| the controller asked for (before the simulator's clamp), the largest and the final
|θ_a| (unwrapped), how many full elbow turns it made on the way, and the largest |θ̇_a| over the last 2 s.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from acrobot_hil.config import ConfigError, load_config
from acrobot_hil.config.emulator import TwinConfig
from acrobot_hil.config.models import AcrobotConfig, InitialState, TipForce
from acrobot_hil.control import CONTROLLER_KINDS, make_controller
from acrobot_hil.sim import SimResult, simulate

REPO = Path(__file__).resolve().parents[2]
COLUMNS = (
    "controller",
    "push (N)",
    "recovered",
    "settling time (s)",
    "raw peak abs(τ_a) (N·m)",
    "max abs(θ_a) (rad)",
    "final abs(θ_a) (rad)",
    "elbow turns",
    "max abs(θ̇_a) last 2 s (rad/s)",
    "wall (s)",
)


def case_config(
    base: AcrobotConfig,
    kind: str,
    force: float,
    push_s: float,
    limit: float,
    *,
    twin: str | None = None,
    estimator: str | None = None,
    disturbance: str | None = None,
    disturbance_walk: float | None = None,
    accel_noise: float | None = None,
    tracking: bool | None = None,
    plant: str | None = None,
    theta_p0: float = 0.0,
    scale: dict[str, float] | None = None,
    angle_noise_counts: float | None = None,
) -> AcrobotConfig:
    """``base`` with the Fig. 4 push scaled to ``force`` N; the keywords override the config where given."""
    data: dict[str, Any] = base.model_dump()
    data["limits"]["torque"] = limit
    data["controller"]["kind"] = kind
    data["controller"]["mpc"]["solve"] = "inline"  # deterministic: the table reruns bit for bit
    if disturbance is not None:
        data["controller"]["mpc"]["disturbance"] = disturbance
    if tracking is not None:
        data["controller"]["mpc"]["tracking"] = tracking
    if twin is not None:
        data["emulator"]["twin"]["kind"] = twin
    if scale:  # the realistic twin's parameter errors (factors on the model), before --plant builds from them
        data["emulator"]["twin"]["scale"].update(scale)
    if angle_noise_counts is not None:
        data["emulator"]["sensing"]["angle_noise_counts"] = angle_noise_counts
    if plant == "model":  # the true plant is the model: sensing and motor effects alone (with --twin realistic)
        data["emulator"]["plant"] = base.plant.model_dump()
    elif plant == "twin":  # the realistic twin's plant: model error alone (with --twin perfect)
        data["emulator"]["plant"] = TwinConfig.model_validate(data["emulator"]["twin"]).build(base.plant).model_dump()
    if estimator is not None:
        data["estimator"]["kind"] = estimator
    if disturbance_walk is not None:
        data["estimator"]["disturbance_walk"] = disturbance_walk
    if accel_noise is not None:
        data["estimator"]["accel_noise"] = accel_noise
    push = TipForce(t_start=0.0, t_end=push_s, fx=force, fy=0.0)
    start = InitialState(theta_p=theta_p0).model_dump()
    data["sim"].update({"initial": start, "disturbances": [push.model_dump()]})
    return AcrobotConfig.model_validate(data)


def row(kind: str, force: float, res: SimResult, wall: float) -> str:
    """One table row; θ_a as integrated (unwrapped), the torque as the controller returned it."""
    a = res.arrays()
    theta_a = a["theta_a"]
    raw = max((abs(s.tau_raw) for s in res.samples if math.isfinite(s.tau_raw)), default=0.0)
    turns = int(np.nanmax(np.abs(theta_a)) // (2.0 * math.pi)) if theta_a.size else 0
    verdict = "yes" if res.converged else ("diverged" if res.diverged else "no")
    settle = f"{res.settling_time:.2f}" if res.settling_time is not None else "—"
    tail = a["t"] >= a["t"][-1] - 2.0  # how quiet the end is: hunting shows here before the angles
    rate = float(np.nanmax(np.abs(a["omega_a"][tail]))) if theta_a.size else math.nan
    return (
        f"| {kind} | {force:g} | {verdict} | {settle} | {raw:.1f} | {float(np.nanmax(np.abs(theta_a))):.2f} "
        f"| {abs(res.final.theta_a):.3f} | {turns} | {rate:.3f} | {wall:.1f} |"
    )


def _floats(text: str, name: str) -> list[float]:
    try:
        values = [float(f) for f in text.split(",") if f.strip()]
    except ValueError:
        raise SystemExit(f"error: {name} must be numbers, got {text!r}") from None
    if not values or not all(math.isfinite(v) for v in values):
        raise SystemExit(f"error: {name} must be finite numbers, got {text!r}")
    return values


def _scale(text: str | None) -> dict[str, float]:
    """``l_p=1.05,m_a=0.95`` → factors of the realistic twin's parameters (emulator.twin.scale)."""
    out: dict[str, float] = {}
    for item in (text or "").split(","):
        if not item.strip():
            continue
        name, _, value = item.partition("=")
        if name.strip() not in ("l_p", "l_a", "m_p", "m_a"):
            raise SystemExit(f"error: --scale takes l_p, l_a, m_p, m_a, got {name.strip()!r}")
        out[name.strip()] = _floats(value, "--scale")[0]
        if not out[name.strip()] > 0:
            raise SystemExit(f"error: --scale factors must be positive, got {item!r}")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--controllers", default="mpc,lqr-integral,lqr")
    ap.add_argument("--forces", default="1,5,7.5,10", help="push magnitudes (N), comma-separated")
    ap.add_argument("--push-s", type=float, default=3.0, help="push duration (s)")
    ap.add_argument("--theta-p0", type=float, default=0.0, help="initial θ_p (rad); with --forces 0: balance alone")
    ap.add_argument("--torque-limit", type=float, default=150.0, help="|τ_a| bound (N·m)")
    ap.add_argument("--config", type=Path, default=REPO / "configs" / "paper.yaml")
    ap.add_argument("--twin", choices=("realistic", "perfect"), default=None, help="true plant (default: config's)")
    ap.add_argument("--estimator", choices=("none", "kalman"), default=None, help="estimator.kind (default: config's)")
    ap.add_argument("--disturbance-walk", type=float, default=None, help="estimator.disturbance_walk (N·m/√s)")
    ap.add_argument("--accel-noise", type=float, default=None, help="estimator.accel_noise (rad/s² per √Hz)")
    ap.add_argument(
        "--disturbance", choices=("auto", "active", "observer", "none"), default=None, help="controller.mpc.disturbance"
    )
    ap.add_argument("--tracking", action="store_true", default=None, help="controller.mpc.tracking: true")
    ap.add_argument(
        "--plant",
        choices=("model", "twin"),
        default=None,
        help="set emulator.plant: the model itself, or the realistic twin's plant (to separate model error from "
        "sensing: --twin picks the sensing and motor)",
    )
    ap.add_argument("--scale", default=None, help="realistic twin's parameter factors, e.g. l_p=1.05,m_a=0.95")
    ap.add_argument(
        "--angle-noise-counts", type=float, default=None, help="emulator.sensing.angle_noise_counts (std, counts)"
    )
    args = ap.parse_args(argv)
    kinds = [k.strip() for k in args.controllers.split(",") if k.strip()]
    unknown = [k for k in kinds if k not in CONTROLLER_KINDS]
    if unknown:
        print(f"error: unknown controller {unknown[0]!r}; choose from {', '.join(CONTROLLER_KINDS)}", file=sys.stderr)
        return 2
    try:
        forces = _floats(args.forces, "--forces")
        scale = _scale(args.scale)
        if args.angle_noise_counts is not None and not (
            math.isfinite(args.angle_noise_counts) and args.angle_noise_counts >= 0
        ):
            raise SystemExit(f"error: --angle-noise-counts must be a finite number >= 0, got {args.angle_noise_counts}")
        if not (math.isfinite(args.theta_p0) and abs(args.theta_p0) < math.pi):
            raise SystemExit(f"error: --theta-p0 must be a finite angle in (−π, π) rad, got {args.theta_p0}")
        for name in ("push_s", "torque_limit", "disturbance_walk", "accel_noise"):
            v = getattr(args, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise SystemExit(f"error: --{name.replace('_', '-')} must be a positive number, got {v}")
        base = load_config(args.config)
        cases = [
            (
                kind,
                force,
                case_config(
                    base,
                    kind,
                    force,
                    args.push_s,
                    args.torque_limit,
                    twin=args.twin,
                    estimator=args.estimator,
                    disturbance=args.disturbance,
                    disturbance_walk=args.disturbance_walk,
                    accel_noise=args.accel_noise,
                    tracking=args.tracking,
                    plant=args.plant,
                    theta_p0=args.theta_p0,
                    scale=scale,
                    angle_noise_counts=args.angle_noise_counts,
                ),
            )
            for kind in kinds
            for force in forces
        ]
    except SystemExit as exc:
        print(exc, file=sys.stderr)
        return 2
    except (ConfigError, ValueError) as exc:
        print(f"error: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 2
    first = cases[0][2]
    print(
        f"push along +x at the tip for {args.push_s:g} s from θ_p = {args.theta_p0:g} rad at rest, "
        f"|τ_a| <= {args.torque_limit:g} N·m; "
        f"twin {first.emulator.twin.kind}"
        + (f" (emulator.plant: {args.plant})" if args.plant else "")
        + (f", scale {first.emulator.twin.scale.model_dump()}" if scale else "")
        + (f", angle noise {args.angle_noise_counts:g} counts" if args.angle_noise_counts else "")
        + f", estimator {first.estimator.kind}"
        + (
            f" (disturbance_walk {first.estimator.disturbance_walk:g}, accel_noise {first.estimator.accel_noise:g})"
            if first.estimator.kind != "none"
            else ""
        )
        + f"; mpc disturbance {first.controller.mpc.disturbance}, tracking {first.controller.mpc.tracking}"
    )
    print("| " + " | ".join(COLUMNS) + " |")
    print("|---|---:|---|---:|---:|---:|---:|---:|---:|---:|")
    for kind, force, cfg in cases:
        t0 = time.perf_counter()
        res = simulate(cfg, make_controller(kind, cfg))
        print(row(kind, force, res, time.perf_counter() - t0), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
