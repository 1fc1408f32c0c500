"""Chen et al.'s CoM single-inverted-pendulum balance law (paper eqs 6–28), two variants.

The law balances the variable-length inverted pendulum of the centre of mass (angle θ_s, radius r_s), hence
its names: ``com-pendulum-literal`` (:class:`KapitzaLiteralController`) is the law exactly as printed, with
only the verified typo fixes of ``paper-notes.md``; ``com-pendulum`` (:class:`KapitzaController`) adds the
smallest change we found that actually returns the Acrobot to upright: a posture outer loop. ``kapitza`` and
``kapitza-literal`` are the old names, kept as aliases (``acrobot_hil.controller_names``): the paper's
Kapitza-pendulum mechanism is absent from this law's closed loop (docs/findings.md), so the names no longer
say it. The classes, the config section (``controller.kapitza``) and the functions keep the old word.

Interpretation choices (config field in ``controller.kapitza``; literal reading first):

* eq. 1 / 6–7: b = Coriolis + gravity (+ the controller model's joint friction, zero in the
  paper); B_a = −b_a/M_aa, B_p = −b_p/M_pp, M_p = −M_pa/M_pp. Eqs 6–7 are read as
  "output = commanded + drift" (the printed double θ̈_a is a typesetting loss).
* eqs 10–14: the CoM of the controller's model (``cfg.controller_model``; link CoMs at
  ``com_p``/``com_a``, point masses at the tips in the paper).
* eq. 16: the corrected form, θ̈ = [2(xẋ+yẏ)(−xẏ+ẋy) + (xÿ−ẍy)(x²+y²)]/(x²+y²)², so
  P ≡ 1 (eq. 17).
* eq. 18 / 8, ``inertia``: I_s = m_s r_s² (point mass at the CoM radius; I_s is undefined in
  the paper) or 1.
* eq. 18 / 8, ``gravity_term``: printed m_s g sinθ_s (a force among torques), or the
  dimensionally consistent torque m_s g r_s sinθ_s.
* eq. 18 / 8, ``coriolis_term``: printed m_s r_s θ̇_s ṙ_s, or the physical 2 m_s r_s θ̇_s ṙ_s.
* eqs 19–20, ``virtual_force``: printed diagonal (J_CoMᵀ rows divided by M_aa and M_pp; D with
  the fix 2 l_p l_a m_p m_a cθ_a, so D = (m_p+m_a)·M_pp), or the full M⁻¹J_CoMᵀ.
* eqs 21–22, ``centripetal_sign``: G = m_s g cosθ_s + m_s r_s θ̇_s² as printed, or the
  physical radial balance −m_s r_s θ̇_s²; G_s, G_c read as G·sinθ_s, G·cosθ_s.
* eq. 25 / 26: as printed; eq. 26 is exact collocated partial feedback linearisation, so the
  plant's θ̈_a equals eq. 25's command exactly when the model is right.
* eq. 27, ``theta_des``: θ_sdes (0 = upright). eq. 28, ``r_des``: None = fully extended CoM
  radius (not given for section IV). Gains as section IV prints them, K_dr = −900 kept negative.
* ``kapitza`` only, ``posture``: θ_sdes += clamp(k_a θ_a + d_a θ̇_a + k_p θ_p + d_p θ̇_p, ±limit).
  ``kapitza-literal`` forces every literal reading above and ignores ``posture``.

Why the posture loop. With eq. 26 the closed loop linearised at upright has eigenvalues
{−57.1, −0.94, 0, 0}: neither the posture nor the angular momentum about the base is regulated
at first order (and the radial channel is singular at θ_a = 0). From Fig. 3 the literal law keeps
|θ_s| < 3° but the Acrobot folds (|θ_a| up to 160°, r_s down to 0.51 m) and never settles. The
default ``kapitza`` keeps every other reading literal and only feeds θ_a and θ̇_a into θ_sdes
(k_a = −0.009, d_a = −0.023: the minimiser of the linearised spectral abscissa, slowest mode
−0.39 1/s); that is the fewest added terms we found that make upright exponentially stable.
The dimensional options neither are needed nor widen the basin, so they stay at "literal".

Two implementations of the same law: :func:`kapitza_torque` (scalar ``math`` on floats with the
algebra simplified by the identities P ≡ 1, C_pxs − C_pyc ≡ 0 and closed forms of A and O; the
1 kHz hot path) and ``kapitza_law.terms`` (term by term as printed, numpy; ``torque_batch``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.control.base import VirtualInputs
from acrobot_hil.control.batch import BatchController
from acrobot_hil.control.kapitza_law import KapitzaLaw, terms
from acrobot_hil.control.linearise import without_coulomb
from acrobot_hil.dynamics.angles import wrap_angle_array, wrap_angle_exact
from acrobot_hil.dynamics.state import JointState

_sin, _cos, _sqrt, _atan2 = math.sin, math.cos, math.sqrt, math.atan2
_wrap = wrap_angle_exact


@dataclass(frozen=True, slots=True, kw_only=True)
class _Fast:
    """Constants of the scalar path, precomputed once per law; built by keyword only, so no field can be
    misassigned. Slots: attribute reads on the hot path cost no more than the tuple fields did."""

    kp: float  # CoM lever of θ_p: (m_p lc_p + m_a l_p)/m_s
    ka: float  # CoM lever of θ_a: m_a lc_a/m_s
    kpka: float
    a_pp: float
    a_pa: float
    a_aa: float
    a_c: float
    grav_p: float
    grav_a: float
    vis_p: float
    vis_a: float
    cou_p: float
    cou_a: float
    cou_eps: float
    friction: bool
    ms: float
    msg: float
    kpt: float
    kdt: float
    kpr: float
    kdr: float
    th_des: float
    r_des: float
    point_mass: bool
    grav_torque: bool
    cor: float
    cen: float
    full: bool
    pka: float
    pda: float
    pkp: float
    pdp: float
    pki: float
    plim: float
    posture: bool

    def _replace(self, **changes: Any) -> _Fast:
        """A copy with ``changes`` (keywords only, as built); the tuple's spelling, which ``control.posture`` uses."""
        return replace(self, **changes)


