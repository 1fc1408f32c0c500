"""Collocated partial feedback linearisation (Spong 1995) with an LQR outer loop.

τ_a = (M_aa − M_pa²/M_pp)·v − M_pa b_p/M_pp + b_a makes θ̈_a = v exactly on the model. The
passive joint then obeys θ̈_p = −(M_pa v + b_p)/M_pp. The outer loop v = −K x is an LQR on that
reduced system linearised at upright (weights ``pfl.q``/``pfl.r``), clamped to ``pfl.v_limit``.
"""

from __future__ import annotations

import math

import numpy as np

from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.control.batch import BatchController, wrap, wrap_array
from acrobot_hil.control.linearise import jacobians
from acrobot_hil.control.lqr import lqr_gain
from acrobot_hil.dynamics import AcrobotModel, bias, mass_matrix
from acrobot_hil.dynamics.model import Num, friction_torques
from acrobot_hil.dynamics.state import JointState


def _reduced_field(m: AcrobotModel) -> object:
    def f(x: np.ndarray, v: float) -> np.ndarray:
        mm = mass_matrix(m, float(x[1]))
        b_p = bias(m, float(x[0]), float(x[1]), float(x[2]), float(x[3])).b_p
        if m.has_friction:
            b_p += friction_torques(m, float(x[2]), float(x[3]))[0]
        return np.array([x[2], x[3], -(mm.m_pa * v + b_p) / mm.m_pp, v])

    return f


def pfl_torque(m: AcrobotModel, tp: Num, ta: Num, wp: Num, wa: Num, v: Num, xp: object = math) -> Num:
    """The τ_a that gives θ̈_a = v on model ``m`` (floats with ``math``, arrays with ``numpy``)."""
    mm = mass_matrix(m, ta, xp)  # type: ignore[arg-type]
    b = bias(m, tp, ta, wp, wa, xp)  # type: ignore[arg-type]
    b_p, b_a = b.b_p, b.b_a
    if m.has_friction:
        f_p, f_a = friction_torques(m, wp, wa, xp)  # type: ignore[arg-type]
        b_p, b_a = b_p + f_p, b_a + f_a
    return (mm.m_aa - mm.m_pa * mm.m_pa / mm.m_pp) * v - mm.m_pa * b_p / mm.m_pp + b_a


class PflController(BatchController):
    """Spong's collocated PFL with v = clamp(−K x, ±v_limit)."""

    name = "pfl"

    def __init__(self, cfg: AcrobotConfig) -> None:
        g = cfg.controller.pfl
        self.model = AcrobotModel.from_params(cfg.controller_model)
        A, B = jacobians(_reduced_field(self.model), np.zeros(4), 0.0)  # type: ignore[arg-type]
        self.K = lqr_gain(A, B, np.diag(g.q), np.array([[g.r]]))
        self._k = tuple(float(v) for v in self.K[0])
        self._vmax = g.v_limit

    def torque(self, state: JointState, t: float) -> float:
        tp, ta, wp, wa = state
        k0, k1, k2, k3 = self._k
        v = -(k0 * wrap(tp) + k1 * wrap(ta) + k2 * wp + k3 * wa)
        v = self._vmax if v > self._vmax else (-self._vmax if v < -self._vmax else v)
        return float(pfl_torque(self.model, tp, ta, wp, wa, v))

    def torque_batch(self, state: JointState, t: float) -> np.ndarray:
        tp, ta, wp, wa = (np.asarray(s, dtype=float) for s in state)
        k0, k1, k2, k3 = self._k
        v = np.clip(-(k0 * wrap_array(tp) + k1 * wrap_array(ta) + k2 * wp + k3 * wa), -self._vmax, self._vmax)
        return np.asarray(pfl_torque(self.model, tp, ta, wp, wa, v, np), dtype=float)
