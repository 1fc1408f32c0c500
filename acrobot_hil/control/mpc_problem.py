"""The MPC's optimal-control problem, transcribed for CasADi: multiple shooting, RK4, SQP.

Why CasADi: it differentiates the very same equations the plant uses (``accelerations`` is
written once against an ``xp`` module, and CasADi's symbols provide sin/cos/tanh), builds the
sparse Hessian and Jacobians by algorithmic differentiation, and ships the QP solver. Its
compiled solve releases the GIL, which is what lets a background thread plan while the
1 kHz loop keeps running.

Problem, for x = (θ_p, θ_a, θ̇_p, θ̇_a), intervals of length h, input held on each interval:

    min  Σ_k h·[(x_k − x_eq)ᵀ Q (x_k − x_eq) + r (u_k − u_eq)²] + (x_N − x_eq)ᵀ P (x_N − x_eq)
    s.t. x_0 = measured state,  x_{k+1} = RK4(x_k, u_k, d̂),  |u_k| ≤ τ_max

with d̂ the observer's generalised disturbance, held constant over the horizon (offset-free
MPC), and P the continuous-time Riccati solution at upright for the same Q, r, so the short
horizon still sees the infinite-horizon cost to go. One SQP iteration per re-plan, started
from the previous plan shifted by one interval, is the real-time iteration scheme (Diehl,
Bock and Schlöder, 2005). Its QP uses the Gauss-Newton Hessian: the cost is quadratic, so
that is the cost's own Hessian, constant and positive definite, and every QP is convex. The
curvature of the dynamics (the Lagrangian's constraint terms) is left out; with one iteration
from zero multipliers it would be zero anyway, and leaving it out halves the solve time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray
from scipy.linalg import solve_continuous_are

from acrobot_hil.config.mpc import MpcSettings
from acrobot_hil.control.linearise import upright_linearisation
from acrobot_hil.dynamics import AcrobotModel, accelerations, mass_matrix

NX = 4
# qrqp: CasADi's own active-set QP solver, bundled with it. Its median solve on the Fig. 4 push
# was the fastest of those tried (qrqp, proxqp, daqp, qpoases; osqp failed to recover).
_QPSOL = "qrqp"
_QPSOL_OPTIONS: dict[str, bool] = {
    "print_iter": False,
    "print_header": False,
    "print_info": False,
    "error_on_fail": False,
}


@dataclass(frozen=True)
class Plan:
    """One solve's result: states (4 × N+1) and inputs (N,) on the interval grid."""

    states: NDArray[np.float64]
    inputs: NDArray[np.float64]
    ok: bool


def disturbed_dynamics(m: AcrobotModel) -> ca.Function:
    """ẋ = f(x, τ_a, d): the plant's equations plus a generalised force d = (d_p, d_a)."""
    x = ca.SX.sym("x", NX)
    u = ca.SX.sym("u")
    d = ca.SX.sym("d", 2)
    ap, aa = accelerations(m, x[0], x[1], x[2], x[3], u, 0.0, 0.0, xp=ca)
    mm = mass_matrix(m, x[1], xp=ca)  # add M⁻¹ d to the accelerations
    det = mm.m_pp * mm.m_aa - mm.m_pa * mm.m_pa
    ap = ap + (mm.m_aa * d[0] - mm.m_pa * d[1]) / det
    aa = aa + (mm.m_pp * d[1] - mm.m_pa * d[0]) / det
    return ca.Function("f", [x, u, d], [ca.vertcat(x[2], x[3], ap, aa)])


