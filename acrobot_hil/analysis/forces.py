"""Equivalent tangential and radial forces at the CoM (paper section III, last paragraph).

Formulation (our reading; the paper gives one sentence): treat the whole
Acrobot as its CoM, a point mass m_s at polar position (θ_s, r_s) about the
base. Newton for the whole system gives

    m_s a_CoM = F_base + m_s g_vec + F_tip,

where F_base is the force the base pivot exerts. The active torque τ_a is
internal, so it acts on the CoM only through F_base; its polar components are
the "equivalent tangential and radial forces at the CoM":

    F_t = F_base · e_θ = m_s (r_s θ̈_s + 2 ṙ_s θ̇_s) − m_s g sin θ_s − F_tip · e_θ
    F_r = F_base · e_r = m_s (r̈_s − r_s θ̇_s²)   + m_s g cos θ_s − F_tip · e_r

with e_r = (x, y)/r_s and e_θ = (−y, x)/r_s (θ_s = −atan2(x, y), CCW positive).
r_s F_t = d/dt(m_s r_s² θ̇_s) − m_s g r_s sin θ_s − τ_tip is "the torque about the
base" that the internal motion driven by τ_a exerts on the CoM pendulum
(minus the rate of the angular momentum about the CoM, since L̇_base itself
is only gravity and the tip force); dividing it by r_s gives F_t, as the
paper prescribes. The CoM acceleration comes from the recorded plant model
(``acrobot_hil.dynamics.accelerations``) for the logged state and a given
torque, so the same formula gives the forces implied by the commanded torque
and by the measured torque.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from acrobot_hil.dynamics import AcrobotModel, accelerations


class ComForces(NamedTuple):
    theta_s: np.ndarray  # rad
    r_s: np.ndarray  # m
    f_t: np.ndarray  # N, tangential (CCW positive)
    f_r: np.ndarray  # N, radial (outward positive)
    tau_base: np.ndarray  # N·m, r_s F_t
    ax: np.ndarray  # m/s², CoM acceleration
    ay: np.ndarray


def com_forces(
    m: AcrobotModel,
    tp: np.ndarray,
    ta: np.ndarray,
    wp: np.ndarray,
    wa: np.ndarray,
    tau_a: np.ndarray,
    fx: np.ndarray | float = 0.0,
    fy: np.ndarray | float = 0.0,
) -> ComForces:
    """Equivalent CoM forces implied by torque ``tau_a`` in the logged states (see module docstring)."""
    ap, aa = accelerations(m, tp, ta, wp, wa, tau_a, fx, fy, xp=np)
    ms = m.total_mass
    k_p = (m.m_p * m.lc_p + m.m_a * m.l_p) / ms
    k_a = m.m_a * m.lc_a / ms
    s_p, c_p = np.sin(tp), np.cos(tp)
    q = tp + ta
    s_q, c_q = np.sin(q), np.cos(q)
    wq = wp + wa
    aq = ap + aa
    x = -k_p * s_p - k_a * s_q
    y = k_p * c_p + k_a * c_q
    ax = -k_p * (c_p * ap - s_p * wp * wp) - k_a * (c_q * aq - s_q * wq * wq)
    ay = -k_p * (s_p * ap + c_p * wp * wp) - k_a * (s_q * aq + c_q * wq * wq)
    r = np.hypot(x, y)
    # Base reaction = total force − gravity − tip force.
    bx = ms * ax - np.asarray(fx)
    by = ms * ay + ms * m.g - np.asarray(fy)
    f_r = (bx * x + by * y) / r
    f_t = (-bx * y + by * x) / r
    return ComForces(-np.arctan2(x, y), r, f_t, f_r, r * f_t, ax, ay)
