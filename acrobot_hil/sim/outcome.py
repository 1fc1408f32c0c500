"""How a batch ended: each case's outcome (converged, diverged, helicopter) and the batch's result arrays."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Any

import numpy as np
from numpy.typing import NDArray

from acrobot_hil.closedloop.success import converged
from acrobot_hil.dynamics import JointState
from acrobot_hil.sim.cases import BatchSettings, FloatArray


class Outcome(IntEnum):
    CONVERGED = 0
    DIVERGED = 1
    HELICOPTER = 2


@dataclass
class BatchResult:
    """Per-case outcome; ``trajectory`` is filled only when ``record_every`` > 0."""

    final: JointState
    outcome: NDArray[np.int8]
    peak_torque: FloatArray  # max |τ_a| applied to the plant (after limit and noise)
    peak_torque_raw: FloatArray  # max |τ_a| the controller asked for
    blown_up: NDArray[np.bool_]
    time: FloatArray = field(default_factory=lambda: np.zeros(0))
    trajectory: FloatArray = field(default_factory=lambda: np.zeros((0, 0, 5)))  # (T, N, [θp, θa, ωp, ωa, τ])

    def __len__(self) -> int:
        return len(self.outcome)

    def fractions(self) -> dict[str, float]:
        n = max(len(self.outcome), 1)
        return {o.name.lower(): float(np.count_nonzero(self.outcome == o)) / n for o in Outcome}

    @staticmethod
    def concat(parts: Sequence[BatchResult]) -> BatchResult:
        def cat(get: Callable[[BatchResult], Any], axis: int = 0) -> Any:
            return np.concatenate([get(p) for p in parts], axis=axis)

        recorded = all(p.trajectory.size for p in parts)
        return BatchResult(
            final=JointState(*(cat(lambda p, k=k: p.final[k]) for k in range(4))),  # type: ignore[misc]
            outcome=cat(lambda p: p.outcome),
            peak_torque=cat(lambda p: p.peak_torque),
            peak_torque_raw=cat(lambda p: p.peak_torque_raw),
            blown_up=cat(lambda p: p.blown_up),
            time=parts[0].time if recorded else np.zeros(0),
            trajectory=cat(lambda p: p.trajectory, axis=1) if recorded else np.zeros((0, 0, 5)),
        )


def classify(
    final: JointState,
    theta_a_window_start: FloatArray,
    blown_up: NDArray[np.bool_],
    settings: BatchSettings,
    upright_since: FloatArray | None = None,
) -> NDArray[np.int8]:
    """Converged: ``closedloop.success.converged`` (θ_p modulo 2π, θ_a UNWRAPPED, inside the bands over the
    run's last ``converge_window`` s; ``upright_since`` per case, NaN = outside; None = judge the final state
    alone). Helicopter: otherwise, if the active link made at least one full turn in the final window.
    Diverged: everything else (fell, folded, wandered, turned the elbow over, or blew up numerically)."""
    fin = JointState(*(np.asarray(v, dtype=float) for v in final))
    since = np.zeros(fin.theta_p.shape) if upright_since is None else upright_since
    near = converged(
        fin, since, settings.duration, settings.converge_angle, settings.converge_rate, settings.converge_window
    )
    spinning = np.abs(fin.theta_a - theta_a_window_start) >= 2.0 * math.pi
    out = np.full(fin.theta_p.shape, Outcome.DIVERGED, dtype=np.int8)
    out[spinning] = Outcome.HELICOPTER
    out[near] = Outcome.CONVERGED
    out[blown_up] = Outcome.DIVERGED
    return out


__all__ = ["BatchResult", "Outcome", "classify"]
