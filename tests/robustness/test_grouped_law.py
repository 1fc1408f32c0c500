"""``GroupedController`` is a batch law, not a scalar ``Controller``; each group gets its own law and rate."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from acrobot_hil.control.base import Controller
from acrobot_hil.control.batch import BatchLaw
from acrobot_hil.dynamics import JointState
from acrobot_hil.robustness.study import GroupedController


class _Clock(BatchLaw):
    """τ = offset + t for every case; counts its calls and resets."""

    def __init__(self, offset: float) -> None:
        self.offset, self.calls, self.resets = offset, 0, 0

    def torque_batch(self, state: JointState, t: float) -> np.ndarray:
        self.calls += 1
        return np.full(np.asarray(state.theta_p).shape, self.offset + t)

    def reset(self) -> None:
        self.resets += 1


def test_grouped_is_a_batch_law_without_a_scalar_torque() -> None:
    g = GroupedController([], 0)
    assert isinstance(g, BatchLaw) and not isinstance(g, Controller)
    assert not hasattr(g, "torque")  # no scalar method that would only raise


def test_each_group_its_law_and_a_slower_group_holds_between_samples() -> None:
    fast, slow = _Clock(0.0), _Clock(100.0)
    idx_fast, idx_slow = np.array([0, 2], dtype=np.int64), np.array([1, 3], dtype=np.int64)
    g = GroupedController([(idx_fast, fast, None), (idx_slow, slow, 250.0)], 4)
    z = np.zeros(4)
    out = [g.torque_batch(JointState(z, z, z, z), k * 1e-3) for k in range(6)]
    np.testing.assert_array_equal([o[0] for o in out], [k * 1e-3 for k in range(6)])  # every period
    # 250 Hz on a 1 kHz grid: sampled at 0 and 4 ms, held in between.
    np.testing.assert_array_equal([o[1] for o in out], [100.0] * 4 + [100.004] * 2)
    np.testing.assert_array_equal(out[5][[0, 2]], out[5][[0, 2]][0])
    assert (fast.calls, slow.calls) == (6, 2)
    g.reset()
    assert (fast.resets, slow.resets) == (1, 1)
    np.testing.assert_array_equal(g.torque_batch(JointState(z, z, z, z), 0.0), [0.0, 100.0, 0.0, 100.0])


def test_a_control_rate_level_builds_its_law_for_its_own_period(monkeypatch: Any) -> None:
    """The Kalman stage integrates over the period it was built for: a 100 Hz group needs a 10 ms law."""
    from acrobot_hil.config.loader import load_config
    from acrobot_hil.robustness import study

    built: list[float | None] = []
    real = study.make_controller

    def spy(kind: str, cfg: Any, *, period: float | None = None) -> Any:
        built.append(period)
        return real(kind, cfg, period=period)

    monkeypatch.setattr(study, "make_controller", spy)
    cfg = load_config(Path(__file__).resolve().parents[2] / "configs" / "paper.yaml")
    levels = [study.Level("nominal", 1.0, ""), study.Level("control rate", 100.0, "Hz", control_rate=100.0)]
    study.run_study(cfg, "lqr", levels=levels, starts=1, duration=0.02, torque_limit=150.0)
    assert sorted(built, key=lambda p: -1.0 if p is None else p) == [None, 0.01]