def rk4_interval(f: ca.Function, h: float, substeps: int) -> ca.Function:
    x = ca.SX.sym("x", NX)
    u = ca.SX.sym("u")
    d = ca.SX.sym("d", 2)
    s = h / substeps
    xn = x
    for _ in range(substeps):
        k1 = f(xn, u, d)
        k2 = f(xn + 0.5 * s * k1, u, d)
        k3 = f(xn + 0.5 * s * k2, u, d)
        k4 = f(xn + s * k3, u, d)
        xn = xn + (s / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return ca.Function("F", [x, u, d], [xn])


def terminal_weight(m: AcrobotModel, q: tuple[float, ...], r: float) -> NDArray[np.float64]:
    a, b = upright_linearisation(m)
    return np.asarray(solve_continuous_are(a, b, np.diag(q), np.array([[r]])))


class MpcProblem:
    """The transcribed problem and its solver; :meth:`solve` is one re-plan."""

    def __init__(
        self, m: AcrobotModel, settings: MpcSettings, torque_limit: float, *, exact_hessian: bool = False
    ) -> None:
        self.model = m
        self.n = n = settings.horizon_steps
        self.h = h = settings.step
        self.torque_limit = torque_limit
        step = rk4_interval(disturbed_dynamics(m), h, settings.rk4_substeps)
        q = np.diag(settings.q)
        p_term = terminal_weight(m, settings.q, settings.r)
        xs = ca.SX.sym("X", NX, n + 1)
        us = ca.SX.sym("U", n)
        x0 = ca.SX.sym("x0", NX)
        d = ca.SX.sym("d", 2)
        x_eq = ca.SX.sym("x_eq", NX)
        u_eq = ca.SX.sym("u_eq")
        cost = ca.SX(0.0)
        defects = [xs[:, 0] - x0]
        for k in range(n):
            e = xs[:, k] - x_eq
            cost += h * (ca.bilin(q, e, e) + settings.r * (us[k] - u_eq) ** 2)
            defects.append(step(xs[:, k], us[k], d) - xs[:, k + 1])
        e_n = xs[:, n] - x_eq
        cost += ca.bilin(p_term, e_n, e_n)
        nlp = {
            "x": ca.vertcat(ca.vec(xs), us),
            "p": ca.vertcat(x0, d, x_eq, u_eq),
            "f": cost,
            "g": ca.vertcat(*defects),
        }
        opts: dict[str, Any] = {
            "qpsol": _QPSOL,
            "max_iter": settings.sqp_iterations,
            "print_header": False,
            "print_iteration": False,
            "print_status": False,
            "print_time": False,
            "error_on_fail": False,
            # A state far outside the basin (a region-of-attraction sweep) overflows the prediction;
            # the solve then reports a non-finite plan, which the controller drops. No console spam.
            "show_eval_warnings": False,
            "qpsol_options": _QPSOL_OPTIONS,
        }
        if not exact_hessian:  # CasADi's default is the exact Hessian of the Lagrangian
            w, lam_f, lam_g = nlp["x"], ca.SX.sym("lam_f"), ca.SX.sym("lam_g", nlp["g"].shape[0])
            hessian = ca.hessian(cost, w)[0]  # constant: the cost is quadratic in the decision variables
            opts["hess_lag"] = ca.Function(
                "mpc_gauss_newton",
                [w, nlp["p"], lam_f, lam_g],
                [lam_f * hessian],
                ["x", "p", "lam_f", "lam_g"],
                ["hess_gamma_x_x"],
            )
        self._solver = ca.nlpsol("mpc", "sqpmethod", nlp, opts)
        self._n_x = n_x = NX * (n + 1)
        self._lbx = np.concatenate([np.full(n_x, -np.inf), np.full(n, -torque_limit)])
        self._ubx = np.concatenate([np.full(n_x, np.inf), np.full(n, torque_limit)])
        self._grav = m.grav_p + m.grav_a

    def equilibrium(self, d_p: float, d_a: float, max_lean: float) -> tuple[NDArray[np.float64], float]:
        """The upright-like posture that holds a constant generalised force (d_p, d_a).

        At rest, M q̈ = τ + d − b gives 0 = d_p + g_p sin θ_p + g_a sin(θ_p + θ_a) and
        τ_a = −d_a − g_a sin(θ_p + θ_a). The family has one free angle; we keep θ_a = 0, so the
        whole Acrobot leans as one rigid pendulum (the smallest lean that balances d_p).
        """
        s = max(-math.sin(max_lean), min(math.sin(max_lean), -d_p / self._grav))
        theta_p = math.asin(s)
        u = -d_a - self.model.grav_a * math.sin(theta_p)
        return np.array([theta_p, 0.0, 0.0, 0.0]), u

    def solve(self, x0: NDArray[np.float64], d: tuple[float, float], max_lean: float, warm: Plan | None) -> Plan:
        x_eq, u_eq = self.equilibrium(d[0], d[1], max_lean)
        if warm is None:
            guess_x = np.tile(x0.reshape(NX, 1), (1, self.n + 1))
            guess_u = np.full(self.n, u_eq)
        else:
            guess_x, guess_u = warm.states, warm.inputs
        w0 = np.concatenate([guess_x.ravel(order="F"), np.clip(guess_u, -self.torque_limit, self.torque_limit)])
        p = np.concatenate([x0, np.asarray(d, dtype=float), x_eq, [u_eq]])
        out = self._solver(x0=w0, p=p, lbx=self._lbx, ubx=self._ubx, lbg=0.0, ubg=0.0)
        w = np.asarray(out["x"], dtype=float).ravel()
        n_x = self._n_x
        states = w[:n_x].reshape((NX, self.n + 1), order="F")
        inputs = np.clip(w[n_x:], -self.torque_limit, self.torque_limit)
        ok = bool(np.isfinite(w).all())
        return Plan(states, inputs, ok)


def shifted(plan: Plan) -> Plan:
    """The warm start for the next interval: drop the first interval, repeat the last."""
    states = np.concatenate([plan.states[:, 1:], plan.states[:, -1:]], axis=1)
    inputs = np.concatenate([plan.inputs[1:], plan.inputs[-1:]])
    return Plan(states, inputs, plan.ok)
