"""Controller evaluation cost: can one evaluation fit easily in a 1 kHz loop?

Usage: .venv/bin/python bench/bench_control.py [--json out.json] [--rounds N]

Every method is timed in the same run, interleaved round by round, on the same seeded
states; each round times a block of calls with perf_counter_ns and the reported figure is the
median per-call time over rounds (µs). The paper's law's baseline is like for like: the same
law written term by term as printed (:func:`kapitza_terms_math`, a transliteration of
``kapitza_law.terms`` onto floats with ``math``), against the hot path ``kapitza_torque``,
whose algebra is simplified by the identities P ≡ 1, C_pxs − C_pyc ≡ 0 and closed forms of A
and O. Both are checked to give the same torque on the benchmark's states before timing. LQR
and PFL are already scalar ``math``; they, and the paper's law, are also set beside the 20 µs
target. "per state, N=4096" is the numpy twin on a batch, beside the same numpy code on one
state.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.control import KapitzaController, KapitzaLiteralController, make_controller
from acrobot_hil.control.batch import wrap
from acrobot_hil.control.kapitza_law import KapitzaLaw
from acrobot_hil.dynamics import AcrobotModel, JointState, bias, com_state, mass_matrix, rk4_step
from acrobot_hil.dynamics.model import friction_torques

BLOCK = 64
BATCH = 4096
NUMPY_BLOCK = 16  # the numpy path is ~30x slower: fewer calls per block keep rounds short
TARGET_US = 20.0
RK4 = "rk4_step, one 0.1 ms step (scalar math)"
# (candidate, its baseline, what the baseline is): the rows of the results table.
PAIRS = (
    ("kapitza fast (scalar math)", "kapitza term by term (scalar math)", "same law term by term, scalar math"),
    (
        "kapitza-literal fast",
        "kapitza-literal term by term (scalar math)",
        "same law term by term, scalar math",
    ),
    (f"kapitza numpy, per state, N={BATCH}", "kapitza numpy (1 state)", "same numpy code, 1 state per call"),
)
TARGETED = ("kapitza fast (scalar math)", "kapitza-literal fast", "lqr", "pfl")


def kapitza_terms_math(law: KapitzaLaw, tp: float, ta: float, wp: float, wa: float) -> float:
    """τ_a of eqs 6–28 term by term as ``kapitza_law.terms`` writes them, on floats with ``math``."""
    m = law.model
    ms = m.total_mass
    mm = mass_matrix(m, ta)
    b = bias(m, tp, ta, wp, wa)
    b_p, b_a = b.b_p, b.b_a
    if m.has_friction:
        f_p, f_a = friction_torques(m, wp, wa)
        b_p, b_a = b_p + f_p, b_a + f_a
    M_pp, M_pa, M_aa = mm.m_pp, mm.m_pa, mm.m_aa
    B_a = -b_a / M_aa
    B_p = -b_p / M_pp
    M_p = -M_pa / M_pp
    k_p = (m.m_p * m.lc_p + m.m_a * m.l_p) / ms
    k_a = m.m_a * m.lc_a / ms
    q, wq = tp + ta, wp + wa
    x = -k_p * math.sin(tp) - k_a * math.sin(q)
    y = k_p * math.cos(tp) + k_a * math.cos(q)
    J_xp = -k_p * math.cos(tp) - k_a * math.cos(q)
    J_xa = -k_a * math.cos(q)
    J_yp = -k_p * math.sin(tp) - k_a * math.sin(q)
    J_ya = -k_a * math.sin(q)
    xd = J_xp * wp + J_xa * wa
    yd = J_yp * wp + J_ya * wa
    xdd0 = k_p * math.sin(tp) * wp**2 + k_a * math.sin(q) * wq**2
    ydd0 = -k_p * math.cos(tp) * wp**2 - k_a * math.cos(q) * wq**2
    com = com_state(m, tp, ta, wp, wa)
    theta_s, r_s, omega_s, r_dot = com.theta_s, com.r_s, com.omega_s, com.r_dot
    r2 = x * x + y * y
    A = (x * J_ya - J_xa * y) / r2
    P = (x * J_yp - J_xp * y) / r2
    O = (2.0 * (x * xd + y * yd) * (-x * yd + xd * y) + (x * ydd0 - xdd0 * y) * r2) / (r2 * r2)  # noqa: E741
    if law.full_virtual_force:
        det = M_pp * M_aa - M_pa * M_pa
        C_afx = (M_pp * J_xa - M_pa * J_xp) / det
        C_afy = (M_pp * J_ya - M_pa * J_yp) / det
        C_pfx = (M_aa * J_xp - M_pa * J_xa) / det
        C_pfy = (M_aa * J_yp - M_pa * J_ya) / det
    else:
        C_afx = J_xa / M_aa
        C_afy = J_ya / M_aa
        C_pfx = J_xp / M_pp
        C_pfy = J_yp / M_pp
    s_s, c_s = math.sin(theta_s), math.cos(theta_s)
    G = ms * m.g * c_s + law.centripetal_sign * ms * r_s * omega_s**2
    posture = law.posture_k_a * wrap(ta) + law.posture_d_a * wa + law.posture_k_p * wrap(tp)
    posture = posture + law.posture_d_p * wp
    theta_sdes = law.theta_des + min(max(posture, -law.posture_limit), law.posture_limit)
    T_s = -law.k_p_theta * (theta_s - theta_sdes) - law.k_d_theta * omega_s
    R_s = -law.k_p_r * (r_s - law.r_des) - law.k_d_r * r_dot
    grav = ms * m.g * math.sin(theta_s) * (r_s if law.gravity_torque else 1.0)
    E = grav + law.coriolis_factor * ms * r_s * omega_s * r_dot
    I_s = ms * r_s**2 if law.point_mass_inertia else 1.0
    C_axs, C_ayc = C_afx * s_s, C_afy * c_s
    C_pxs, C_pyc = C_pfx * s_s, C_pfy * c_s
    C_AP = A * (C_axs - C_ayc) + P * (C_pxs - C_pyc)
    B_AP = A * B_a + P * B_p
    denominator = A + M_p * P
    theta_a_ddot = ((E + T_s) / I_s + (R_s + G) * C_AP - B_AP - O) / denominator
    return float(M_aa * theta_a_ddot + M_pa * (-M_pa * theta_a_ddot / M_pp - b_p / M_pp) + b_a)


def table_rows(result: dict[str, Any]) -> list[dict[str, Any]]:
    """Rows beside a baseline or the target; ratio = baseline ÷ candidate (> 1: candidate faster)."""
    med = result["median_us"]
    rows = []
    for cand, base, label in PAIRS:
        if cand in med and base in med:
            rows.append(
                {
                    "metric": f"{cand}, per evaluation",
                    "value": med[cand],
                    "unit": "µs",
                    "baseline": label,
                    "baseline_value": med[base],
                    "ratio": med[base] / med[cand],
                }
            )
    for cand in TARGETED:
        if cand in med:
            rows.append(
                {
                    "metric": f"{cand}, per evaluation",
                    "value": med[cand],
                    "unit": "µs",
                    "baseline": "target",
                    "baseline_value": TARGET_US,
                    "ratio": TARGET_US / med[cand],
                }
            )
    return rows


def _block_timer(fn: Callable[[JointState], object], states: list[JointState]) -> Callable[[], float]:
    def run() -> float:
        t0 = time.perf_counter_ns()
        for s in states:
            fn(s)
        return (time.perf_counter_ns() - t0) / len(states) / 1e3

    return run


def agreement(law: KapitzaLaw, fast: Callable[[JointState], float], states: list[JointState]) -> float:
    """Largest |τ_fast − τ_term-by-term| over ``states`` (N·m): both must be the same law."""
    return max(abs(fast(s) - kapitza_terms_math(law, *s)) for s in states)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", type=Path, default=None, help="write the results here as JSON")
    ap.add_argument("--rounds", type=int, default=300, help="timed rounds per method (default 300)")
    args = ap.parse_args(argv)
    if not 1 <= args.rounds <= 1_000_000:
        print("error: --rounds must be in [1, 1000000]", file=sys.stderr)
        return 2

    cfg = AcrobotConfig()
    rng = np.random.default_rng(0)
    raw = np.vstack([rng.uniform(-0.6, 0.6, (2, BLOCK)), rng.uniform(-2.0, 2.0, (2, BLOCK))])
    states = [JointState(*(float(v) for v in raw[:, i])) for i in range(BLOCK)]
    single = [JointState(*(np.array([v]) for v in raw[:, i])) for i in range(BLOCK)]
    big = np.vstack([rng.uniform(-0.6, 0.6, (2, BATCH)), rng.uniform(-2.0, 2.0, (2, BATCH))])
    batch = JointState(*big)

    model = AcrobotModel.from_params(cfg.plant)
    kap = KapitzaController(cfg)
    lit = KapitzaLiteralController(cfg)
    lqr = make_controller("lqr", cfg)
    pfl = make_controller("pfl", cfg)
    # Like for like only if both compute the same torque: checked on the timed states, not assumed.
    diffs = {
        "kapitza": agreement(kap.law, lambda s: kap.torque(s, 0.0), states),
        "kapitza-literal": agreement(lit.law, lambda s: lit.torque(s, 0.0), states),
    }
    scale = max(abs(kap.torque(s, 0.0)) for s in states)
    if not all(math.isfinite(d) and d <= 1e-9 * max(1.0, scale) for d in diffs.values()):
        print(f"error: the term-by-term baseline disagrees with the fast path: {diffs}", file=sys.stderr)
        return 1

    def per_state_batch() -> float:
        t0 = time.perf_counter_ns()
        kap.torque_batch(batch, 0.0)
        return (time.perf_counter_ns() - t0) / BATCH / 1e3

    methods: dict[str, Callable[[], float]] = {
        "kapitza fast (scalar math)": _block_timer(lambda s: kap.torque(s, 0.0), states),
        "kapitza term by term (scalar math)": _block_timer(lambda s: kapitza_terms_math(kap.law, *s), states),
        "kapitza-literal fast": _block_timer(lambda s: lit.torque(s, 0.0), states),
        "kapitza-literal term by term (scalar math)": _block_timer(lambda s: kapitza_terms_math(lit.law, *s), states),
        "kapitza numpy (1 state)": _block_timer(lambda s: kap.torque_batch(s, 0.0), single[:NUMPY_BLOCK]),
        f"kapitza numpy, per state, N={BATCH}": per_state_batch,
        "lqr": _block_timer(lambda s: lqr.torque(s, 0.0), states),
        "pfl": _block_timer(lambda s: pfl.torque(s, 0.0), states),
        # The plant side, for docs/design.md's Physics section: one scalar RK4 step of the emulator's plant.
        RK4: _block_timer(lambda s: rk4_step(model, s, 10.0, 1e-4), states),
    }
    for fn in methods.values():  # warm-up: imports, caches, branch predictors
        fn()
    samples: dict[str, list[float]] = {k: [] for k in methods}
    for _ in range(args.rounds):
        for name, fn in methods.items():
            samples[name].append(fn())
    med = {k: statistics.median(v) for k, v in samples.items()}
    ratio = med["kapitza term by term (scalar math)"] / med["kapitza fast (scalar math)"]

    width = max(len(k) for k in med)
    print(f"{'method':<{width}}  median µs/eval   p90 µs")
    for k, v in med.items():
        p90 = float(np.percentile(samples[k], 90))
        print(f"{k:<{width}}  {v:14.3f}  {p90:8.3f}")
    print(f"term by term / fast ratio: {ratio:.1f}x   (1 kHz budget: 1000 µs)")
    out: dict[str, Any] = {
        "median_us": med,
        "p90_us": {k: float(np.percentile(v, 90)) for k, v in samples.items()},
        "term_by_term_over_fast": ratio,
        "max_torque_difference_nm": diffs,
        "rounds": args.rounds,
        "block": BLOCK,
        "numpy_block": NUMPY_BLOCK,
        "python": sys.version.split()[0],
        "machine": platform.machine(),
    }
    out["rows"] = table_rows(out)
    out["notes"] = [
        f"{args.rounds} interleaved rounds of {BLOCK}-call blocks ({NUMPY_BLOCK} for numpy on one state)",
        "fast vs term-by-term torque, max difference (N·m): " + ", ".join(f"{k} {v:.1e}" for k, v in diffs.items()),
    ]
    for r in out["rows"]:
        print(f"{r['metric']}: {r['value']:.3f} µs vs {r['baseline']} {r['baseline_value']:.3f} µs: {r['ratio']:.1f}x")
    if args.json:
        args.json.write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
