"""Elbow dither: a small, fast, zero-mean torque added to any law's, to keep a Coulomb-stuck base slipping.

A classical cure for stiction (issue 12 section 4; docs/controllers.md, "Coulomb friction at the base"). The
elbow torque's reaction accelerates the base by (M⁻¹)_pa·τ_a, so a square wave of amplitude a and frequency f
gives the base a triangular slip velocity of amplitude v_d = |M⁻¹_pa|·a/(4f) (a sine: |M⁻¹_pa|·a/(2πf)); over
one period the Coulomb friction c then averages to c·v/v_d for slow motion |v| < v_d (a sine's slip:
(2c/π)·asin(v/v_d)), a viscous-like slope instead of a stick. The elbow moves |M⁻¹_aa/M⁻¹_pa| = M_pp/M_pa
(3.29 at the section IV upright) times faster than the base, and the success check wants both rates ≤ 0.1 rad/s
over the last second, so the amplitude fades with a state envelope (``config.dither.DitherSettings``), never
the clock.

No fixed linear law is stable both on a free base and on a stuck one (docs/controllers.md), so once the dither
has brought the state to upright and faded, the base sticks and the law would start its stick-slip cycle
again; ``settings.hold`` then replaces the law, per case, by an elbow hold at the CoM-over-pivot posture
while the base stays stopped, and lets go for good the first time the base moves under it (it was free).

``DitherController`` wraps any :class:`BatchController` and is one itself: the same object runs in the
offline simulator, the batch sweeps (``torque_batch``, the robust study) and on the bus. It has no randomness:
the waveform is a function of the time the law is called at, so the scalar and batch paths agree exactly and
a rerun is bit-identical.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from acrobot_hil.config.dither import DitherSettings
from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.control.base import VirtualInputs
from acrobot_hil.control.batch import BatchController, wrap, wrap_array
from acrobot_hil.dynamics import AcrobotModel
from acrobot_hil.dynamics.state import JointState

# A square wave's half-period index is floor(2 f t): t arrives as k·dt, so nudge it past round-off at the edges.
_EDGE = 1e-6


class DitherController(BatchController):
    """``inner``'s torque plus a·s(x)·w(t): w the unit waveform, s ∈ [0, 1] the state-scheduled fade; with
    ``settings.hold``, per case, the stuck-base elbow hold instead (see ``config.dither.DitherSettings``).

    ``model``: the controller's model, for the hold's CoM-over-pivot posture and gravity cancellation."""

    def __init__(
        self, inner: BatchController, settings: DitherSettings, period: float, model: AcrobotModel | None = None
    ) -> None:
        if not (math.isfinite(period) and period > 0.0):
            raise ValueError(f"dither: the control period must be a finite number > 0 s, not {period!r}")
        nyquist = 0.5 / period
        if settings.frequency > nyquist * (1.0 + 1e-9):
            raise ValueError(
                f"dither: frequency {settings.frequency:g} Hz is above half the control rate ({nyquist:g} Hz)"
            )
        if settings.hold and model is None:
            raise ValueError("dither: the stuck-base hold needs the controller's model")
        self.inner = inner
        self.name = inner.name
        self.settings = settings
        self.period = period
        self.model = model
        self._t_prev = 0.0
        # Per case (a float for the scalar path, arrays for the batch): the angle envelope (rad), the peak-held
        # |θ̇_p| (rad/s), whether the hold is engaged, whether the base has shown it is free (latched).
        self._env: Any = None
        self._rate: Any = None
        self.holding: Any = False
        self.free: Any = False
        self.last_dither: Any = 0.0  # the torque (N·m) the last call added: the log's "dither" figure

    # --- the waveform and the fade -----------------------------------------------------------------------
    def waveform(self, t: float) -> float:
        """The unit waveform at time ``t`` (s): ±1 (square) or sin(2π f t)."""
        f = self.settings.frequency
        if self.settings.waveform == "sine":
            return math.sin(2.0 * math.pi * f * t)
        return 1.0 if math.floor(2.0 * f * t + _EDGE) % 2 == 0 else -1.0

    def fade(self, env: float) -> float:
        """The fade s ∈ [0, 1] at envelope ``env`` (rad); 1 when the fade is off."""
        s = self.settings
        if not s.fade_full:
            return 1.0
        return min(1.0, max(0.0, (env - s.fade_zero) / (s.fade_full - s.fade_zero)))

    def fade_batch(self, env: np.ndarray) -> np.ndarray:
        """``fade`` per case."""
        s = self.settings
        if not s.fade_full:
            return np.ones_like(env)
        return np.asarray(np.clip((env - s.fade_zero) / (s.fade_full - s.fade_zero), 0.0, 1.0))

    def _decays(self, t: float) -> tuple[float, float]:
        dt = t - self._t_prev
        self._t_prev = t
        # A clock that steps back (a new run without reset) decays nothing rather than growing an envelope.
        if dt <= 0.0:
            return 1.0, 1.0
        return math.exp(-dt / self.settings.fade_time), math.exp(-dt / self.settings.hold_rate_time)

    def _hold_torque(self, tp: Any, ta: Any, wa: Any, xp: Any) -> Any:
        """PD on θ_a to the CoM-over-pivot posture of θ_p (``coulomb.neutral_posture``), elbow gravity cancelled."""
        m = self.model
        assert m is not None
        s = self.settings
        ratio = m.grav_p / m.grav_a
        arg = ratio * xp.sin(tp)
        target = -tp - xp.arcsin(xp.clip(arg, -1.0, 1.0)) if xp is np else -tp - math.asin(min(1.0, max(-1.0, arg)))
        return -m.grav_a * xp.sin(tp + ta) - s.hold_kp * (ta - target) - s.hold_kd * wa

    # --- the Controller interface -----------------------------------------------------------------------
    def torque(self, state: JointState, t: float) -> float:
        s = self.settings
        u = self.inner.torque(state, t)
        tp, ta = wrap(state[0]), wrap(state[1])
        wp, wa = float(state[2]), float(state[3])
        e = max(abs(tp), abs(ta))
        d_env, d_rate = self._decays(t)
        # A non-finite sample must not latch an envelope (NaN would stick in the max forever): it is skipped.
        if self._env is None:
            self._env = e if math.isfinite(e) else 0.0
            # Until it has been seen slow, the base counts as moving: a start at rest is not a stuck base.
            self._rate = max(abs(wp), s.hold_rate_exit) if math.isfinite(wp) else s.hold_rate_exit
        else:
            self._env = max(e, self._env * d_env) if math.isfinite(e) else self._env * d_env
            self._rate = max(abs(wp), self._rate * d_rate) if math.isfinite(wp) else self._rate * d_rate
        d = s.amplitude * self.fade(self._env) * self.waveform(t)
        if s.hold:
            if abs(wp) > s.hold_rate_exit:
                self.free = self.free or self.holding
                self.holding = False
            elif not self.free and self._rate < s.hold_rate_enter and abs(tp) < s.hold_angle:
                self.holding = True
            if self.holding:
                self.last_dither = 0.0
                return float(self._hold_torque(tp, ta, wa, math))
            if self.free:
                d = 0.0
        self.last_dither = d
        return u + d

    def torque_batch(self, state: JointState, t: float) -> np.ndarray:
        s = self.settings
        u = np.asarray(self.inner.torque_batch(state, t), dtype=float)
        tp = wrap_array(np.asarray(state[0], dtype=float))
        ta = wrap_array(np.asarray(state[1], dtype=float))
        wp = np.asarray(state[2], dtype=float)
        wa = np.asarray(state[3], dtype=float)
        e = np.maximum(np.abs(tp), np.abs(ta))
        d_env, d_rate = self._decays(t)
        fresh = not (isinstance(self._env, np.ndarray) and self._env.shape == e.shape)
        if fresh:
            self._env = np.where(np.isfinite(e), e, 0.0)
            self._rate = np.fmax(np.abs(wp), s.hold_rate_exit)
            self.holding = np.zeros(e.shape, dtype=bool)
            self.free = np.zeros(e.shape, dtype=bool)
        else:
            self._env = np.fmax(e, self._env * d_env)
            self._rate = np.fmax(np.abs(wp), self._rate * d_rate)
        d = s.amplitude * self.fade_batch(self._env) * self.waveform(t)
        if not s.hold:
            self.last_dither = d
            return np.asarray(u + d)
        leave = np.abs(wp) > s.hold_rate_exit
        self.free = self.free | (self.holding & leave)
        enter = ~self.free & (self._rate < s.hold_rate_enter) & (np.abs(tp) < s.hold_angle)
        self.holding = (self.holding | enter) & ~leave
        d = np.where(self.free | self.holding, 0.0, d)
        self.last_dither = d
        return np.asarray(np.where(self.holding, self._hold_torque(tp, ta, wa, np), u + d))

    def reset(self) -> None:
        self.inner.reset()
        self._t_prev = 0.0
        self._env = None
        self._rate = None
        self.holding = False
        self.free = False
        self.last_dither = 0.0

    def telemetry(self) -> VirtualInputs | None:
        """The wrapped law's: a dither changes the torque, not the law's internal quantities; the dither
        itself is ``last_dither`` (and ``holding``: whether the stuck-base hold replaced the law)."""
        return self.inner.telemetry()

    def after_command(self) -> None:
        self.inner.after_command()

    def bind_estimator(self, estimator: Any) -> None:
        """Hand the Kalman stage's filter to a law that reads its disturbance (the MPC), as if unwrapped."""
        bind = getattr(self.inner, "bind_estimator", None)
        if callable(bind):
            bind(estimator)

    def close(self) -> None:
        close = getattr(self.inner, "close", None)
        if callable(close):
            close()

    @property
    def stats(self) -> Any:
        return getattr(self.inner, "stats", None)


def with_dither(law: BatchController, cfg: AcrobotConfig, period: float | None = None) -> BatchController:
    """``law`` with ``cfg.controller.dither`` added (its amplitude 0, the default, returns ``law`` unchanged).

    At the config's own rate (``period`` None: ``1/sim.control_rate``) a frequency above half that rate is a
    ValueError. ``period``: the period (s) the law is called at when it is another (the bus loop's, the robust
    study's slower control-rate levels); there a frequency above half the rate is lowered to half the rate,
    the fastest zero-mean wave that rate can make (a square wave alternating every call), rather than aliased."""
    s = cfg.controller.dither
    if not s.enabled:
        return law
    model = AcrobotModel.from_params(cfg.controller_model)
    if period is None:
        return DitherController(law, s, 1.0 / cfg.sim.control_rate, model)
    if s.frequency > 0.5 / period:
        s = s.model_copy(update={"frequency": 0.5 / period})
    return DitherController(law, s, period, model)


__all__ = ["DitherController", "with_dither"]