def _fast_constants(law: KapitzaLaw) -> _Fast:
    m = law.model
    ms = m.total_mass
    kp = (m.m_p * m.lc_p + m.m_a * m.l_p) / ms
    ka = m.m_a * m.lc_a / ms
    return _Fast(
        kp=kp,
        ka=ka,
        kpka=kp * ka,
        a_pp=m.a_pp,
        a_pa=m.a_pa,
        a_aa=m.a_aa,
        a_c=m.a_c,
        grav_p=m.grav_p,
        grav_a=m.grav_a,
        vis_p=m.viscous_p,
        vis_a=m.viscous_a,
        cou_p=m.coulomb_p,
        cou_a=m.coulomb_a,
        cou_eps=m.coulomb_eps,
        friction=m.has_friction,
        ms=ms,
        msg=ms * m.g,
        kpt=law.k_p_theta,
        kdt=law.k_d_theta,
        kpr=law.k_p_r,
        kdr=law.k_d_r,
        th_des=law.theta_des,
        r_des=law.r_des,
        point_mass=law.point_mass_inertia,
        grav_torque=law.gravity_torque,
        cor=law.coriolis_factor,
        cen=law.centripetal_sign,
        full=law.full_virtual_force,
        pka=law.posture_k_a,
        pda=law.posture_d_a,
        pkp=law.posture_k_p,
        pdp=law.posture_d_p,
        pki=law.posture_k_i,
        plim=law.posture_limit,
        posture=bool(law.posture_k_a or law.posture_d_a or law.posture_k_p or law.posture_d_p or law.posture_k_i),
    )


def kapitza_torque(
    c: _Fast, tp: float, ta: float, wp: float, wa: float, integral: float = 0.0
) -> tuple[float, VirtualInputs]:
    """Eqs 6–28 on floats: τ_a (N·m) and the virtual inputs. Same law as ``kapitza_law.terms``;
    ``integral``: the posture loop's ∫θ_a dt (rad·s)."""
    sp, cp = _sin(tp), _cos(tp)
    q = tp + ta
    sq, cq = _sin(q), _cos(q)
    sa, ca = _sin(ta), _cos(ta)
    wq = wp + wa
    kp, ka = c.kp, c.ka
    # CoM (eq. 10) and its velocity (eq. 11).
    x = -kp * sp - ka * sq
    y = kp * cp + ka * cq
    vx = -kp * cp * wp - ka * cq * wq
    vy = -kp * sp * wp - ka * sq * wq
    r2 = x * x + y * y
    r = _sqrt(r2)
    th = -_atan2(x, y)
    om = (x * vy - vx * y) / r2  # eq. 15
    rd = (x * vx + y * vy) / r
    # Mass matrix and b (eq. 1).
    m_pp = c.a_pp + 2.0 * c.a_c * ca
    m_pa = c.a_pa + c.a_c * ca
    m_aa = c.a_aa
    h = c.a_c * sa
    gq = c.grav_a * sq
    b_p = -h * (2.0 * wp * wa + wa * wa) - c.grav_p * sp - gq
    b_a = h * wp * wp - gq
    if c.friction:
        b_p += c.vis_p * wp + c.cou_p * math.tanh(wp / c.cou_eps)
        b_a += c.vis_a * wa + c.cou_a * math.tanh(wa / c.cou_eps)
    # Eq. 17 with P ≡ 1: A = (xJ_ya − yJ_xa)/r², O from eq. 16 in closed form.
    A = c.ka * (c.kp * ca + c.ka) / r2
    O = -2.0 * rd * om / r + c.kpka * sa * (wp * wp - wq * wq) / r2  # noqa: E741 - the paper's name
    # Eqs 27–28.
    th_des = c.th_des
    if c.posture:
        # Wrapped so that a full turn of either joint does not change the posture command.
        d = c.pka * _wrap(ta) + c.pda * wa + c.pkp * _wrap(tp) + c.pdp * wp + c.pki * integral
        th_des += c.plim if d > c.plim else (-c.plim if d < -c.plim else d)
    T = -c.kpt * (th - th_des) - c.kdt * om
    R = -c.kpr * (r - c.r_des) - c.kdr * rd
    # Eqs 18, 21–22: E, I_s and G (s_s = −x/r, c_s = y/r).
    s_s = -x / r
    E = c.msg * s_s * (r if c.grav_torque else 1.0) + c.cor * c.ms * r * om * rd
    I_s = c.ms * r2 if c.point_mass else 1.0
    G = c.msg * y / r + c.cen * c.ms * r * om * om
    # Radial unit force at the CoM: generalised force J_CoMᵀe_r = (0, q_a) (no torque about the base).
    q_a = -c.kpka * sa / r
    inv_pp = 1.0 / m_pp
    if c.full:
        det = m_pp * m_aa - m_pa * m_pa
        c_ap = -q_a * (A * m_pp - m_pa) / det
    else:
        c_ap = -q_a * A / m_aa
    B_ap = -A * b_a / m_aa - b_p * inv_pp
    den = A - m_pa * inv_pp
    acc = ((E + T) / I_s + (R + G) * c_ap - B_ap - O) / den  # eq. 25
    tau = (m_aa - m_pa * m_pa * inv_pp) * acc - m_pa * b_p * inv_pp + b_a  # eq. 26
    return tau, VirtualInputs(th, r, om, rd, T, R)


