"""The measurement behind docs/adaptive.md: nominal ``lqr`` against ``adaptive-lqr`` at the ±12.5 % model levels.

``python -m acrobot_hil.control.adaptive_study [--config F] [--param m_p ...] [--factor 0.875 ...] [--starts 8]
[--duration 10] [--torque-limit 150]``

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
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from acrobot_hil.config.emulator import true_plant
from acrobot_hil.config.loader import load_config
from acrobot_hil.config.models import AcrobotConfig, ControllerConfig, InitialState
from acrobot_hil.control.adaptive import AdaptiveLqrController
from acrobot_hil.control.linearise import upright_linearisation, without_coulomb
from acrobot_hil.control.lqr import LqrController
from acrobot_hil.dynamics import AcrobotModel
from acrobot_hil.estimation.stage import with_estimator
from acrobot_hil.robustness.study import seeded_starts
from acrobot_hil.sim.offline import simulate

PARAMS = ("m_p", "m_a", "l_p", "l_a")
FACTORS = (0.875, 1.125)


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


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m acrobot_hil.control.adaptive_study", description=__doc__)
    ap.add_argument("--config", type=Path, default=Path("configs/evidence-150.yaml"))
    ap.add_argument("--param", action="append", choices=PARAMS)
    ap.add_argument("--factor", action="append", type=float)
    ap.add_argument("--starts", type=int, default=8)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--torque-limit", type=float, default=150.0)
    a = ap.parse_args(argv)
    factors = a.factor or list(FACTORS)
    numbers = [*factors, a.duration, a.torque_limit]
    if not all(math.isfinite(v) and v > 0.0 for v in numbers) or not 1 <= a.starts <= 64 or a.duration > 600.0:
        print(
            "error: factors, duration (≤ 600 s) and torque limit must be finite and > 0, starts 1-64", file=sys.stderr
        )
        return 2
    try:
        base = load_config(a.config)
    except Exception as exc:  # any unreadable or invalid config is one usage error, never a traceback
        print(f"error: {a.config}: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 2
    s0 = seeded_starts(a.starts, 0, math.radians(0.5), math.radians(1.0))
    print("| level | nominal LQR max Re λ (1/s) | lqr | adaptive-lqr | first trusted gain (s) |")
    print("|---|---:|---:|---:|---|")
    for name in a.param or list(PARAMS):
        for f in factors:
            ok = {"lqr": 0, "adaptive-lqr": 0}
            first: list[float] = []
            eig = math.nan
            for i in range(a.starts):
                cfg = level_config(
                    base, name, f, (float(s0.theta_p[i]), float(s0.theta_a[i])), a.duration, a.torque_limit
                )
                eig = nominal_divergence(cfg)
                # Both behind the config's estimator stage, as make_controller builds every law.
                ok["lqr"] += simulate(cfg, with_estimator(LqrController(cfg), cfg, None)).converged
                law = AdaptiveLqrController(cfg)
                ok["adaptive-lqr"] += simulate(cfg, with_estimator(law, cfg, None)).converged
                if law.first_accepted is not None:
                    first.append(law.first_accepted)
            print(
                f"| {name} × {f:g} | {eig:+.3f} | {ok['lqr']}/{a.starts} | {ok['adaptive-lqr']}/{a.starts} | "
                f"{f'{min(first):.3f}–{max(first):.3f}' if first else '—'} |",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
