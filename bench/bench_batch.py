"""Batch integrator vs the same integrator one case at a time (and scipy solve_ivp), in one run.

Usage: .venv/bin/python bench/bench_batch.py [--json out.json] [--cases 1000] [--duration 0.05]
       [--repeats 3] [--full-sweep/--no-full-sweep]

Candidate: ``simulate_batch`` (fixed-step RK4 at 1 ms, controller sampled at 1 kHz, zero-order
hold) over all cases at once. Baselines, one case at a time with the controller's scalar
``torque``: the like-for-like one, and the ratio the ≥ 50× target refers to, is the scalar loop
of the same integrator (``dynamics.rk4_step`` with ``math``, 1 ms steps, the torque held per
1 ms period): same scheme, same steps, so only the batching differs, and the final states agree
to round-off. Beside it, ``solve_ivp`` (RK45, rtol 1e-6, atol 1e-9) once per 1 ms control period
with the torque held (the same sampled loop, another integrator); and ``solve_ivp`` once per
case with the torque evaluated inside the right-hand side (no hold: cheaper, because RK45 then
takes ~10 ms steps, but a different model). All use the ``lqr`` controller and the section IV
plant, no torque limit. Each figure is the median of ``--repeats`` runs. ``--full-sweep`` also
times the 61×61 × 10 s ROA sweep (target < 120 s).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.control import make_controller
from acrobot_hil.dynamics import AcrobotModel, JointState, accelerations, rk4_step
from acrobot_hil.roa import RoaGrid, roa_settings, run_roa
from acrobot_hil.sim.batch import BatchSettings, simulate_batch


def initial_conditions(n: int, seed: int = 0) -> JointState:
    # Inside the LQR basin (about ±0.75° in θ_p): diverging cases would make solve_ivp crawl.
    rng = np.random.default_rng(seed)
    z = np.zeros(n)
    return JointState(rng.uniform(-0.005, 0.005, n), rng.uniform(-0.01, 0.01, n), z, z.copy())


def run_solve_ivp(cfg: AcrobotConfig, init: JointState, duration: float, zoh: bool) -> np.ndarray:
    """One case at a time. ``zoh``: the same sampled loop as the batch (torque held per 1 ms
    period, one solve_ivp call per period); otherwise the torque is evaluated continuously
    inside the right-hand side (cheaper, but a different model of the loop)."""
    m = AcrobotModel.from_params(cfg.plant)
    ctl = make_controller("lqr", cfg)
    period = 1e-3
    out = np.empty((len(init.theta_p), 4))
    for i in range(len(init.theta_p)):
        ctl.reset()
        y = np.array([float(v[i]) for v in init])
        if zoh:
            for k in range(round(duration / period)):
                tau = ctl.torque(JointState(*(float(v) for v in y)), k * period)

                def held(t: float, x: np.ndarray, tau: float = tau) -> list[float]:
                    ap, aa = accelerations(m, float(x[0]), float(x[1]), float(x[2]), float(x[3]), tau)
                    return [float(x[2]), float(x[3]), ap, aa]

                y = solve_ivp(held, (k * period, (k + 1) * period), y, rtol=1e-6, atol=1e-9).y[:, -1]
            out[i] = y
            continue

        def f(t: float, x: np.ndarray) -> list[float]:
            s = JointState(float(x[0]), float(x[1]), float(x[2]), float(x[3]))
            ap, aa = accelerations(m, s.theta_p, s.theta_a, s.omega_p, s.omega_a, ctl.torque(s, t))
            return [s.omega_p, s.omega_a, ap, aa]

        out[i] = solve_ivp(f, (0.0, duration), y, method="RK45", rtol=1e-6, atol=1e-9).y[:, -1]
    return out


def run_scalar_rk4(cfg: AcrobotConfig, init: JointState, duration: float) -> np.ndarray:
    """One case at a time: the batch's own scheme (RK4, 1 ms, torque held per 1 kHz period) on floats."""
    m = AcrobotModel.from_params(cfg.plant)
    ctl = make_controller("lqr", cfg)
    step = 1e-3
    out = np.empty((len(init.theta_p), 4))
    for i in range(len(init.theta_p)):
        ctl.reset()
        s = JointState(*(float(v[i]) for v in init))
        for k in range(round(duration / step)):
            s = rk4_step(m, s, ctl.torque(s, k * step), step)
        out[i] = s
    return out


def run_batch(cfg: AcrobotConfig, init: JointState, duration: float) -> np.ndarray:
    st = BatchSettings(duration=duration, step=1e-3, control_rate=1000.0)
    res = simulate_batch(cfg.plant, lambda: make_controller("lqr", cfg), init, st)
    return np.stack(res.final, axis=1)


