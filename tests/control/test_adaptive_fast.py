"""The adaptive LQR's fast tick (control/adaptive.py) computes what the reference tick computed.

The reference below is the law's per-tick code as it stood before the fast path (HEAD ce8e0e1), kept verbatim:
numpy arrays per sample, two rank-one RLS updates a tick as expressions, the guards on arrays, the probe
through ``np.sin``. It subclasses the law only for its constructor (settings, nominal gain, prior), so the two
differ exactly where the fast path changed the code.

Why 1e-9 N·m and not bit-equality: the fast path does the same floating-point operations in the same order,
except the probe's sines (``math.sin`` against ``np.sin``, which may differ in the last bit), the 4-term gain
product (a Python sum against BLAS's) and the excitation guard's variances (from T's non-zeros against two
matrix products). On this host the torques agree bit for bit (printed with -s). Bit-equality is not asserted
because the covariance-form least squares amplifies round-off: P collapses from the prior by orders of
magnitude in its first rows, and a scratch block update of several rows at once (the same estimate in exact
arithmetic, not kept) moved the torque by 1.9e-9 N·m on the l_p × 0.875 run. Below 1e-9 N·m a difference can only be
round-off of that kind; the real changes tried (the torque column's mean, the gain blend, one sign in a row)
moved it by 19 N·m or more.

Run as a script, it prints the cost of a tick, fast path against this reference.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from acrobot_hil.config.adaptive import AdaptiveSettings
from acrobot_hil.config.loader import load_config
from acrobot_hil.config.models import AcrobotConfig, ControllerConfig, InitialState
from acrobot_hil.control.adaptive import AdaptiveLqrController
from acrobot_hil.control.adaptive_model import (
    PHYSICAL,
    RecursiveLeastSquares,
    linear_model,
    raw_rows,
)
from acrobot_hil.control.batch import wrap
from acrobot_hil.control.lqr import lqr_gain
from acrobot_hil.dynamics.state import JointState
from acrobot_hil.robustness.study import seeded_starts
from acrobot_hil.sim.offline import simulate

CONFIG = Path(__file__).resolve().parents[2] / "configs" / "evidence-150.yaml"
TOLERANCE = 1e-9  # N·m (the module docstring says why)


class ReferenceRls(RecursiveLeastSquares):
    """The least squares of ce8e0e1, verbatim: each step an expression with its temporaries."""

    def update(self, phi: np.ndarray, y: float) -> None:
        p_phi = self.P @ phi
        gain = p_phi / (1.0 + float(phi @ p_phi))
        self.theta = self.theta + gain * (y - float(phi @ self.theta))
        self.P = self.P - np.outer(gain, p_phi)

    def forget(self) -> None:
        if self.forgetting < 1.0:
            self.P = self.P / self.forgetting


def _reference_rls(rls: RecursiveLeastSquares) -> ReferenceRls:
    # The same prior (the law built it), with the reference's arithmetic.
    ref = ReferenceRls.__new__(ReferenceRls)
    ref.__dict__.update(rls.__dict__)
    ref.reset()
    return ref


class ReferenceAdaptive(AdaptiveLqrController):
    """The per-tick path of ce8e0e1, verbatim (reset, probe, _identify, the guards, torque, the least squares)."""

    def __init__(self, cfg: AcrobotConfig, settings: AdaptiveSettings) -> None:
        super().__init__(cfg, settings)
        self.rls = _reference_rls(self.rls)

    def reset(self) -> None:
        super().reset()
        self._q: list[np.ndarray] = []
        self._u: list[float] = [0.0, 0.0]
        self._f1_ref = np.zeros((2, 9))
        self._f2_ref = np.zeros((2, 9))

    def probe(self, t: float) -> float:
        s = self.settings
        if s.probe_amplitude == 0.0 or t >= s.probe_duration:
            return 0.0
        return s.probe_amplitude * float(np.sum(np.sin(self._omegas * t + self._phases)))

    def _identify_reference(self, q: np.ndarray) -> None:
        self._q.append(q)
        if len(self._q) > 3:
            del self._q[0]
        if len(self._q) < 3:
            return
        raw = _raw_rows_reference(self._q[0], self._q[1], self._q[2], 0.5 * (self._u[0] + self._u[1]), self.dt, self.g)
        self._f1_ref += self._a * (raw - self._f1_ref)
        self._f2_ref += self._a * (self._f1_ref - self._f2_ref)
        self.rls.forget()
        for row in self._f2_ref:
            self.rls.update(row[:8], float(row[8]))

    def _trusted_gain(self) -> np.ndarray | None:
        s = self.settings
        th = self.theta
        if not bool(np.all(self.shrink()[PHYSICAL] <= s.confidence)):
            return None
        self.rejected += 1
        if not bool(np.all(np.isfinite(th))):
            return None
        rel = th[PHYSICAL] / self.theta_nominal[PHYSICAL] - 1.0
        if not bool(np.all(np.abs(rel) <= s.bound)) or th[0] * th[2] - th[1] * th[1] <= 0.0:
            return None
        if self._solved is not None:
            done, K_done = self._solved
            if float(np.max(np.abs(th[PHYSICAL] / done[PHYSICAL] - 1.0))) <= 1e-4:
                self.rejected -= 1
                return K_done
        try:
            A, B = linear_model(th)
            K = lqr_gain(A, B, self.Q, self.R)[0]
        except (np.linalg.LinAlgError, ValueError):
            return None
        if not bool(np.all(np.isfinite(K))) or float(np.max(np.linalg.eigvals(A - B @ K[None, :]).real)) >= 0.0:
            return None
        self.rejected -= 1
        self._solved = (th.copy(), np.asarray(K))
        return np.asarray(K)

    def torque(self, state: JointState, t: float) -> float:
        raw = np.array([float(v) for v in state])
        if not bool(np.all(np.isfinite(raw))):
            return 0.0
        q = raw[:2]
        x = np.array([wrap(q[0]), wrap(q[1]), raw[2], raw[3]])
        self._identify_reference(q)
        self._ticks += 1
        learning = t < self.settings.learn_time
        if self._ticks % self._every == 0:
            K = self._trusted_gain()
            if K is not None:
                self.K = K if learning else self.K + self._alpha * (K - self.K)
                self.accepted += 1
                if self.first_accepted is None:
                    self.first_accepted = t
        u = (0.0 if learning else -float(self.K @ x)) + self.probe(t)
        self._u = [self._u[1], min(self.limit, max(-self.limit, u))]
        return u


def _raw_rows_reference(q0: np.ndarray, q1: np.ndarray, q2: np.ndarray, tau: float, dt: float, g: float) -> np.ndarray:
    ap, aa = (q2 - 2.0 * q1 + q0) / (dt * dt)
    wp, wa = (q2 - q0) / (2.0 * dt)
    tp, ta = q1
    c, s = math.cos(ta), math.sin(ta)
    s_p, s_pa = math.sin(tp), math.sin(tp + ta)
    return np.array(
        [
            [ap, aa, 0.0, 2.0 * c * ap + c * aa - s * (2.0 * wp * wa + wa * wa), -g * s_p, -g * s_pa, wp, 0.0, 0.0],
            [0.0, ap, aa, c * ap + s * wp * wp, 0.0, -g * s_pa, 0.0, wa, tau],
        ]
    )


def _cfg(scale: dict[str, float], start: int, duration: float) -> AcrobotConfig:
    base = load_config(CONFIG)
    s0 = seeded_starts(8, 0, math.radians(0.5), math.radians(1.0))
    ctl = ControllerConfig(**{**base.controller.__dict__, "kind": "lqr", "model": base.plant.scaled(**scale)})
    init = InitialState(theta_p=float(s0.theta_p[start]), theta_a=float(s0.theta_a[start]))
    sim = base.sim.model_copy(update={"duration": duration, "initial": init})
    return base.model_copy(update={"controller": ctl, "sim": sim})


def _raw_torques(cfg: AcrobotConfig, law: AdaptiveLqrController) -> np.ndarray:
    # tau_raw: the law's own output, before the drive's clamp.
    return np.array([s.tau_raw for s in simulate(cfg, law).samples])


@pytest.mark.parametrize(
    ("scale", "start", "settings"),
    [
        ({"l_p": 0.875}, 0, AdaptiveSettings()),
        ({"l_a": 1.03}, 3, AdaptiveSettings()),
        # Forgetting, a period that is not a multiple of the block and a longer filter: the block's weights.
        ({"m_a": 0.97}, 5, AdaptiveSettings(forgetting=0.999, update_period=0.011, filter_time=0.005)),
    ],
)
def test_fast_tick_gives_the_reference_torques(scale: dict[str, float], start: int, settings: AdaptiveSettings) -> None:
    cfg = _cfg(scale, start, 1.0)
    fast, ref = AdaptiveLqrController(cfg, settings), ReferenceAdaptive(cfg, settings)
    got, want = _raw_torques(cfg, fast), _raw_torques(cfg, ref)
    assert got.shape == want.shape == (1000,)
    # The run must exercise what the fast path changed: feedback after learning, accepted and blended gains.
    assert fast.accepted > 10 and fast.first_accepted is not None and fast.first_accepted < 0.1
    assert np.max(np.abs(want)) > 5.0
    print(f"{scale} max |Δτ| = {np.max(np.abs(got - want)):.3e} N·m")
    np.testing.assert_allclose(got, want, rtol=0.0, atol=TOLERANCE)
    assert (fast.accepted, fast.rejected, fast.first_accepted) == (ref.accepted, ref.rejected, ref.first_accepted)
    np.testing.assert_allclose(fast.pi, ref.pi, rtol=1e-9)


@pytest.mark.parametrize("forgetting", [1.0, 0.97])
def test_in_place_update_is_the_expression_form(forgetting: float) -> None:
    rng = np.random.default_rng(7)
    truth = np.array([10.0, 2.0, 1.9, 3.0, 11.0, 4.0, 0.1, 0.2])
    fast = RecursiveLeastSquares(truth * 1.3, np.abs(truth) * 0.3, noise=0.02, forgetting=forgetting)
    ref = _reference_rls(RecursiveLeastSquares(truth * 1.3, np.abs(truth) * 0.3, noise=0.02, forgetting=forgetting))
    for _ in range(300):
        phi = rng.normal(size=8)
        y = float(phi @ truth + rng.normal(scale=0.02))
        fast.forget()
        ref.forget()
        fast.update(phi, y)
        ref.update(phi, y)
    np.testing.assert_allclose(fast.theta, ref.theta, rtol=1e-12, atol=0.0)
    np.testing.assert_allclose(fast.P, ref.P, rtol=1e-12, atol=1e-15 * float(np.max(np.abs(ref.P))))
    assert np.max(np.abs(fast.theta - truth)) < 0.05  # it learnt


def test_raw_rows_match_the_array_form() -> None:
    rng = np.random.default_rng(5)
    for _ in range(20):
        q0, q1, q2 = (rng.normal(scale=0.5, size=2) for _ in range(3))
        tau = float(rng.normal(scale=20.0))
        np.testing.assert_array_equal(
            raw_rows(q0, q1, q2, tau, 1e-3, 9.81), _raw_rows_reference(q0, q1, q2, tau, 1e-3, 9.81)
        )


if __name__ == "__main__":
    # The cost of a tick, fast path against this reference, in one process on the same replayed measurements:
    # OPENBLAS_NUM_THREADS=1 python tests/control/test_adaptive_fast.py (docs/adaptive.md, "Cost").
    from acrobot_hil.control.adaptive_study import tick_cost

    run = _cfg({"l_p": 0.875}, 0, 10.0)
    for _ in range(2):
        fast = tick_cost(run, AdaptiveLqrController)
        ref = tick_cost(run, lambda c: ReferenceAdaptive(c, AdaptiveSettings()))
        print(f"adaptive-lqr {fast * 1e3:.4f} ms, reference {ref * 1e3:.4f} ms CPU per tick: {ref / fast:.2f} x")
