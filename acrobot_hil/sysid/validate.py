"""Validation on data the fit never saw: the equation error, and the identified plant replaying the torque.

Two figures, because each can hide what the other shows:
- the **equation error** on held-out windows: how well π predicts the torque integrals (relative RMS);
- the **replay error**: the identified plant, started from the measured state at the start of each segment
  (``horizon`` s), driven by the recorded torque, against the measured angles. A hanging Acrobot forgets its
  start slowly, so short segments keep the comparison about the model, not about chaos.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from acrobot_hil.config.models import PlantParams
from acrobot_hil.dynamics import AcrobotModel, JointState, rk4_step
from acrobot_hil.sysid.fit import BaseFit, Record, Regression, rates

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Replay:
    t: FloatArray
    measured: FloatArray  # (n, 2): θ_p, θ_a
    predicted: FloatArray  # (n, 2)
    rms: tuple[float, float]  # rad, per joint


def equation_error(fit: BaseFit, held: Regression) -> float:
    """Relative RMS of the torque-row prediction on held-out windows (0 = perfect)."""
    rows = np.flatnonzero(held.y != 0.0)
    if rows.size == 0:
        return float("nan")
    err = held.X[rows] @ fit.pi - held.y[rows]
    return float(np.sqrt(np.mean(err**2)) / np.sqrt(np.mean(held.y[rows] ** 2)))


def replay(plant: PlantParams, rec: Record, horizon: float = 1.0, substeps: int = 4) -> Replay:
    """Re-simulate ``rec`` in segments of ``horizon`` s from its measured states, with its recorded torque."""
    model = AcrobotModel.from_params(plant)
    wp = rec.omega_p if rec.omega_p is not None else rates(rec.t, rec.theta_p)
    wa = rec.omega_a if rec.omega_a is not None else rates(rec.t, rec.theta_a)
    dt = float(np.median(np.diff(rec.t)))
    seg = max(1, round(horizon / dt))
    n = rec.t.size
    pred = np.empty((n, 2))
    h = dt / substeps
    for i0 in range(0, n, seg):
        s = JointState(float(rec.theta_p[i0]), float(rec.theta_a[i0]), float(wp[i0]), float(wa[i0]))
        for k in range(i0, min(n, i0 + seg)):
            pred[k] = (s.theta_p, s.theta_a)
            tau = float(rec.tau_a[k])
            for _ in range(substeps):
                s = rk4_step(model, s, tau, h)
    meas = np.stack([rec.theta_p, rec.theta_a], axis=1)
    rms = np.sqrt(np.mean((pred - meas) ** 2, axis=0))
    return Replay(rec.t, meas, pred, (float(rms[0]), float(rms[1])))


def plot_replay(rp: Replay, path: Path, title: str) -> None:
    """PNG: measured against replayed angles on the held-out data."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
    for j, (ax, name) in enumerate(zip(axes, ("θ_p", "θ_a"), strict=True)):
        ax.plot(rp.t, rp.measured[:, j], lw=1.2, label=f"{name} measured")
        ax.plot(rp.t, rp.predicted[:, j], lw=0.9, ls="--", label=f"{name} identified model (replay)")
        ax.set_ylabel(f"{name} (rad)")
        ax.legend(loc="upper right", fontsize=8)
        ax.set_title(f"{name}: RMS error {rp.rms[j]:.2e} rad", fontsize=9)
    axes[-1].set_xlabel("t (s)")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


__all__ = ["Replay", "equation_error", "plot_replay", "replay"]
