"""The batch on the closed-loop core: a blown-up case is frozen before any controller sees it."""

from __future__ import annotations

import numpy as np

from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.control.batch import BatchController
from acrobot_hil.dynamics import JointState
from acrobot_hil.sim.batch import BatchSettings, CaseParams, Outcome, simulate_batch

CFG = AcrobotConfig()


class Runaway(BatchController):
    """Case 0 gets a huge torque (it spins past max_rate); case 1 none. Checks every state it is shown is
    finite and below max_rate (50 rad/s here): a case is frozen before its state reaches the sensor."""

    def __init__(self) -> None:
        self.finite = True
        self.calls = 0

    def torque(self, state: JointState, t: float) -> float:
        return 0.0

    def torque_batch(self, state: JointState, t: float) -> np.ndarray:
        self.calls += 1
        w = np.stack([state.omega_p, state.omega_a])
        self.finite &= bool(np.all(np.isfinite(np.stack(state)))) and bool(np.all(np.abs(w) < 50.0))
        return np.array([5e4, 0.0])

    def reset(self) -> None:
        self.finite, self.calls = True, 0


def test_blown_up_case_is_frozen_before_the_controller_sees_it() -> None:
    st = BatchSettings(duration=0.5, step=1e-3, max_rate=50.0)
    cases = CaseParams.uniform(2, CFG.plant, st, measurement_delay=0.003)
    ctl = Runaway()
    res = simulate_batch(CFG.plant, lambda: ctl, JointState(*np.zeros((4, 2))), st, cases)
    assert res.blown_up.tolist() == [True, False]
    assert res.outcome.tolist() == [Outcome.DIVERGED, Outcome.CONVERGED]
    assert ctl.calls == 500 and ctl.finite
    assert [float(v[1]) for v in res.final] == [0.0, 0.0, 0.0, 0.0]  # the other case never moved
    assert [float(v[0]) for v in res.final] == [0.0, 0.0, 0.0, 0.0]  # frozen at rest
