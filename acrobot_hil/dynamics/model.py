"""Equations of motion of the Acrobot (paper eq. 1 with τ_p = 0, eq. 10 kinematics).

Conventions (``../shared/paper-notes.md``): θ_p is the proximal (passive) link's
angle from the upward vertical, counter-clockwise positive; θ_a is the distal
(active) link's angle relative to the proximal link. The first tip is at
(−l_p sin θ_p, l_p cos θ_p). Upright is θ_p = θ_a = 0.

Every function here is written once with plain arithmetic and an ``xp`` module
for the transcendental functions: pass ``math`` (the default) for fast scalar
evaluation in the real-time loop, or ``numpy`` to evaluate a whole batch of
states at once. The arithmetic is identical in both cases.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import ModuleType
from typing import Any, NamedTuple

from acrobot_hil.config.models import PlantParams

# ``Any`` stands for "float, or numpy array of floats": the same code serves both.
Num = Any


@dataclass(frozen=True, slots=True)
class AcrobotModel:
    """Constants of the distributed-inertia model; the paper's point-mass model is a special case.

    Mass matrix, with θ_p first (the paper's eq. 1 puts θ_a first; see ``mass_matrix``):
        M_pp = a_pp + 2 a_c cos θ_a,  M_pa = a_pa + a_c cos θ_a,  M_aa = a_aa.
    """

    l_p: float
    l_a: float
    m_p: float
    m_a: float
    g: float
    lc_p: float
    lc_a: float
    a_pp: float
    a_pa: float
    a_aa: float
    a_c: float
    grav_p: float  # g·(m_p lc_p + m_a l_p)
    grav_a: float  # g·m_a lc_a
    viscous_p: float
    viscous_a: float
    coulomb_p: float
    coulomb_a: float
    coulomb_eps: float

    @classmethod
    def from_params(cls, p: PlantParams) -> AcrobotModel:
        lc_p = p.l_p if p.com_p is None else p.com_p
        lc_a = p.l_a if p.com_a is None else p.com_a
        j_r, n = p.rotor_inertia, p.gear_ratio
        # The rotor spins at θ̇_p + N θ̇_a (it rides on the proximal link), so its
        # kinetic energy ½ J_r (θ̇_p + N θ̇_a)² adds J_r, N J_r, N² J_r to M.
        a_aa = p.m_a * lc_a**2 + p.inertia_a + n * n * j_r
        a_pa = p.m_a * lc_a**2 + p.inertia_a + n * j_r
        a_pp = p.m_p * lc_p**2 + p.m_a * (p.l_p**2 + lc_a**2) + p.inertia_p + p.inertia_a + j_r
        f = p.friction
        return cls(
            l_p=p.l_p,
            l_a=p.l_a,
            m_p=p.m_p,
            m_a=p.m_a,
            g=p.g,
            lc_p=lc_p,
            lc_a=lc_a,
            a_pp=a_pp,
            a_pa=a_pa,
            a_aa=a_aa,
            a_c=p.m_a * p.l_p * lc_a,
            grav_p=p.g * (p.m_p * lc_p + p.m_a * p.l_p),
            grav_a=p.g * p.m_a * lc_a,
            viscous_p=f.viscous_p,
            viscous_a=f.viscous_a,
            coulomb_p=f.coulomb_p,
            coulomb_a=f.coulomb_a,
            coulomb_eps=f.coulomb_smoothing,
        )

    @property
    def total_mass(self) -> float:
        return self.m_p + self.m_a

    @property
    def has_friction(self) -> bool:
        # A batch may carry friction per case (arrays, ``dataclasses.replace``): then it is computed.
        return not all(
            isinstance(v, float) and v == 0.0 for v in (self.viscous_p, self.viscous_a, self.coulomb_p, self.coulomb_a)
        )


class MassMatrix(NamedTuple):
    m_pp: Num
    m_pa: Num
    m_aa: Num


class Bias(NamedTuple):
    """b of eq. 1: Coriolis/centrifugal plus gravity terms, M q̈ + b = τ."""

    b_p: Num
    b_a: Num


def mass_matrix(m: AcrobotModel, theta_a: Num, xp: ModuleType = math) -> MassMatrix:
    c_a = xp.cos(theta_a)
    return MassMatrix(m.a_pp + 2.0 * m.a_c * c_a, m.a_pa + m.a_c * c_a, m.a_aa + 0.0 * c_a)


def bias(m: AcrobotModel, theta_p: Num, theta_a: Num, omega_p: Num, omega_a: Num, xp: ModuleType = math) -> Bias:
    h = m.a_c * xp.sin(theta_a)
    s_pa = xp.sin(theta_p + theta_a)
    b_p = -h * (2.0 * omega_p * omega_a + omega_a * omega_a) - m.grav_p * xp.sin(theta_p) - m.grav_a * s_pa
    b_a = h * omega_p * omega_p - m.grav_a * s_pa
    return Bias(b_p, b_a)


def friction_torques(m: AcrobotModel, omega_p: Num, omega_a: Num, xp: ModuleType = math) -> tuple[Num, Num]:
    """Joint friction torques (opposing motion). Coulomb is smoothed with tanh so RK4 stays accurate."""
    f_p = m.viscous_p * omega_p + m.coulomb_p * xp.tanh(omega_p / m.coulomb_eps)
    f_a = m.viscous_a * omega_a + m.coulomb_a * xp.tanh(omega_a / m.coulomb_eps)
    return f_p, f_a


def tip_position(m: AcrobotModel, theta_p: Num, theta_a: Num, xp: ModuleType = math) -> tuple[Num, Num]:
    """Cartesian position (m) of the distal tip."""
    q = theta_p + theta_a
    return -m.l_p * xp.sin(theta_p) - m.l_a * xp.sin(q), m.l_p * xp.cos(theta_p) + m.l_a * xp.cos(q)


def tip_force_torques(
    m: AcrobotModel, theta_p: Num, theta_a: Num, fx: Num, fy: Num, xp: ModuleType = math
) -> tuple[Num, Num]:
    """Generalised forces J_tipᵀ F of a Cartesian force F = (fx, fy) (N) at the distal tip."""
    c_p, s_p = xp.cos(theta_p), xp.sin(theta_p)
    c_q, s_q = xp.cos(theta_p + theta_a), xp.sin(theta_p + theta_a)
    q_a = -m.l_a * (fx * c_q + fy * s_q)
    q_p = q_a - m.l_p * (fx * c_p + fy * s_p)
    return q_p, q_a


def accelerations(
    m: AcrobotModel,
    theta_p: Num,
    theta_a: Num,
    omega_p: Num,
    omega_a: Num,
    tau_a: Num,
    fx: Num = 0.0,
    fy: Num = 0.0,
    xp: ModuleType = math,
    *,
    tau_p: Num = 0.0,
) -> tuple[Num, Num]:
    """Joint accelerations (θ̈_p, θ̈_a) in rad/s² under active torque τ_a, a tip force and an external
    torque ``tau_p`` on the passive joint (the batch sweeps' random pulses; 0 on a rig)."""
    mm = mass_matrix(m, theta_a, xp)
    b = bias(m, theta_p, theta_a, omega_p, omega_a, xp)
    r_p = -b.b_p
    r_a = tau_a - b.b_a
    if not (isinstance(tau_p, float) and tau_p == 0.0):
        r_p = r_p + tau_p
    if m.has_friction:
        f_p, f_a = friction_torques(m, omega_p, omega_a, xp)
        r_p = r_p - f_p
        r_a = r_a - f_a
    # Skip the trig of the tip Jacobian when there is no force: this is the hot path.
    if not (isinstance(fx, float) and isinstance(fy, float) and fx == 0.0 and fy == 0.0):
        q_p, q_a = tip_force_torques(m, theta_p, theta_a, fx, fy, xp)
        r_p = r_p + q_p
        r_a = r_a + q_a
    det = mm.m_pp * mm.m_aa - mm.m_pa * mm.m_pa
    return (mm.m_aa * r_p - mm.m_pa * r_a) / det, (mm.m_pp * r_a - mm.m_pa * r_p) / det


def kinetic_energy(m: AcrobotModel, theta_a: Num, omega_p: Num, omega_a: Num, xp: ModuleType = math) -> Num:
    mm = mass_matrix(m, theta_a, xp)
    return 0.5 * (mm.m_pp * omega_p**2 + 2.0 * mm.m_pa * omega_p * omega_a + mm.m_aa * omega_a**2)


def potential_energy(m: AcrobotModel, theta_p: Num, theta_a: Num, xp: ModuleType = math) -> Num:
    """Gravity potential (J), zero at the height of the base."""
    return m.grav_p * xp.cos(theta_p) + m.grav_a * xp.cos(theta_p + theta_a)


def total_energy(m: AcrobotModel, theta_p: Num, theta_a: Num, omega_p: Num, omega_a: Num, xp: ModuleType = math) -> Num:
    return kinetic_energy(m, theta_a, omega_p, omega_a, xp) + potential_energy(m, theta_p, theta_a, xp)
