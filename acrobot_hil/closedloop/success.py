"""What "it balances" means, in one place (twin-spec part 3; issue 12 section 5).

A run CONVERGES when, over its last second (its whole length if shorter), |θ_p| ≤ 2°, |θ_a| ≤ 2° and both
rates ≤ 0.1 rad/s. θ_p is taken modulo 2π (the base link swinging over the top ends upright again), θ_a is
taken UNWRAPPED, as integrated: an elbow that made a full turn ends at θ_a = 2π, which on a rig has wound
its cable and is a failure, never "converged". The offline simulator (``sim.offline``), the batch sweeps
(``sim.batch.classify``, hence ``roa`` and ``robust``) and the push sweep (through ``simulate``) all decide
here.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from acrobot_hil.dynamics.angles import wrap_angle
from acrobot_hil.dynamics.state import JointState

CONVERGE_ANGLE = math.radians(2.0)  # rad, both joints
CONVERGE_RATE = 0.1  # rad/s, both joints
CONVERGE_WINDOW = 1.0  # s: the upright band must hold over the run's last second


def near_upright(s: JointState, angle_tol: float = CONVERGE_ANGLE, rate_tol: float = CONVERGE_RATE) -> Any:
    """Inside the upright band now (bool, or a bool array for a batch): θ_p wrapped, θ_a UNWRAPPED."""
    tp, ta, wp, wa = s
    return (abs(wrap_angle(tp)) <= angle_tol) & (abs(ta) <= angle_tol) & (abs(wp) <= rate_tol) & (abs(wa) <= rate_tol)


def is_upright(s: JointState) -> bool:
    """``near_upright`` for one state (floats)."""
    return bool(near_upright(s))


class Settling:
    """When the current stretch inside the band began: ``since`` is None/NaN while outside.

    ``update(t, s)`` at every control tick (a float state or a batch); ``converged(t_end)`` then applies the
    criterion: inside now, and inside since at least ``window`` before ``t_end``.
    """

    def __init__(
        self,
        n: int | None = None,
        *,
        angle_tol: float = CONVERGE_ANGLE,
        rate_tol: float = CONVERGE_RATE,
        window: float = CONVERGE_WINDOW,
    ) -> None:
        self.angle_tol, self.rate_tol, self.window = angle_tol, rate_tol, window
        self._batch = n is not None
        self.since: Any = np.full(n, np.nan) if n is not None else None

    def update(self, t: float, s: JointState) -> Any:
        ok = near_upright(s, self.angle_tol, self.rate_tol)
        if self._batch:
            self.since = np.where(ok, np.where(np.isnan(self.since), t, self.since), np.nan)
        elif not ok:
            self.since = None
        elif self.since is None:
            self.since = t
        return ok

    def converged(self, t_end: float, final: JointState) -> Any:
        """The criterion at the end of a run of ``t_end`` seconds whose final state is ``final``."""
        return converged(final, self.since, t_end, self.angle_tol, self.rate_tol, self.window)


def converged(
    final: JointState,
    since: Any,
    t_end: float,
    angle_tol: float = CONVERGE_ANGLE,
    rate_tol: float = CONVERGE_RATE,
    window: float = CONVERGE_WINDOW,
) -> Any:
    """Inside the band at the end and continuously since ``t_end − window`` (``since``: start of the current
    stretch inside, None/NaN if outside; a float or an array per case)."""
    ok = near_upright(final, angle_tol, rate_tol)
    # 1e-9 s of slack: tick times are k/rate, and a run of exactly one window that was upright from t = 0
    # must count.
    latest = t_end - min(window, t_end) + 1e-9
    if isinstance(since, np.ndarray):
        return ok & ~np.isnan(since) & (np.nan_to_num(since, nan=np.inf) <= latest)
    return bool(ok) and since is not None and since <= latest
