"""The estimator stage: a controller that sees the estimate instead of the raw measurement.

Composition, not a new loop: ``EstimatedController`` wraps any controller and is itself a controller, so the
offline simulator, the batch sweeps and the bus loop run it unchanged (the same object in simulation and on the
rig). Each call feeds the filter the measured angles and the torque applied since the previous call (the
previous command, clamped to ``limits.torque`` as the host clamps it), then asks the wrapped law.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.control.batch import BatchController
from acrobot_hil.control.linearise import without_coulomb
from acrobot_hil.dynamics.state import JointState
from acrobot_hil.estimation.kalman import Estimate, KalmanEstimator

# ``JointState(a, b, c, d)`` runs the named tuple's Python-level ``__new__``; ``tuple.__new__`` on the class builds
# the same object from a tuple in C (it runs before every RPDO).
_joint_state = tuple.__new__


class EstimatedController(BatchController):
    """``inner`` on the Kalman estimate; ``last_estimate`` is what it saw (for the log)."""

    def __init__(self, inner: BatchController, cfg: AcrobotConfig, period: float | None = None) -> None:
        s = cfg.estimator
        self.inner = inner
        self.name = inner.name
        self.use_disturbance = s.use_disturbance
        self.limit = cfg.limits.torque
        # The filter's step is the period it is called at: the bus loop's when run over the bus.
        dt = period if period is not None else 1.0 / cfg.sim.control_rate
        # The filter's model leaves Coulomb friction out: its disturbance states absorb it (a sign(θ̇) term in
        # the prediction would switch on the estimate's own noise; control.linearise.without_coulomb).
        self.estimator = KalmanEstimator(without_coulomb(cfg.controller_model), s, dt, sensor_counts(cfg))
        # A law with a disturbance model of its own (the MPC) reads this filter's d̂ instead of estimating it twice.
        bind = getattr(inner, "bind_estimator", None)
        if callable(bind):
            bind(self.estimator)
        self._u: Any = 0.0
        self._predicted = False  # ``after_command`` has run the filter's prediction for the next ``torque``
        # What the law last saw: the posterior tuple, and its ``Estimate`` once someone asked for it (the log,
        # after the RPDO), so the scalar path builds no object before the RPDO that only the log reads.
        self._seen: tuple[Any, ...] | None = None
        self._seen_estimate: Estimate | None = None

    @property
    def last_estimate(self) -> Estimate | None:
        """The estimate the law saw in the last ``torque``/``torque_batch`` call (None before the first)."""
        e = self._seen_estimate
        if e is None and self._seen is not None:
            e = self._seen_estimate = Estimate(*self._seen)
        return e

    def close(self) -> None:
        """Close the wrapped law (the MPC's background solver thread) where it has a ``close``."""
        close = getattr(self.inner, "close", None)
        if callable(close):
            close()

    @property
    def stats(self) -> Any:
        """The wrapped law's solver bookkeeping (the MPC's ``MpcStats``), None if it keeps none: the run summary
        reads it from whatever controller the loop runs."""
        return getattr(self.inner, "stats", None)

    def reset(self) -> None:
        self.inner.reset()
        self.estimator.reset()
        self._u = 0.0
        self._predicted = False
        self._seen = self._seen_estimate = None

    def after_command(self) -> None:
        """The filter's prediction for the next period, under the torque just commanded: the bus loop calls
        this once the RPDO is out, so the RK4 step is not between the last TPDO and the RPDO. The next
        ``torque`` then runs the measurement update only. Drivers that never call it lose nothing:
        ``torque`` predicts first itself. Idempotent until the next ``torque``, so a cycle whose law did not
        run (a dropped sample, a trip) still predicts once per call of the law, as ``step`` does."""
        if not self._predicted:
            self.estimator.predict(self._u)
            self._predicted = True

    def _law(self, e: Estimate, t: float, batch: bool) -> Any:
        x = JointState(e.theta_p, e.theta_a, e.omega_p, e.omega_a)
        u = self.inner.torque_batch(x, t) if batch else self.inner.torque(x, t)
        if self.use_disturbance:
            u = u - e.d_a  # cancel what the filter sees acting on the elbow beyond the model
        return u

    def torque(self, state: JointState, t: float) -> float:
        est = self.estimator
        if not self._predicted:
            est.predict(self._u)
        self._predicted = False
        # ``_law`` on the posterior tuple, written out: no ``Estimate`` before the RPDO (the same operations).
        x = est.update(float(state.theta_p), float(state.theta_a))
        self._seen, self._seen_estimate = x, None
        u = self.inner.torque(_joint_state(JointState, x[:4]), t)
        if self.use_disturbance:
            u = u - x[5]  # cancel what the filter sees acting on the elbow beyond the model
        u = float(u)
        self._u = min(self.limit, max(-self.limit, u)) if u == u else 0.0
        return u

    def torque_batch(self, state: JointState, t: float) -> np.ndarray:
        tp = np.asarray(state.theta_p, dtype=float)
        u_prev = self._u if isinstance(self._u, np.ndarray) and self._u.shape == tp.shape else np.zeros_like(tp)
        self._predicted = False
        e = self.estimator.step(tp, np.asarray(state.theta_a, dtype=float), u_prev)
        self._seen, self._seen_estimate = None, e
        u = np.asarray(self._law(e, t, batch=True), dtype=float)
        self._u = np.clip(np.nan_to_num(u, nan=0.0), -self.limit, self.limit)
        return u


def sensor_counts(cfg: AcrobotConfig) -> int | tuple[int, int]:
    """The angle resolution the filter's measurement noise is sized for: ``sim.encoder_counts_per_rev`` where
    set (both joints), else the bus's sensors, θ_p from the encoder and θ_a from the drive. Every driver
    quantises (the realistic twin, the bus), so "exact angles" is never the right assumption."""
    if cfg.sim.encoder_counts_per_rev:
        return cfg.sim.encoder_counts_per_rev
    return cfg.bus.encoder_counts_per_rev, cfg.bus.drive_counts_per_rev


def with_estimator(controller: BatchController, cfg: AcrobotConfig, period: float | None = None) -> BatchController:
    """``controller`` behind the configured estimator (``estimator.kind: none`` returns it unchanged)."""
    return controller if cfg.estimator.kind == "none" else EstimatedController(controller, cfg, period)


__all__ = ["EstimatedController", "sensor_counts", "with_estimator"]
