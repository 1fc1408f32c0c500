"""The posture loop of ``kapitza`` derived from the controller's model: the law's upright linearisation = LQR.

The paper's CoM law (eqs 6–28) linearised at the upright is τ_a = K_c x + g·θ_sdes, x = (θ_p, θ_a, θ̇_p, θ̇_a):
K_c is the CoM loop's own state feedback (eigenvalues −57.1, −0.94 and a double zero on the section IV plant,
``control.tuning``) and g = ∂τ_a/∂θ_sdes. The posture term θ_sdes = P x therefore makes the whole law, to first
order, the state feedback K_c + g P. Choosing

    P = (−K_lqr − K_c) / g

makes that feedback exactly the LQR gain −K_lqr of the same model (weights ``posture.q``/``posture.r``), so
near the upright ``kapitza`` is as fast and as robust to model error as that LQR, while far from it the CoM law
(with the posture term clamped to ±``posture.limit``) does what the paper's law does.

Optional integral action (``posture.q_integral`` > 0; off by default). The LQR is then designed on the state
augmented with z = ∫θ_a dt and the fifth gain enters θ_sdes as k_i·z = −K_z z/g, frozen while the posture clamp
is active and clamped to ±``posture.integral_limit``. It was meant to remove the posture offset Coulomb friction
at the base leaves; measured, it does not: base friction of 0.1 N·m makes a stick-slip limit cycle (LQR ±3.5°,
kapitza ±88°) with or without the integral, so it stays off (docs/controllers.md).

Everything is evaluated through the law's own scalar ``kapitza_torque`` (central differences), so what is
matched is what runs.
"""

from __future__ import annotations

import math

import numpy as np

from acrobot_hil.config.models import KapitzaGains, PlantParams, PostureLoop
from acrobot_hil.control.kapitza_law import KapitzaLaw
from acrobot_hil.control.linearise import upright_linearisation
from acrobot_hil.control.lqr import lqr_gain
from acrobot_hil.dynamics import AcrobotModel

_FD_STEP = 1e-6  # central differences: the law is smooth at the upright (r_s > 0, no clamp active)


def law_linearisation(plant: PlantParams, gains: KapitzaGains) -> tuple[np.ndarray, float]:
    """(K_c, g): ∂τ_a/∂x and ∂τ_a/∂θ_sdes at the upright of ``kapitza`` with the posture loop off."""
    from acrobot_hil.control.kapitza import _fast_constants, kapitza_torque  # kapitza imports this module

    off = gains.posture.model_copy(update={"k_a": 0.0, "d_a": 0.0, "k_p": 0.0, "d_p": 0.0, "k_i": 0.0})
    c = _fast_constants(KapitzaLaw.build(plant, gains.model_copy(update={"posture": off}), literal=False))

    def tau(x: np.ndarray, shift: float = 0.0) -> float:
        return kapitza_torque(c._replace(th_des=c.th_des + shift), *(float(v) for v in x))[0]

    eye = np.eye(4) * _FD_STEP
    k_c = np.array([(tau(eye[i]) - tau(-eye[i])) / (2.0 * _FD_STEP) for i in range(4)])
    zero = np.zeros(4)
    g = (tau(zero, _FD_STEP) - tau(zero, -_FD_STEP)) / (2.0 * _FD_STEP)
    return k_c, float(g)


def matched_lqr_gain(plant: PlantParams, posture: PostureLoop) -> np.ndarray:
    """The LQR gain K (τ_a = −K z) on ``plant``'s upright linearisation with the posture loop's weights:
    z = (θ_p, θ_a, θ̇_p, θ̇_a, ∫θ_a dt), five gains; the last is 0 when ``q_integral`` is 0."""
    A, B = upright_linearisation(AcrobotModel.from_params(plant))
    if not posture.q_integral:
        k = lqr_gain(A, B, np.diag(posture.q), np.array([[posture.r]]))[0]
        return np.append(np.asarray(k, dtype=float), 0.0)
    a = np.zeros((5, 5))
    a[:4, :4] = A
    a[4, 1] = 1.0  # ż = θ_a
    b = np.vstack([B, [[0.0]]])
    k = lqr_gain(a, b, np.diag([*posture.q, posture.q_integral]), np.array([[posture.r]]))[0]
    return np.asarray(k, dtype=float)


def derived_posture(plant: PlantParams, gains: KapitzaGains) -> PostureLoop:
    """``gains.posture`` with k_p, k_a, d_p, d_a, k_i derived for ``plant`` (see the module text).

    ValueError when the law has no first-order authority over θ_sdes at this plant's upright, or the
    result is not finite."""
    k_c, g = law_linearisation(plant, gains)
    k = matched_lqr_gain(plant, gains.posture)
    if not math.isfinite(g) or abs(g) < 1e-9 or not np.all(np.isfinite(k_c)):
        raise ValueError(f"kapitza: cannot derive the posture loop: ∂τ_a/∂θ_sdes at the upright is {g:g}")
    p = (-k[:4] - k_c) / g
    k_i = -k[4] / g
    if not (np.all(np.isfinite(p)) and math.isfinite(k_i)):
        raise ValueError("kapitza: the derived posture gains are not finite")
    k_p, k_a, d_p, d_a = (float(v) for v in p)
    return gains.posture.model_copy(update={"k_p": k_p, "k_a": k_a, "d_p": d_p, "d_a": d_a, "k_i": float(k_i)})


def resolved_gains(plant: PlantParams, gains: KapitzaGains) -> KapitzaGains:
    """``gains`` with the posture loop resolved: derived for ``plant`` when no gain is set, else as given."""
    if not gains.posture.derived:
        return gains
    return gains.model_copy(update={"posture": derived_posture(plant, gains)})


__all__ = ["derived_posture", "law_linearisation", "matched_lqr_gain", "resolved_gains"]
