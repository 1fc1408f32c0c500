"""Nonlinear MPC with a disturbance estimate: balance that survives the paper's Fig. 4 push.

Why a linear law cannot hold the push (see ``lqr_integral``): a steady 5 N at the tip needs
the centre of mass 4.2 cm on the other side of the base, and near upright one radian of θ_a
moves the CoM only about 4 cm at fixed angular momentum. The recovery therefore swings θ_a by
well over a radian, where the upright linearisation no longer describes the plant. This
controller plans on the full nonlinear model instead:

* a disturbance estimate d̂ (generalised joint torques) is read every control period: behind the
  estimator stage (``estimator.kind: kalman``) the Kalman filter's d̂, which it already estimates
  from the same measurements, so there is one estimator and not two; without it the MPC's own
  generalised-momentum observer (``observer.py``); ``mpc.disturbance`` picks, ``none`` switches it off.
  Neither knows anything of the push's timing or size;
* every ``mpc.step`` seconds a horizon of ``horizon_steps`` intervals is re-planned
  (``mpc_problem.py``) with d̂ held constant, aiming at the leaning equilibrium that holds it;
* between re-plans the plan's input for the current interval is applied (zero-order hold), and with
  ``mpc.tracking`` a 1 kHz LQR loop keeps the plant on the plan's state trajectory. Why: the upright's
  near-uncontrollable mode makes any plan react to a state error along it with large torque. A re-plan
  from one noisy estimate (quantised encoders) then holds that reaction for a whole interval; the
  tracking loop corrects it at every control period instead, from many estimates (measured in docs/mpc.md).

With ``mpc.solve: background`` the solve runs in a worker thread (CasADi releases the GIL), and
each plan is applied on the time axis of the state it started from, so a wall-clock loop never
waits for the optimiser. Inline solves are deterministic, which simulation, the region-of-
attraction sweep and lockstep runs on the bus rely on. ``auto`` (the default) is inline here;
the service turns it into background for its wall-clock loop (``config.mpc.resolve_solve``).
"""

from __future__ import annotations

import math
import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from types import ModuleType
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.config.mpc import MpcSettings
from acrobot_hil.control.batch import BatchController, wrap, wrap_array
from acrobot_hil.control.linearise import upright_linearisation
from acrobot_hil.control.mpc_problem import NX, MpcProblem, Plan, shifted, terminal_weight
from acrobot_hil.control.mpc_stats import MpcStats
from acrobot_hil.control.observer import MomentumObserver
from acrobot_hil.control.torque_bound import design_torque_limit
from acrobot_hil.dynamics import AcrobotModel, JointState

_EPS_T = 1e-9
# The deviation from the plan (θ_p, θ_a rad; θ̇_p, θ̇_a rad/s) that ``tracking_band`` = 1 stands for. Beyond it the
# plant is not near the plan (a push, a fall): the upright LQR would fight the plan, so only the plan acts.
_BAND = np.array([0.05, 0.05, 0.5, 0.5])


class _Disturbance(Protocol):
    d_p: Any
    d_a: Any


class DisturbanceSource(Protocol):
    """What the MPC reads of an estimator: its current estimate's joint disturbances (N·m), or None."""

    @property
    def estimate(self) -> _Disturbance | None: ...


@dataclass
class _Track:
    """One run's plan and schedule (the batch path keeps one per case)."""

    plan: Plan | None = None
    plan_t: float = 0.0


def _wrap_exact(angle: object) -> NDArray[np.float64]:
    """``wrap_array``, but angles already in [−π, π] pass unchanged, as ``wrap`` (math.remainder) leaves them.

    Not ``dynamics.angles.wrap_angle``: that is the floor modulo, which rounds an in-range angle. "Exact" is the
    point: the batch path must see the very angles the scalar path (``wrap_angle_exact``) sees.

    wrap_array's (θ + π) mod 2π − π moves θ by up to an ulp of π; the optimiser carries that to ~1e-12
    of the torque within a few re-plans, and a batch case would no longer be the scalar run bit for bit."""
    a = np.asarray(angle, dtype=float)
    return np.asarray(np.where(np.abs(a) <= math.pi, a, wrap_array(a)))


def tracking_gain(m: AcrobotModel, s: MpcSettings) -> NDArray[np.float64]:
    """The LQR gain K (4,) at the upright for the MPC's state weights q and ``tracking_r``."""
    _, b = upright_linearisation(m)
    p = terminal_weight(m, s.q, s.tracking_r)
    return np.asarray((b.T @ p) / s.tracking_r, dtype=float).ravel()


