"""The Fig. 3 figures of docs/findings.md, recomputed: the literal law's swing, and which laws recover from where.

    .venv/bin/python bench/evidence/fig3_claims.py            # about two minutes on a loaded 2-core host
    .venv/bin/python bench/evidence/fig3_claims.py --json

Each case is configs/paper.yaml's offline simulation (RK4 at 0.1 ms, 1 kHz zero-order hold,
|τ_a| ≤ 500 N·m), the same one ``acrobot-hil sim`` and ``reproduce`` run: the realistic twin and the
Kalman stage by default (``--config`` another file for the perfect twin). Part 1 follows
``com-pendulum-literal`` (formerly ``kapitza-literal``) from Fig. 3 (θ_p = 10°, θ_a = −35°, at rest)
for 15 s: θ_a's first peak (the first local maximum of the true θ_a after the start), θ_a at 1 s,
the largest |θ_a|, the smallest r_s, the largest |θ_s| and the peak torque over 10 s and 15 s. Part 2 runs each
linear law for 10 s from Fig. 3 and from θ_p = 1°, θ_a = 0, and says whether it converged
(within 2° and 0.1 rad/s of upright at the end, staying there).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from acrobot_hil.config import load_config
from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.control import make_controller
from acrobot_hil.dynamics import AcrobotModel, com_state
from acrobot_hil.sim import simulate

REPO = Path(__file__).resolve().parents[2]
LAWS = ("com-pendulum-literal", "com-pendulum", "lqr", "pfl", "lqr-integral")  # kapitza(-literal): old aliases
STARTS = {"fig3": (10.0, -35.0), "theta_p_1deg": (1.0, 0.0)}


def case(base: AcrobotConfig, kind: str, start_deg: tuple[float, float], duration: float) -> AcrobotConfig:
    data = base.model_dump()
    data["controller"]["kind"] = kind
    data["sim"]["duration"] = duration
    # Resolved configs hold radians; the _deg fields are input-only.
    data["sim"]["initial"] = {"theta_p": math.radians(start_deg[0]), "theta_a": math.radians(start_deg[1])}
    return AcrobotConfig.model_validate(data)


def literal_swing(base: AcrobotConfig) -> dict[str, Any]:
    cfg = case(base, "com-pendulum-literal", STARTS["fig3"], 15.0)
    res = simulate(cfg, make_controller("com-pendulum-literal", cfg))
    a = res.arrays()
    t, ta = a["t"], a["theta_a"]
    com = com_state(AcrobotModel.from_params(cfg.plant), a["theta_p"], ta, a["omega_p"], a["omega_a"], xp=np)
    # First local maximum of θ_a (it starts at −35° at rest and swings up).
    rising = np.flatnonzero((ta[1:-1] >= ta[:-2]) & (ta[1:-1] > ta[2:])) + 1
    k = int(rising[0])
    ten = t < 10.0
    return {
        "first_peak_theta_a_deg": math.degrees(float(ta[k])),
        "first_peak_t_s": float(t[k]),
        "theta_a_at_1s_deg": math.degrees(float(ta[np.searchsorted(t, 1.0)])),
        "max_abs_theta_a_deg_10s": math.degrees(float(np.abs(ta[ten]).max())),
        "max_abs_theta_a_deg_15s": math.degrees(float(np.abs(ta).max())),
        "min_r_s_m_10s": float(com.r_s[ten].min()),
        "min_r_s_m_15s": float(com.r_s.min()),
        "max_abs_theta_s_deg_10s": math.degrees(float(np.abs(com.theta_s[ten]).max())),
        "peak_tau_nm_10s": float(np.abs(a["tau_a"][ten]).max()),
        "peak_tau_nm_15s": float(np.abs(a["tau_a"]).max()),
    }


def recoveries(base: AcrobotConfig) -> dict[str, Any]:
    m = AcrobotModel.from_params(base.plant)
    out: dict[str, Any] = {
        "theta_s_deg": {
            name: math.degrees(float(com_state(m, math.radians(p), math.radians(q), 0.0, 0.0).theta_s))
            for name, (p, q) in STARTS.items()
        }
    }
    for kind in LAWS:
        out[kind] = {}
        for name, start in STARTS.items():
            cfg = case(base, kind, start, 10.0)
            out[kind][name] = simulate(cfg, make_controller(kind, cfg)).converged
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", type=Path, default=REPO / "configs" / "paper.yaml")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    from acrobot_hil.config.loader import ConfigError

    try:
        base = load_config(args.config)
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    result = {"literal_fig3": literal_swing(base), "recovers": recoveries(base)}
    if args.json:
        print(json.dumps(result))
        return 0
    s = result["literal_fig3"]
    print(
        f"com-pendulum-literal from Fig. 3: θ_a first peaks at {s['first_peak_theta_a_deg']:+.1f}° at "
        f"{s['first_peak_t_s']:.3f} s (θ_a at 1 s: {s['theta_a_at_1s_deg']:+.1f}°); max |θ_a| "
        f"{s['max_abs_theta_a_deg_10s']:.1f}° in 10 s, {s['max_abs_theta_a_deg_15s']:.1f}° in 15 s; min r_s "
        f"{s['min_r_s_m_10s']:.3f} m in 10 s, {s['min_r_s_m_15s']:.3f} m in 15 s; max |θ_s| "
        f"{s['max_abs_theta_s_deg_10s']:.2f}° in 10 s; peak |τ_a| {s['peak_tau_nm_10s']:.1f} N·m in 10 s, "
        f"{s['peak_tau_nm_15s']:.1f} N·m in 15 s"
    )
    r = result["recovers"]
    print("θ_s at the start: " + ", ".join(f"{k} {v:.2f}°" for k, v in r["theta_s_deg"].items()))
    print("| controller | " + " | ".join(STARTS) + " |")
    print("|---|" + "---|" * len(STARTS))
    for kind in LAWS:
        print(f"| {kind} | " + " | ".join("converged" if r[kind][n] else "no" for n in STARTS) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
