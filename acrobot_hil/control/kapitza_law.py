"""The paper's CoM-SIP law (eqs 6–28) written term by term, as printed, on numpy arrays.

This is the readable reference: every intermediate quantity carries the paper's name and is
computed from its printed definition (with the verified typo fixes of ``paper-notes.md``), not
from the simplified closed forms the fast scalar path in ``kapitza.py`` uses. It also serves
as the vectorised ``torque_batch`` and as the source of the terms the structural tests check.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from acrobot_hil.config.models import KapitzaGains, PlantParams
from acrobot_hil.control.batch import wrap_array
from acrobot_hil.dynamics import AcrobotModel, bias, com_state, extended_com_radius, mass_matrix
from acrobot_hil.dynamics.model import friction_torques

Arr = Any  # numpy array (or float): the reference works on either


@dataclass(frozen=True, slots=True)
class KapitzaLaw:
    """A fully resolved law: model constants, gains and every interpretation choice."""

    model: AcrobotModel
    k_p_theta: float
    k_d_theta: float
    k_p_r: float
    k_d_r: float
    theta_des: float
    r_des: float
    point_mass_inertia: bool  # I_s = m_s r_s² (True) or 1
    gravity_torque: bool  # m_s g r_s sinθ_s (True) or the printed m_s g sinθ_s
    coriolis_factor: float  # 1 (printed) or 2 (physical)
    centripetal_sign: float  # +1 (printed) or −1 (physical)
    full_virtual_force: bool  # M⁻¹J_CoMᵀ (True) or the printed diagonal
    posture_k_a: float
    posture_d_a: float
    posture_k_p: float
    posture_d_p: float
    posture_k_i: float  # on ∫θ_a dt, the integrator state the controller keeps
    posture_limit: float

    @classmethod
    def build(cls, plant: PlantParams, gains: KapitzaGains, *, literal: bool) -> KapitzaLaw:
        """Resolve ``gains`` for ``plant``; ``literal`` forces every printed reading and no posture loop."""
        m = AcrobotModel.from_params(plant)
        r_des = extended_com_radius(m) if gains.r_des is None else gains.r_des
        p = gains.posture
        return cls(
            model=m,
            k_p_theta=gains.k_p_theta,
            k_d_theta=gains.k_d_theta,
            k_p_r=gains.k_p_r,
            k_d_r=gains.k_d_r,
            theta_des=gains.theta_des,
            r_des=r_des,
            point_mass_inertia=literal or gains.inertia == "point_mass",
            gravity_torque=not literal and gains.gravity_term == "torque",
            coriolis_factor=2.0 if not literal and gains.coriolis_term == "physical" else 1.0,
            centripetal_sign=-1.0 if not literal and gains.centripetal_sign == "physical" else 1.0,
            full_virtual_force=not literal and gains.virtual_force == "full",
            # An unset gain is 0 here: ``control.posture`` resolves the derived ones before the law is built.
            posture_k_a=0.0 if literal else p.k_a or 0.0,
            posture_d_a=0.0 if literal else p.d_a or 0.0,
            posture_k_p=0.0 if literal else p.k_p or 0.0,
            posture_d_p=0.0 if literal else p.d_p or 0.0,
            posture_k_i=0.0 if literal else p.k_i or 0.0,
            posture_limit=p.limit,
        )


class KapitzaTerms(NamedTuple):
    """Every named intermediate of eqs 6–28 (arrays of the batch's shape)."""

    theta_s: Arr
    r_s: Arr
    omega_s: Arr
    r_dot: Arr
    A: Arr
    P: Arr
    O: Arr  # noqa: E741 - the paper's name
    B_a: Arr
    B_p: Arr
    M_p: Arr
    C_afx: Arr
    C_afy: Arr
    C_pfx: Arr
    C_pfy: Arr
    G: Arr
    E: Arr
    I_s: Arr
    T_s: Arr
    R_s: Arr
    theta_sdes: Arr
    C_AP: Arr
    B_AP: Arr
    denominator: Arr
    theta_a_ddot: Arr  # eq. 25
    tau_a: Arr  # eq. 26


def terms(law: KapitzaLaw, theta_p: Arr, theta_a: Arr, omega_p: Arr, omega_a: Arr, integral: Arr = 0.0) -> KapitzaTerms:
    """Every term at the given states; ``integral`` is ∫θ_a dt (rad·s) of the posture loop's integrator."""
    m = law.model
    ms = m.total_mass
    tp, ta, wp, wa = (np.asarray(v, dtype=float) for v in (theta_p, theta_a, omega_p, omega_a))

    # Eq. 1 terms; joint friction of the controller's model is part of b (it is a velocity effect).
    mm = mass_matrix(m, ta, np)
    b = bias(m, tp, ta, wp, wa, np)
    b_p, b_a = b.b_p, b.b_a
    if m.has_friction:
        f_p, f_a = friction_torques(m, wp, wa, np)
        b_p, b_a = b_p + f_p, b_a + f_a
    M_pp, M_pa, M_aa = mm.m_pp, mm.m_pa, mm.m_aa
    # Eqs 6–7.
    B_a = -b_a / M_aa
    B_p = -b_p / M_pp
    M_p = -M_pa / M_pp

    # Eqs 10–14: CoM, its Jacobian (columns θ_p, θ_a) and the J̇θ̇ part of its acceleration.
    k_p = (m.m_p * m.lc_p + m.m_a * m.l_p) / ms
    k_a = m.m_a * m.lc_a / ms
    q, wq = tp + ta, wp + wa
    x = -k_p * np.sin(tp) - k_a * np.sin(q)
    y = k_p * np.cos(tp) + k_a * np.cos(q)
    J_xp = -k_p * np.cos(tp) - k_a * np.cos(q)
    J_xa = -k_a * np.cos(q)
    J_yp = -k_p * np.sin(tp) - k_a * np.sin(q)
    J_ya = -k_a * np.sin(q)
    xd = J_xp * wp + J_xa * wa
    yd = J_yp * wp + J_ya * wa
    xdd0 = k_p * np.sin(tp) * wp**2 + k_a * np.sin(q) * wq**2
    ydd0 = -k_p * np.cos(tp) * wp**2 - k_a * np.cos(q) * wq**2
    com = com_state(m, tp, ta, wp, wa, np)
    theta_s, r_s, omega_s, r_dot = com.theta_s, com.r_s, com.omega_s, com.r_dot

    # Eq. 16 corrected (paper-notes) with ẍ = J θ̈ + J̇θ̇, split as eq. 17: θ̈_s = A θ̈_a + P θ̈_p + O.
    r2 = x * x + y * y
    A = (x * J_ya - J_xa * y) / r2
    P = (x * J_yp - J_xp * y) / r2
    O = (2.0 * (x * xd + y * yd) * (-x * yd + xd * y) + (x * ydd0 - xdd0 * y) * r2) / (r2 * r2)  # noqa: E741

    # Eqs 19–20: response of (θ̈_a, θ̈_p) to a Cartesian force at the CoM, whose generalised force is J_CoMᵀF.
    if law.full_virtual_force:
        det = M_pp * M_aa - M_pa * M_pa
        C_afx = (M_pp * J_xa - M_pa * J_xp) / det
        C_afy = (M_pp * J_ya - M_pa * J_yp) / det
        C_pfx = (M_aa * J_xp - M_pa * J_xa) / det
        C_pfy = (M_aa * J_yp - M_pa * J_ya) / det
    else:
        C_afx = J_xa / M_aa
        C_afy = J_ya / M_aa
        C_pfx = J_xp / M_pp  # = printed −(…)/D with D = (m_p + m_a)·M_pp (typo-fixed)
        C_pfy = J_yp / M_pp

    s_s, c_s = np.sin(theta_s), np.cos(theta_s)
    # Eq. 22's G, with G_s = G sinθ_s, G_c = G cosθ_s in eqs 21–22.
    G = ms * law.model.g * c_s + law.centripetal_sign * ms * r_s * omega_s**2

    # Eqs 27–28 (θ_sdes gets the optional posture term).
    # Wrapped so that a full turn of either joint does not change the posture command.
    posture = law.posture_k_a * wrap_array(ta) + law.posture_d_a * wa + law.posture_k_p * wrap_array(tp)
    posture = posture + law.posture_d_p * wp + law.posture_k_i * np.asarray(integral, dtype=float)
    theta_sdes = law.theta_des + np.clip(posture, -law.posture_limit, law.posture_limit)
    T_s = -law.k_p_theta * (theta_s - theta_sdes) - law.k_d_theta * omega_s
    R_s = -law.k_p_r * (r_s - law.r_des) - law.k_d_r * r_dot

    # Eq. 18/25: E and I_s.
    grav = ms * m.g * np.sin(theta_s) * (r_s if law.gravity_torque else 1.0)
    E = grav + law.coriolis_factor * ms * r_s * omega_s * r_dot
    I_s = ms * r_s**2 if law.point_mass_inertia else np.ones_like(r_s)

    # Eqs 23–25.
    C_axs, C_ayc = C_afx * s_s, C_afy * c_s
    C_pxs, C_pyc = C_pfx * s_s, C_pfy * c_s
    C_AP = A * (C_axs - C_ayc) + P * (C_pxs - C_pyc)
    B_AP = A * B_a + P * B_p
    denominator = A + M_p * P
    theta_a_ddot = ((E + T_s) / I_s + (R_s + G) * C_AP - B_AP - O) / denominator

    # Eq. 26: the torque that realises θ̈_a given the passive joint's reaction (eq. 5).
    tau_a = M_aa * theta_a_ddot + M_pa * (-M_pa * theta_a_ddot / M_pp - b_p / M_pp) + b_a
    return KapitzaTerms(
        theta_s,
        r_s,
        omega_s,
        r_dot,
        A,
        P,
        O,
        B_a,
        B_p,
        M_p,
        C_afx,
        C_afy,
        C_pfx,
        C_pfy,
        G,
        E,
        I_s,
        T_s,
        R_s,
        theta_sdes,
        C_AP,
        B_AP,
        denominator,
        theta_a_ddot,
        tau_a,
    )


__all__ = ["KapitzaLaw", "KapitzaTerms", "terms"]
