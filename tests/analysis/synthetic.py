"""Small self-contained simulations written to real MCAP logs (the analysis tests' fixtures).

Independent of the simulator and controllers elsewhere in the project on
purpose: the analysis and audit are tested against logs whose content is known
here. The balancing controller is a textbook LQR on the upright linearisation
(numerical Jacobian, ``scipy.linalg.solve_continuous_are``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.linalg import solve_continuous_are

from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.dynamics import AcrobotModel, JointState, accelerations, advance, com_state
from acrobot_hil.recorder import Recorder, RecorderStats, RunMetadata, topics

TorqueLaw = Callable[[JointState, float], float]
ForceLaw = Callable[[float], tuple[float, float]]


def lqr_law(model: AcrobotModel, q: tuple[float, ...] = (1000.0, 100.0, 100.0, 10.0), r: float = 1.0) -> TorqueLaw:
    """τ_a = −K x from the upright linearisation (central differences of ``accelerations``)."""
    eps = 1e-6
    a = np.zeros((4, 4))
    b = np.zeros((4, 1))
    a[0, 2] = a[1, 3] = 1.0
    for j in range(4):
        dx = np.zeros(4)
        dx[j] = eps
        hi = accelerations(model, dx[0], dx[1], dx[2], dx[3], 0.0)
        lo = accelerations(model, -dx[0], -dx[1], -dx[2], -dx[3], 0.0)
        a[2, j], a[3, j] = (hi[0] - lo[0]) / (2 * eps), (hi[1] - lo[1]) / (2 * eps)
    hi = accelerations(model, 0.0, 0.0, 0.0, 0.0, eps)
    lo = accelerations(model, 0.0, 0.0, 0.0, 0.0, -eps)
    b[2, 0], b[3, 0] = (hi[0] - lo[0]) / (2 * eps), (hi[1] - lo[1]) / (2 * eps)
    p = solve_continuous_are(a, b, np.diag(q), np.array([[r]]))
    k = (b.T @ p / r).ravel()

    def law(s: JointState, t: float) -> float:
        return -float(k[0] * s.theta_p + k[1] * s.theta_a + k[2] * s.omega_p + k[3] * s.omega_a)

    return law


def sine_torque(amplitude: float, freq_hz: float, base: TorqueLaw | None = None) -> TorqueLaw:
    """A known forcing τ = A sin(2π f t), optionally on top of a feedback law."""

    def law(s: JointState, t: float) -> float:
        extra = base(s, t) if base is not None else 0.0
        return extra + amplitude * math.sin(2.0 * math.pi * freq_hz * t)

    return law


@dataclass
class SimResult:
    path: Path
    stats: RecorderStats
    final: JointState
    samples: int


def simulate_to_log(
    path: Path,
    cfg: AcrobotConfig,
    duration: float,
    torque: TorqueLaw,
    initial: JointState | None = None,
    rate_hz: float = 1000.0,
    force: ForceLaw | None = None,
    run_topics: bool = False,
    command: str = "synthetic",
) -> SimResult:
    """Simulate with RK4 at ``rate_hz`` (zero-order-hold torque) and log every cycle.

    ``run_topics`` adds what a real ``run`` logs (timing, drive status, CAN frames),
    with nominal values, so the audit has every check applicable.
    """
    model = AcrobotModel.from_params(cfg.plant)
    dt = 1.0 / rate_hz
    n = round(duration * rate_hz)
    s = initial if initial is not None else JointState(0.01, 0.0, 0.0, 0.0)
    meta = RunMetadata.collect(command=command, rate_hz=rate_hz)
    limit = cfg.limits.torque
    with Recorder.open(path, meta, cfg, queue_size=1 << 20) as rec:
        for i in range(n):
            t = i * dt
            raw = torque(s, t)
            tau = max(-limit, min(limit, raw))
            fx, fy = force(t) if force is not None else (0.0, 0.0)
            c = com_state(model, *s)
            rec.log(topics.STATE, t, {"theta_p": s[0], "theta_a": s[1], "omega_p": s[2], "omega_a": s[3]})
            rec.log(topics.COMMAND, t, {"tau_a": tau, "tau_raw": raw})
            rec.log(
                topics.COM,
                t,
                {"theta_s": c.theta_s, "r_s": c.r_s, "omega_s": c.omega_s, "r_dot": c.r_dot, "T_s": None, "R_s": None},
            )
            rec.log(topics.DISTURBANCE, t, {"fx": fx, "fy": fy})
            if run_topics:
                rec.log(
                    topics.LOOP_TIMING,
                    t,
                    {"cycle": i, "wakeup_jitter": 2e-5, "sync_to_rpdo": 3e-4, "deadline_miss": False},
                )
                rec.log(
                    topics.DRIVE_STATUS,
                    t,
                    {
                        "statusword": 0x0237,
                        "state": "OPERATION_ENABLED",
                        "mode_display": 10,
                        "torque_actual": tau,
                        "emcy_code": None,
                    },
                )
                rec.log(
                    topics.CAN_FRAMES,
                    t,
                    {
                        "arbitration_id": 0x80,
                        "is_extended": False,
                        "dlc": 0,
                        "data": "",
                        "direction": "tx",
                        "bus_time": t,
                    },
                )
            s = advance(model, s, tau, dt, dt, fx, fy)
            if rec.pending > 200_000:  # a generator, not a real-time loop: wait rather than drop
                time.sleep(0.01)
    return SimResult(path, rec.stats, s, n)