def median_times(
    fns: dict[str, Callable[[], np.ndarray]], repeats: int
) -> dict[str, tuple[float, list[float], np.ndarray]]:
    """Median wall time of each fn over ``repeats``, interleaved so that all see the same machine load."""
    times: dict[str, list[float]] = {k: [] for k in fns}
    last: dict[str, np.ndarray] = {}
    for _ in range(repeats):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            last[name] = fn()
            times[name].append(time.perf_counter() - t0)
    return {k: (statistics.median(v), v, last[k]) for k, v in times.items()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", type=Path, default=None, help="write the results here as JSON")
    ap.add_argument("--cases", type=int, default=1000)
    ap.add_argument("--duration", type=float, default=0.05, help="simulated seconds per case")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--full-sweep", action=argparse.BooleanOptionalAction, default=True)
    args = ap.parse_args(argv)

    cfg = AcrobotConfig()
    if not (1 <= args.cases <= 1_000_000 and 0 < args.duration <= 100 and 1 <= args.repeats <= 100):
        print("error: --cases in [1, 1e6], --duration in (0, 100] s, --repeats in [1, 100]", file=sys.stderr)
        return 2
    init = initial_conditions(args.cases)
    run_batch(cfg, init, args.duration)  # warm-up, untimed: the first call pays one-off set-up
    timed = median_times(
        {
            "rk4": lambda: run_scalar_rk4(cfg, init, args.duration),
            "zoh": lambda: run_solve_ivp(cfg, init, args.duration, True),
            "ivp": lambda: run_solve_ivp(cfg, init, args.duration, False),
            "batch": lambda: run_batch(cfg, init, args.duration),
        },
        args.repeats,
    )
    t_rk4, rk4_runs, y_rk4 = timed["rk4"]
    t_zoh, zoh_runs, y_zoh = timed["zoh"]
    t_ivp, ivp_runs, _ = timed["ivp"]
    t_batch, batch_runs, y_batch = timed["batch"]
    ratio = t_rk4 / t_batch
    ratio_zoh = t_zoh / t_batch
    ratio_cont = t_ivp / t_batch
    diff_rk4 = float(np.max(np.abs(np.asarray(y_rk4) - np.asarray(y_batch))))
    diff = float(np.max(np.abs(np.asarray(y_zoh) - np.asarray(y_batch))))
    print(f"{args.cases} cases × {args.duration:g} s, median of {args.repeats}:")
    print(f"  scalar RK4 one by one, same scheme and steps: {t_rk4:.2f} s -> ratio {ratio:.1f}x (target >= 50x)")
    print(f"  solve_ivp one by one, same 1 kHz zero-order hold: {t_zoh:.2f} s -> ratio {ratio_zoh:.1f}x")
    print(f"  solve_ivp one by one, torque inside the RHS (no hold): {t_ivp:.2f} s -> ratio {ratio_cont:.1f}x")
    print(f"  batch RK4: {t_batch:.3f} s; max |final state difference| vs scalar RK4 {diff_rk4:.2e}, ", end="")
    print(f"vs ZOH solve_ivp {diff:.2e}")
    rows = [
        {
            "metric": f"closed-loop sim, {args.cases} ICs × {args.duration:g} s, 1 kHz ZOH (target ≥ 50×)",
            "value": t_batch,
            "unit": "s",
            "baseline": "the same RK4 as a scalar loop, per case",
            "baseline_value": t_rk4,
            "ratio": ratio,
        },
        {
            "metric": f"closed-loop sim, {args.cases} ICs × {args.duration:g} s, 1 kHz ZOH",
            "value": t_batch,
            "unit": "s",
            "baseline": "solve_ivp per case, per control period",
            "baseline_value": t_zoh,
            "ratio": ratio_zoh,
        },
        {
            "metric": f"closed-loop sim, {args.cases} ICs × {args.duration:g} s",
            "value": t_batch,
            "unit": "s",
            "baseline": "solve_ivp per case, continuous torque (no hold)",
            "baseline_value": t_ivp,
            "ratio": ratio_cont,
        },
    ]
    full: dict[str, object] = {}
    if args.full_sweep:
        grid = RoaGrid.regular(61, 61)
        r = run_roa(cfg, "lqr", grid, roa_settings(cfg, 10.0), 150.0)
        full = {"cases": 61 * 61, "duration_s": 10.0, "wall_s": r.wall_time, "target_s": 120.0}
        print(f"full ROA sweep 61×61 × 10 s (lqr, one process): {r.wall_time:.1f} s (target < 120 s)")
        rows.append(
            {
                "metric": "ROA sweep 61×61 × 10 s (lqr)",
                "value": r.wall_time,
                "unit": "s",
                "baseline": "target",
                "baseline_value": 120.0,
                "ratio": 120.0 / r.wall_time,
            }
        )
    notes = [
        f"median of {args.repeats} interleaved runs; lqr controller, section IV plant, no torque limit",
        f"max |final state difference| batch vs scalar RK4: {diff_rk4:.2e}, vs ZOH solve_ivp: {diff:.2e}",
    ]
    out = {
        "notes": notes,
        "cases": args.cases,
        "duration_s": args.duration,
        "repeats": args.repeats,
        "scalar_rk4_s": {"median": t_rk4, "runs": rk4_runs},
        "solve_ivp_zoh_s": {"median": t_zoh, "runs": zoh_runs},
        "solve_ivp_continuous_s": {"median": t_ivp, "runs": ivp_runs},
        "batch_s": {"median": t_batch, "runs": batch_runs},
        "ratio": ratio,
        "ratio_solve_ivp_zoh": ratio_zoh,
        "ratio_continuous": ratio_cont,
        "target_ratio": 50.0,
        "max_final_difference_scalar_rk4": diff_rk4,
        "max_final_difference": diff,
        "full_sweep": full,
        "rows": rows,
        "load_average": os.getloadavg(),
        "python": sys.version.split()[0],
        "machine": platform.machine(),
    }
    if args.json:
        args.json.write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
