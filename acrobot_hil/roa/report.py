"""ROA outputs: CSV (one row per case), PNG map, and a JSON-able summary."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import numpy as np

from acrobot_hil.roa.sweep import RoaResult
from acrobot_hil.sim.batch import Outcome


def summary(r: RoaResult) -> dict[str, Any]:
    res = r.result
    frac = res.fractions()
    peaks = res.peak_torque
    conv = peaks[res.outcome == Outcome.CONVERGED]

    def pct(a: np.ndarray) -> dict[str, float] | None:
        if a.size == 0:
            return None
        q = np.percentile(a, [50, 90, 99, 100])
        return {"p50": float(q[0]), "p90": float(q[1]), "p99": float(q[2]), "max": float(q[3])}

    return {
        "controller": r.controller,
        "grid": list(r.grid.shape),
        "theta_p_range_deg": [math.degrees(r.grid.theta_p[0]), math.degrees(r.grid.theta_p[-1])],
        "theta_a_range_deg": [math.degrees(r.grid.theta_a[0]), math.degrees(r.grid.theta_a[-1])],
        "duration_s": r.settings.duration,
        "step_s": r.settings.step,
        "control_rate_hz": r.settings.control_rate,
        "torque_limit_nm": r.torque_limit,
        "cases": len(res),
        "fractions": frac,
        "peak_torque_nm_all": pct(peaks),
        "peak_torque_nm_converged": pct(conv),
        "wall_time_s": r.wall_time,
    }


def write_csv(r: RoaResult, path: Path) -> None:
    res = r.result
    init = r.grid.initial_states()
    with path.open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(
            [
                "theta_p0_rad",
                "theta_a0_rad",
                "outcome",
                "peak_torque_nm",
                "peak_torque_raw_nm",
                "theta_p_end_rad",
                "theta_a_end_rad",
                "omega_p_end_rad_s",
                "omega_a_end_rad_s",
            ]
        )
        for i in range(len(res)):
            w.writerow(
                [
                    f"{init.theta_p[i]:.6f}",
                    f"{init.theta_a[i]:.6f}",
                    Outcome(int(res.outcome[i])).name.lower(),
                    f"{res.peak_torque[i]:.3f}",
                    f"{res.peak_torque_raw[i]:.3f}",
                    *(f"{float(v[i]):.6f}" for v in res.final),
                ]
            )


def plot_map(r: RoaResult, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Rectangle

    fig, ax = plt.subplots(figsize=(6.4, 4.8), dpi=110)
    colours = ["#2ca02c", "#d62728", "#1f77b4"]
    cmap = ListedColormap(colours)
    tp, ta = np.degrees(r.grid.theta_p), np.degrees(r.grid.theta_a)
    ax.pcolormesh(ta, tp, r.outcome_map(), cmap=cmap, vmin=-0.5, vmax=2.5, shading="nearest")
    frac = r.result.fractions()
    lim = "none" if r.torque_limit is None or math.isinf(r.torque_limit) else f"{r.torque_limit:g} N·m"
    ax.set_title(
        f"{r.controller}: converged {frac['converged']:.1%}, diverged {frac['diverged']:.1%}, "
        f"helicopter {frac['helicopter']:.1%}\n|τ_a| limit {lim}, {r.settings.duration:g} s",
        fontsize=9,
    )
    ax.set_xlabel("initial θ_a (deg)")
    ax.set_ylabel("initial θ_p (deg)")
    handles = [Rectangle((0, 0), 1, 1, color=c) for c in colours]
    ax.legend(handles, ["converged", "diverged", "helicopter"], loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
