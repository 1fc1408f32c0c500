"""Certainty-equivalence adaptive LQR: identify the plant online, re-solve the LQR on the estimate.

Why. The nominal LQR's linear closed loop on the true plant is stable only within about ±11 % of the masses and
−5 %/+4 % of l_p (``acrobot-hil margins``): at the upright the τ_a → θ_a transfer has a right-half-plane zero
0.016 1/s from an unstable pole, and every parameter moves that gap. No fixed law tuned on the nominal model
survives ±12.5 % (issue 12 section 4). This law starts as the nominal ``lqr`` and re-identifies the plant while
it balances, so its model error shrinks to what the data leaves.

What it learns: the base parameters π = (a_pp, a_pa, a_aa, a_c, k_p, k_a, v_p, v_a) of ``sysid.regressor``
(Coulomb friction left out), in the full nonlinear equations of motion M(q) q̈ + c(q, q̇) + V q̇ − g(q) = (0, τ_a),
which are linear in π. Each control tick k gives two rows centred at k−1 (``raw_rows``): the central first and
second differences of the measured angles, and the mean torque (u[k−2] + u[k−1])/2 (the zero-order-held torque
the second difference integrates, with the triangle's weights). The nonlinear rows, not the upright's linear
ones: under the nominal gain a 1° start sends θ_a 0.4 rad out, where the linear rows put M 50 % low (measured).
Every column, and the torque, passes through the same two first-order low-passes (``filter_time``): a linear
filter from a zero state keeps a linear equation exact, so this costs no bias, only a delay of 2·filter_time.

A recursive least squares (prior = the nominal model, ``prior_fraction`` of each value) updates π every tick.
Every ``update_period`` the LQR (``controller.lqr``'s weights, continuous ARE) is re-solved on the upright
linearisation of π (``upright_map``: M at cos θ_a = 1, K_p = g(k_p + k_a), K_a = g k_a, V) and blended into the
gain in use, if it passes three guards: excitation (every upright inertia and gravity constant's standard
deviation has shrunk to ``confidence`` of its prior), bounds (each within ±``bound`` of nominal, M positive
definite) and a stable design (the re-solved loop is stable on the estimate's model). Until then, and whenever a
guard fails, the gain in use stays. A known probing multisine (``probe_amplitude`` N·m per sine) on the elbow
supplies excitation for the first ``probe_duration`` s; for the first ``learn_time`` s the probe acts alone (no
feedback: at l_p × 0.875 the nominal gain diverges at 30 1/s, the open-loop plant at 7.8 1/s), then the gain
starts from the estimate if it is trusted by then, else from the nominal model.

What it does not do: no Coulomb friction; a constant plant (forgetting 1 by default); on the realistic sensing
(quantised angles, motor lag) the least squares is biased and the law falls (docs/adaptive.md, with numbers).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence

import numpy as np

from acrobot_hil.config.adaptive import AdaptiveSettings
from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.control.adaptive_model import (
    PARAMETERS,
    PHYSICAL_IDX,
    UPRIGHT,
    FloatArray,
    RecursiveLeastSquares,
    base_parameters,
    linear_model,
    row_terms,
    upright_map,
)
from acrobot_hil.control.batch import BatchController, wrap
from acrobot_hil.control.linearise import without_coulomb
from acrobot_hil.control.lqr import lqr_gain
from acrobot_hil.dynamics import AcrobotModel
from acrobot_hil.dynamics.state import JointState

# The ARE is re-solved only once an upright constant has moved by more than this fraction since the last solve.
_RESOLVE = 1e-4


class AdaptiveLqrController(BatchController):
    """τ_a = −K̂ x + probe(t), K̂ the LQR of the model identified so far (the nominal LQR until it is trusted)."""

    name = "adaptive-lqr"

    def __init__(self, cfg: AcrobotConfig, settings: AdaptiveSettings | None = None) -> None:
        if settings is None:
            settings = cfg.controller.adaptive
        self.settings = s = settings
        w = cfg.controller.lqr
        self.Q = np.diag(w.q)
        self.R = np.array([[w.r]])
        self.dt = 1.0 / cfg.sim.control_rate
        self.limit = cfg.limits.torque
        model = AcrobotModel.from_params(without_coulomb(cfg.controller_model))
        self.g = model.g
        self.T = upright_map(model.g)
        self.pi_nominal = base_parameters(model)
        self.theta_nominal = self.T @ self.pi_nominal
        self._nominal = self.theta_nominal.tolist()
        self._phi = np.empty(len(PARAMETERS))  # one buffer for the rows handed to the least squares (read, not kept)
        prior_std = np.abs(self.pi_nominal) * s.prior_fraction
        prior_std[[6, 7]] = s.prior_viscous
        self.rls = RecursiveLeastSquares(self.pi_nominal, prior_std, s.noise, s.forgetting)
        self._prior_var = np.diag(self.T @ self.rls.p0 @ self.T.T)
        self._prior_var_list = self._prior_var.tolist()
        self._T_nonzero = [[(j, float(v)) for j, v in enumerate(row) if v != 0.0] for row in self.T]
        A, B = linear_model(self.theta_nominal)
        self.K_nominal = lqr_gain(A, B, self.Q, self.R)[0]
        self._alpha = 1.0 - math.exp(-s.update_period / s.blend_time) if s.blend_time > 0 else 1.0
        self._every = max(1, round(s.update_period / self.dt))
        self._learn_time = s.learn_time
        self._a = self.dt / (s.filter_time + self.dt)
        rng = np.random.default_rng([s.seed, 0xAD7])
        self._phases = rng.uniform(0.0, 2.0 * math.pi, len(s.probe_frequencies))
        self._omegas = 2.0 * math.pi * np.asarray(s.probe_frequencies, dtype=float)
        self._probe = [(float(w), float(p)) for w, p in zip(self._omegas, self._phases, strict=True)]
        self._batch: list[AdaptiveLqrController] = []
        self.reset()

    def reset(self) -> None:
        self.rls.reset()
        self.K = self.K_nominal.copy()
        self._k = [float(v) for v in self.K]  # K as floats: the per-tick product without a numpy call
        self._hist: list[tuple[float, float]] = []  # the last two angle pairs (θ_p, θ_a) as measured
        self._u0 = self._u1 = 0.0  # the torques applied over the last two periods (clamped)
        # The two low-pass stages' states of the rows' nine distinct entries (``row_terms``), as floats: nine scalar
        # updates a tick cost less than the numpy calls on a (2, 9) array, and are the same operations.
        self._f1 = [0.0] * 9
        self._f2 = [0.0] * 9
        self._ticks = 0
        self._solved: tuple[FloatArray, FloatArray] | None = None  # (estimate, its gain) of the last ARE solved
        self.accepted = 0  # gain updates that passed every guard
        self.rejected = 0  # updates a guard refused (after the excitation test passed)
        self.first_accepted: float | None = None  # time (s) of the first accepted update
        for c in self._batch:
            c.reset()

    @property
    def pi(self) -> FloatArray:
        """The current estimate of the base parameters, in ``PARAMETERS`` order."""
        return self.rls.theta.copy()

    @property
    def theta(self) -> FloatArray:
        """The current estimate of the upright constants, in ``UPRIGHT`` order."""
        return np.asarray(self.T @ self.rls.theta)

    def shrink(self) -> FloatArray:
        """Each upright constant's standard deviation now, as a fraction of its prior's (1 = nothing learned)."""
        return np.array(self._shrink(range(len(UPRIGHT))))

    def _shrink(self, rows: Sequence[int]) -> list[float]:
        # diag(T P Tᵀ) from T's few non-zeros (at most two a row): a handful of products on floats where the
        # matrix products cost several numpy calls every update_period.
        P = self.rls.P.tolist()
        out = []
        for i in rows:
            nz = self._T_nonzero[i]
            var = sum(a * b * P[j][k] for j, a in nz for k, b in nz)
            out.append(math.sqrt(max(var, 0.0) / self._prior_var_list[i]))
        return out

    def probe(self, t: float) -> float:
        s = self.settings
        if s.probe_amplitude == 0.0 or t >= s.probe_duration:
            return 0.0
        return s.probe_amplitude * sum(math.sin(w * t + p) for w, p in self._probe)

    def _identify(self, tp: float, ta: float) -> None:
        hist = self._hist
        if len(hist) < 2:
            hist.append((tp, ta))
            return
        (p0, a0), (p1, a1) = hist
        hist[0] = hist[1]
        hist[1] = (tp, ta)
        raw = row_terms(p0, a0, p1, a1, tp, ta, 0.5 * (self._u0 + self._u1), self.dt, self.g)
        a = self._a
        f1 = [f + a * (x - f) for f, x in zip(self._f1, raw, strict=True)]
        f2 = [f + a * (x - f) for f, x in zip(self._f2, f1, strict=True)]
        self._f1, self._f2 = f1, f2
        ap, aa, x_p, grav_p, grav_pa, wp, x_a, wa, tau = f2
        rls, phi = self.rls, self._phi
        rls.forget()
        phi[:] = (ap, aa, 0.0, x_p, grav_p, grav_pa, wp, 0.0)
        rls.update(phi, 0.0)
        phi[:] = (0.0, ap, aa, x_a, 0.0, grav_pa, 0.0, wa)
        rls.update(phi, tau)

    def _trusted_gain(self) -> FloatArray | None:
        """The LQR gain of the current estimate, or None where a guard refuses it."""
        # The guards on floats (the same comparisons as on arrays, without a numpy call each).
        s = self.settings
        th = self.theta
        if not all(v <= s.confidence for v in self._shrink(PHYSICAL_IDX)):
            return None
        self.rejected += 1  # undone below if every other guard passes
        t = th.tolist()
        if not all(math.isfinite(v) for v in t):
            return None
        within = all(abs(t[i] / self._nominal[i] - 1.0) <= s.bound for i in PHYSICAL_IDX)
        if not within or t[0] * t[2] - t[1] * t[1] <= 0.0:
            return None
        if self._solved is not None:
            done, K_done = self._solved
            d = done.tolist()
            if max(abs(t[i] / d[i] - 1.0) for i in PHYSICAL_IDX) <= _RESOLVE:
                self.rejected -= 1
                return K_done  # the estimate has not moved: the last design still holds (and costs no ARE)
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
        tp, ta, wp, wa = state
        return self._tick(float(tp), float(ta), float(wp), float(wa), t)

    def _tick(self, tp: float, ta: float, wp: float, wa: float, t: float) -> float:
        """One control period on plain floats (``torque``'s body; ``torque_batch`` calls it per case)."""
        if not (math.isfinite(tp) and math.isfinite(ta) and math.isfinite(wp) and math.isfinite(wa)):
            # No estimate from a broken measurement, and no torque on it: the safety layer takes it from here.
            return 0.0
        # The differences take the angles as measured (unwrapped): a wrap between two samples is a 2π step.
        self._identify(tp, ta)
        self._ticks += 1
        learning = t < self._learn_time
        if self._ticks % self._every == 0:
            K = self._trusted_gain()
            if K is not None:
                # While learning the gain is not applied, so nothing needs smoothing: take the new one whole.
                self.K = K if learning else self.K + self._alpha * (K - self.K)
                self._k = [float(v) for v in self.K]
                self.accepted += 1
                if self.first_accepted is None:
                    self.first_accepted = t
        # The learning phase: the probe alone (the nominal gain can diverge faster than the open-loop plant:
        # 30 1/s against 7.8 1/s at l_p × 0.875, docs/adaptive.md), then the trusted gain, else the nominal one.
        if learning:
            u = self.probe(t)
        else:
            k = self._k
            u = -(k[0] * wrap(tp) + k[1] * wrap(ta) + k[2] * wp + k[3] * wa) + self.probe(t)
        # What the drive applies over the next period: the host clamps to limits.torque.
        self._u0, self._u1 = self._u1, min(self.limit, max(-self.limit, u))
        return u

    def torque_batch(self, state: JointState, t: float) -> np.ndarray:
        # One scalar law per case: each learns its own plant (the robust study's cases differ in theirs).
        tp = np.atleast_1d(np.asarray(state.theta_p, dtype=float))
        n = tp.size
        while len(self._batch) < n:
            saved, self._batch = self._batch, []
            try:
                c = copy.deepcopy(self)
            finally:
                self._batch = saved
            c.reset()
            self._batch.append(c)
        cols = [np.broadcast_to(np.asarray(v, dtype=float), tp.shape).ravel().tolist() for v in state]
        laws = self._batch[:n]
        return np.array([c._tick(a, b, w, v, t) for c, a, b, w, v in zip(laws, *cols, strict=True)])


__all__ = ["AdaptiveLqrController"]