class MpcController(BatchController):
    """``kind: mpc``. Stateful (observer, plans): ``reset()`` between runs."""

    name = "mpc"

    def __init__(self, cfg: AcrobotConfig) -> None:
        s = cfg.controller.mpc
        self.settings = s
        # The estimator stage cancels d̂_a itself after the law (estimator.use_disturbance): plan with d_a = 0 then.
        self._stage_cancels_d_a = cfg.estimator.kind != "none" and cfg.estimator.use_disturbance
        self.model = AcrobotModel.from_params(cfg.controller_model)
        self.torque_limit = design_torque_limit(s.torque_limit, cfg.limits.torque)
        self.problem = MpcProblem(self.model, s, self.torque_limit)
        self._k_track = tracking_gain(self.model, s) if s.tracking else None
        self.observer = MomentumObserver(self.model, s.observer_gain)
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="mpc") if s.solve == "background" else None
        self._future: Future[tuple[Plan, float, float]] | None = None
        self.stats = MpcStats()
        self._estimator: DisturbanceSource | None = None
        self.reset()

    def bind_estimator(self, estimator: DisturbanceSource) -> None:
        """Called by the estimator stage this MPC runs behind: with ``disturbance: auto``/``active`` plan with its d̂."""
        if self.settings.disturbance in ("auto", "active"):
            self._estimator = estimator

    @property
    def disturbance_source(self) -> str:
        """Where d̂ comes from: ``estimator``, ``observer`` or ``none``."""
        if self.settings.disturbance == "none":
            return "none"
        return "observer" if self._estimator is None else "estimator"

    # -- shared -------------------------------------------------------------------------------

    def reset(self) -> None:
        if self._future is not None:
            self._future.result()
            self._future = None
        self.observer.reset()
        self.stats = MpcStats(background=self._pool is not None)
        self._track = _Track()
        self._tracks: list[_Track] = []
        self._next_plan: float | None = None
        self.last_disturbance: tuple[float, float] = (0.0, 0.0)

    def _due(self, t: float) -> bool:
        if self._next_plan is None:
            self._next_plan = t
        if t + _EPS_T < self._next_plan:
            return False
        while self._next_plan <= t + _EPS_T:
            self._next_plan += self.settings.step
        return True

    def _input(self, track: _Track, t: float, x: NDArray[np.float64]) -> float:
        """The plan's input for the interval ``t`` is in, plus the tracking loop's correction (if on) for state x."""
        if track.plan is None:
            return 0.0
        h = self.settings.step
        k = min(max(int((t - track.plan_t) / h + _EPS_T), 0), self.problem.n - 1)
        u = float(track.plan.inputs[k])
        if self._k_track is None:
            return u
        e = x - self._reference(track, t)
        e[:2] = wrap_array(e[:2])
        if np.any(np.abs(e) > self.settings.tracking_band * _BAND):
            return u
        u -= float(self._k_track @ e)
        # The plan respects the bound inside the optimisation; the correction on top of it must too.
        return min(self.torque_limit, max(-self.torque_limit, u))

    def _reference(self, track: _Track, t: float) -> NDArray[np.float64]:
        """The plan's state at t: cubic Hermite on the angles (their rates are the derivatives), linear on the rates."""
        plan = track.plan
        if plan is None:
            raise RuntimeError("no plan to track")
        h = self.settings.step
        st = plan.states
        k = min(max(int((t - track.plan_t) / h + _EPS_T), 0), self.problem.n - 1)
        s = min(max((t - track.plan_t) / h - k, 0.0), 1.0)
        a, b = st[:, k], st[:, k + 1]
        h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
        ang = h00 * a[:2] + h10 * h * a[2:] + h01 * b[:2] + h11 * h * b[2:]
        rates = (1.0 - s) * a[2:] + s * b[2:]
        return np.concatenate([ang, rates])

    def _warm(self, track: _Track, x0: NDArray[np.float64], t: float) -> Plan | None:
        plan = track.plan
        if plan is None or not plan.ok:
            return None
        # Start from the old plan at the interval we are now in; if the state has jumped by a
        # wrap (a full turn read back into [−π, π)), the old plan is on another branch: drop it.
        k = int((t - track.plan_t) / self.settings.step + _EPS_T)
        warm = plan
        for _ in range(min(max(k, 0), self.problem.n)):
            warm = shifted(warm)
        if np.any(np.abs(warm.states[:2, 0] - x0[:2]) > math.pi):
            return None
        return warm

    def _solve(self, x0: NDArray[np.float64], d: tuple[float, float], warm: Plan | None) -> tuple[Plan, float]:
        t0 = time.perf_counter()
        plan = self.problem.solve(x0, d, self.settings.max_lean, warm)
        return plan, time.perf_counter() - t0

    def _record(self, plan: Plan, elapsed: float) -> None:
        self.stats.solves += 1
        self.stats.solve_time_max = max(self.stats.solve_time_max, elapsed)
        if len(self.stats.solve_times) < 100_000:
            self.stats.solve_times.append(elapsed)
        if not plan.ok:
            self.stats.failed += 1

    def _disturbance(self, s: JointState, t: float, xp: ModuleType) -> tuple[Any, Any]:
        source = self.disturbance_source
        if source == "observer":
            return self._joints(*self.observer.update(s, t, xp=xp))
        e = self._estimator.estimate if self._estimator is not None else None
        if source == "none" or e is None:
            return 0.0, 0.0
        return self._joints(e.d_p, 0.0 * e.d_a if self._stage_cancels_d_a else e.d_a)

    def _joints(self, d_p: Any, d_a: Any) -> tuple[Any, Any]:
        """``disturbance: active`` keeps only d̂_a. Why (measured, docs/mpc.md): a d̂_p cannot be held at θ_a = 0
        except by leaning, and the filter's d̂_p trades off against a lean along the near-uncontrollable direction;
        after the Fig. 4 push it stays stale (−0.5 N·m with walk 0.1, where the truth is ~0) and holds the plant
        0.26 rad off in θ_a. d̂_a only moves the target torque u_eq = −d̂_a, which the upright holds at θ = 0."""
        if self.settings.disturbance == "active":
            return 0.0 * d_p, d_a
        return d_p, d_a

    def _applied(self, u: Any) -> None:
        if self.disturbance_source == "observer":
            self.observer.applied(u)

    # -- one run ------------------------------------------------------------------------------

    def torque(self, state: JointState, t: float) -> float:
        s = JointState(wrap(state.theta_p), wrap(state.theta_a), float(state.omega_p), float(state.omega_a))
        d_p, d_a = self._disturbance(s, t, math)
        self.last_disturbance = (float(d_p), float(d_a))
        if self._pool is not None:
            self._collect()
        if self._due(t):
            x0 = np.array(s, dtype=float)
            warm = self._warm(self._track, x0, t)
            if self._pool is None:
                plan, elapsed = self._solve(x0, self.last_disturbance, warm)
                self._adopt(self._track, plan, t, elapsed)
            elif self._future is None:
                self._future = self._pool.submit(self._solve_at, x0, self.last_disturbance, warm, t)
            else:
                self.stats.skipped += 1
        u = self._input(self._track, t, np.array(s, dtype=float))
        self._applied(u)
        return u

    def _solve_at(
        self, x0: NDArray[np.float64], d: tuple[float, float], warm: Plan | None, t: float
    ) -> tuple[Plan, float, float]:
        plan, elapsed = self._solve(x0, d, warm)
        return plan, t, elapsed

    def _collect(self) -> None:
        if self._future is not None and self._future.done():
            plan, t_plan, elapsed = self._future.result()
            self._future = None
            self._adopt(self._track, plan, t_plan, elapsed)

    def _adopt(self, track: _Track, plan: Plan, t_plan: float, elapsed: float) -> None:
        self._record(plan, elapsed)
        if plan.ok:
            track.plan, track.plan_t = plan, t_plan

    def close(self) -> None:
        """Stop the background worker (if any); the controller stays usable inline."""
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None
            self._future = None

    # -- a batch of runs (simulation only: always inline) ---------------------------------------

    def torque_batch(self, state: JointState, t: float) -> NDArray[np.float64]:
        tp = _wrap_exact(state.theta_p)
        ta = _wrap_exact(state.theta_a)
        wp = np.asarray(state.omega_p, dtype=float)
        wa = np.asarray(state.omega_a, dtype=float)
        n = tp.shape[0]
        if len(self._tracks) != n:
            self._tracks = [_Track() for _ in range(n)]
        s = JointState(tp, ta, wp, wa)
        d_p, d_a = self._disturbance(s, t, np)
        d_p = np.broadcast_to(np.asarray(d_p, dtype=float), (n,))
        d_a = np.broadcast_to(np.asarray(d_a, dtype=float), (n,))
        finite = np.isfinite(tp) & np.isfinite(ta) & np.isfinite(wp) & np.isfinite(wa) & np.isfinite(d_p)
        if self._due(t):
            for i in np.flatnonzero(finite):
                x0 = np.array([tp[i], ta[i], wp[i], wa[i]])
                track = self._tracks[i]
                plan, elapsed = self._solve(x0, (float(d_p[i]), float(d_a[i])), self._warm(track, x0, t))
                self._adopt(track, plan, t, elapsed)
        x = np.stack([tp, ta, wp, wa], axis=1)
        rows = zip(self._tracks, finite, strict=True)
        u = np.array([self._input(tr, t, x[i]) if ok else 0.0 for i, (tr, ok) in enumerate(rows)])
        self._applied(u)
        return u


__all__ = ["NX", "MpcController", "MpcStats"]