class _KapitzaBase(BatchController):
    literal: bool = False

    def __init__(self, cfg: AcrobotConfig) -> None:
        from acrobot_hil.control.posture import resolved_gains  # posture builds laws through this module

        # kapitza leaves the model's Coulomb friction out (control.linearise.without_coulomb says why); the
        # literal law keeps the model as given.
        model = cfg.controller_model if self.literal else without_coulomb(cfg.controller_model)
        gains = cfg.controller.kapitza if self.literal else resolved_gains(model, cfg.controller.kapitza)
        self.gains = gains  # as resolved: the derived posture gains are readable here
        self.law = KapitzaLaw.build(model, gains, literal=self.literal)
        self._c = _fast_constants(self.law)
        self._ki = self._c.pki
        self._ilim = gains.posture.integral_limit
        self.last_virtual: VirtualInputs | None = None
        self.integral: Any = 0.0  # ∫θ_a dt (rad·s): a float for ``torque``, an array per case for ``torque_batch``
        self._t_last: float | None = None

    def _dt(self, t: float) -> float:
        dt = 0.0 if self._t_last is None else max(0.0, t - self._t_last)
        self._t_last = t
        return dt

    def torque(self, state: JointState, t: float) -> float:
        z = float(self.integral) if isinstance(self.integral, float) else 0.0
        tau, self.last_virtual = kapitza_torque(self._c, state[0], state[1], state[2], state[3], z)
        if self._ki:
            # Conditional integration (anti-windup): frozen while the posture clamp is active.
            c = self._c
            ta = _wrap(state[1])
            d = c.pka * ta + c.pda * state[3] + c.pkp * _wrap(state[0]) + c.pdp * state[2] + c.pki * z
            if abs(d) < c.plim:
                z = min(self._ilim, max(-self._ilim, z + ta * self._dt(t)))
            else:
                self._dt(t)
            self.integral = z
        return tau

    def torque_batch(self, state: JointState, t: float) -> np.ndarray:
        tp = np.asarray(state[0], dtype=float)
        z = self.integral if isinstance(self.integral, np.ndarray) and self.integral.shape == tp.shape else None
        if z is None:
            z = np.zeros_like(tp)
        tm = terms(self.law, state[0], state[1], state[2], state[3], z)
        if self._ki:
            c = self._c
            ta = wrap_angle_array(state[1])
            d = c.pka * ta + c.pda * np.asarray(state[3]) + c.pkp * wrap_angle_array(tp) + c.pdp * np.asarray(state[2])
            d = d + c.pki * z
            dt = self._dt(t)
            z = np.where(np.abs(d) < c.plim, np.clip(z + ta * dt, -self._ilim, self._ilim), z)
            self.integral = z
        return np.asarray(tm.tau_a, dtype=float)

    def telemetry(self) -> VirtualInputs | None:
        """The virtual inputs of the last ``torque`` call (None before the first, and after ``reset``)."""
        return self.last_virtual

    def virtual_inputs(self, state: JointState | None = None) -> VirtualInputs | None:
        """θ_s, r_s, θ̇_s, ṙ_s, T_s, R_s at ``state``; without one, those of the last ``torque`` call."""
        if state is None:
            return self.last_virtual
        z = float(self.integral) if isinstance(self.integral, float) else 0.0
        return kapitza_torque(self._c, state[0], state[1], state[2], state[3], z)[1]

    def reset(self) -> None:
        self.last_virtual = None
        self.integral = 0.0
        self._t_last = None


class KapitzaLiteralController(_KapitzaBase):
    """Eqs 6–28 as printed (typo fixes only); every open choice at its literal reading; no posture loop."""

    name = "com-pendulum-literal"
    literal = True


class KapitzaController(_KapitzaBase):
    """Eqs 6–28 with the configured interpretation options and the posture outer loop on θ_sdes."""

    name = "com-pendulum"
    literal = False
