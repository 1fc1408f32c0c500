"""Centre-of-mass kinematics: the variable-length single inverted pendulum of eqs 10–16."""

from __future__ import annotations

import math
from types import ModuleType
from typing import NamedTuple

from acrobot_hil.dynamics.model import AcrobotModel, Num


class ComState(NamedTuple):
    """CoM in Cartesian (x, y, ẋ, ẏ) and polar (θ_s, r_s, θ̇_s, ṙ_s) form; θ_s = −atan2(x, y)."""

    x: Num
    y: Num
    vx: Num
    vy: Num
    theta_s: Num
    r_s: Num
    omega_s: Num
    r_dot: Num


def com_state(
    m: AcrobotModel, theta_p: Num, theta_a: Num, omega_p: Num, omega_a: Num, xp: ModuleType = math
) -> ComState:
    ms = m.total_mass
    s_p, c_p = xp.sin(theta_p), xp.cos(theta_p)
    s_q, c_q = xp.sin(theta_p + theta_a), xp.cos(theta_p + theta_a)
    k_p = (m.m_p * m.lc_p + m.m_a * m.l_p) / ms
    k_a = m.m_a * m.lc_a / ms
    x = -k_p * s_p - k_a * s_q
    y = k_p * c_p + k_a * c_q
    w_q = omega_p + omega_a
    vx = -k_p * c_p * omega_p - k_a * c_q * w_q
    vy = -k_p * s_p * omega_p - k_a * s_q * w_q
    r2 = x * x + y * y
    r = xp.sqrt(r2)
    # eq. 15 for θ̇_s; ṙ_s is the radial projection of the CoM velocity.
    return ComState(x, y, vx, vy, -xp.atan2(x, y), r, (x * vy - vx * y) / r2, (x * vx + y * vy) / r)


def extended_com_radius(m: AcrobotModel) -> float:
    """CoM radius with both links aligned: the paper-notes' natural r_des."""
    return (m.m_p * m.lc_p + m.m_a * (m.l_p + m.lc_a)) / m.total_mass
