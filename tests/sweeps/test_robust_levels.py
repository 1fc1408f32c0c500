"""The robustness study's new levels: finer model mismatch, and velocity from a differenced 131072-count encoder
through the closed-loop core's DifferenceVelocity in the batch (not a Gaussian stand-in)."""

from __future__ import annotations

import math

import numpy as np

from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.control.batch import BatchController
from acrobot_hil.dynamics import JointState
from acrobot_hil.robustness import markdown_table, run_study
from acrobot_hil.robustness.study import FINE_MISMATCH, MISMATCH, Level, default_levels, encoder_velocity_level
from acrobot_hil.sim.batch import BatchSettings, CaseParams, simulate_batch

CFG = AcrobotConfig()
STEP = 2 * math.pi / 131072 / 1e-3  # rad/s per count per 1 ms sample


class Seen(BatchController):
    """Zero torque; remembers the batch states it was shown."""

    def __init__(self) -> None:
        self.seen: list[JointState] = []

    def torque(self, state: JointState, t: float) -> float:
        return 0.0

    def torque_batch(self, state: JointState, t: float) -> np.ndarray:
        self.seen.append(JointState(*(np.array(v, copy=True) for v in state)))
        return np.zeros(np.shape(state.theta_p))

    def reset(self) -> None:
        self.seen.clear()


def test_default_levels_add_fine_model_and_encoder_levels_beside_todays() -> None:
    lv = default_levels(150.0)
    for label in ("mass m_p", "mass m_a", "length l_p", "length l_a"):
        assert [x.value for x in lv if x.category == label] == list(MISMATCH)  # today's, unchanged
        assert [x.value for x in lv if x.category == f"{label} ±5 %"] == list(FINE_MISMATCH)
    vel = [x for x in lv if x.category == "velocity noise"]
    assert [x.case.get("velocity_noise_std") for x in vel[:4]] == [0.01, 0.05, 0.1, 0.2]
    assert vel[4].case == {"counts_per_rev": 131072, "difference_velocity": True}
    assert abs(vel[4].value - 0.0479369) < 1e-6


def test_batch_differenced_cases_see_count_steps_and_exact_cases_do_not() -> None:
    st = BatchSettings(duration=0.4, step=1e-3, velocity_sample_time=1e-3)
    init = JointState(np.full(2, math.radians(5.0)), np.zeros(2), np.zeros(2), np.zeros(2))
    cases = CaseParams.uniform(2, CFG.plant, st)
    cases = CaseParams(
        **{
            **cases.__dict__,
            "counts_per_rev": np.array([0, 131072]),
            "difference_velocity": np.array([False, True]),
        }
    )
    ctl = Seen()
    simulate_batch(CFG.plant, lambda: ctl, init, st, cases)
    w_exact = np.array([float(s.omega_p[0]) for s in ctl.seen])
    w_diff = np.array([float(s.omega_p[1]) for s in ctl.seen])
    steps = w_diff / STEP
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-6)  # whole counts per sample
    assert len(set(np.round(steps[1:]).tolist())) > 3  # it moves, in count steps
    assert not np.any(np.isclose(w_exact[1:] / STEP, np.round(w_exact[1:] / STEP), atol=1e-6))
    assert abs(w_diff[-1] - w_exact[-1]) < 2 * STEP  # and follows the true rate (both cases fall alike)
    th = np.array([float(s.theta_p[1]) for s in ctl.seen]) / (2 * math.pi / 131072)
    np.testing.assert_allclose(th, np.round(th), atol=1e-6)


def test_study_scores_the_new_levels_and_prints_every_level() -> None:
    levels = [
        Level("nominal", 1.0, ""),
        encoder_velocity_level(),
        Level("mass m_p ±5 %", 1.01, "× nominal", model_scale={"m_p": 1.01}),
    ]
    r = run_study(CFG, "lqr", starts=2, duration=3.0, levels=levels)
    assert r.success.shape == (3, 2)
    assert r.success[0].all()
    table = markdown_table([r])
    assert "| velocity noise | 131072-count encoder differenced at 1000 Hz (0.0479 rad/s) |" in table
    assert "| mass m_p ±5 % | 1.01 × nominal |" in table
