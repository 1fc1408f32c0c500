"""The Acrobot's equations, linear in its base parameters, in integrated (momentum) form.

The model in ``dynamics/model.py`` depends on the inertial parameters only through ten constants, which are
therefore exactly the identifiable *base parameters*:

    π = (a_pp, a_pa, a_aa, a_c, k_p, k_a, v_p, v_a, c_p, c_a)

with M_pp = a_pp + 2 a_c cos θ_a, M_pa = a_pa + a_c cos θ_a, M_aa = a_aa, the gravity constants
k_p = m_p lc_p + m_a l_p and k_a = m_a lc_a (``grav_* = g k_*``), viscous v_* and Coulomb c_* friction.

Why the integrated form. The joint accelerations would have to come from differentiating quantised positions
twice, which is where identification usually loses its accuracy. The generalised momentum p = M(q) q̇ needs only
the rates, and Lagrange's equations give its rate of change without any acceleration:

    ṗ_p = g k_p sin θ_p + g k_a sin(θ_p + θ_a) − v_p θ̇_p − c_p tanh(θ̇_p/ε)
    ṗ_a = τ_a − a_c sin θ_a (θ̇_p² + θ̇_p θ̇_a) + g k_a sin(θ_p + θ_a) − v_a θ̇_a − c_a tanh(θ̇_a/ε)

(∂M/∂θ_p = 0; ½ q̇ᵀ ∂M/∂θ_a q̇ = −a_c sin θ_a (θ̇_p² + θ̇_p θ̇_a)). Integrated over a window [t₀, t₁], both rows are
linear in π with the applied torque alone on the right (``windowed_regression`` weights them with a smooth
window and integrates by parts, so that no single rate sample matters):

    [Φ(t₁) − Φ(t₀) − ∫ Ψ dt] π = (0, ∫ τ_a dt).

The tests check this against the model's own ``accelerations`` (a different derivation of the same physics).
Written once against ``xp`` like the model: the same code evaluates one sample or a whole record.
"""

from __future__ import annotations

import math
from types import ModuleType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from acrobot_hil.dynamics import AcrobotModel

Num = Any
FloatArray = NDArray[np.float64]

BASE_PARAMETERS: tuple[str, ...] = ("a_pp", "a_pa", "a_aa", "a_c", "k_p", "k_a", "v_p", "v_a", "c_p", "c_a")
UNITS: dict[str, str] = {
    "a_pp": "kg·m²",
    "a_pa": "kg·m²",
    "a_aa": "kg·m²",
    "a_c": "kg·m²",
    "k_p": "kg·m",
    "k_a": "kg·m",
    "v_p": "N·m·s/rad",
    "v_a": "N·m·s/rad",
    "c_p": "N·m",
    "c_a": "N·m",
}


def base_parameters(m: AcrobotModel) -> FloatArray:
    """π of a model, in ``BASE_PARAMETERS`` order (the truth the identification aims at)."""
    return np.array(
        [
            m.a_pp,
            m.a_pa,
            m.a_aa,
            m.a_c,
            m.grav_p / m.g,
            m.grav_a / m.g,
            m.viscous_p,
            m.viscous_a,
            m.coulomb_p,
            m.coulomb_a,
        ]
    )


def momentum_rows(theta_a: Num, omega_p: Num, omega_a: Num, xp: ModuleType = math) -> tuple[list[Num], list[Num]]:
    """Φ: p_p = Φ_p · π and p_a = Φ_a · π."""
    c = xp.cos(theta_a)
    z = 0.0 * c
    row_p = [omega_p, omega_a, z, 2.0 * c * omega_p + c * omega_a, z, z, z, z, z, z]
    row_a = [z, omega_p, omega_a, c * omega_p, z, z, z, z, z, z]
    return row_p, row_a


def rate_rows(
    theta_p: Num, theta_a: Num, omega_p: Num, omega_a: Num, g: float, coulomb_eps: float, xp: ModuleType = math
) -> tuple[list[Num], list[Num]]:
    """Ψ: ṗ_p = Ψ_p · π and ṗ_a = Ψ_a · π + τ_a."""
    s_p = xp.sin(theta_p)
    s_pa = xp.sin(theta_p + theta_a)
    s_a = xp.sin(theta_a)
    z = 0.0 * s_p
    row_p = [z, z, z, z, g * s_p, g * s_pa, -omega_p, z, -xp.tanh(omega_p / coulomb_eps), z]
    row_a = [
        z,
        z,
        z,
        -s_a * (omega_p * omega_p + omega_p * omega_a),
        z,
        g * s_pa,
        z,
        -omega_a,
        z,
        -xp.tanh(omega_a / coulomb_eps),
    ]
    return row_p, row_a


def windowed_regression(
    t: FloatArray,
    theta_p: FloatArray,
    theta_a: FloatArray,
    omega_p: FloatArray,
    omega_a: FloatArray,
    tau_a: FloatArray,
    *,
    window: int,
    g: float,
    coulomb_eps: float,
) -> tuple[FloatArray, FloatArray]:
    """(X, y) stacking both rows of the momentum equations, weighted by smooth windows of ``window`` samples.

    Each row is ∫ w ṗ dt = ∫ w (Ψ π + τ) dt with a Hann bump w that vanishes at both ends, integrated by parts:

        [−∫ ẇ Φ dt − ∫ w Ψ dt] π = (0, ∫ w τ_a dt).

    Why not the plain difference p(t₁) − p(t₀): it uses the rate at two instants only, and the rate comes from
    quantised positions; its error is noise in the regressor, which biases least squares towards zero (a few
    per cent here). Weighted by ẇ, the rate's error is averaged over the whole window. Windows overlap by half.
    τ_a[k] is held over [t_k, t_{k+1}) (zero-order hold); it is weighted by w at the middle of its interval.
    """
    n = t.size
    if window < 4 or n < window + 1:
        raise ValueError(f"need at least {window + 1} samples for one window of {window}, got {n}")
    phi_p, phi_a = momentum_rows(theta_a, omega_p, omega_a, np)
    psi_p, psi_a = rate_rows(theta_p, theta_a, omega_p, omega_a, g, coulomb_eps, np)
    cols = len(BASE_PARAMETERS)

    def stack(rows: list[Num]) -> FloatArray:
        return np.stack([np.broadcast_to(v, t.shape) for v in rows], axis=1)

    Phi_p, Phi_a, Psi_p, Psi_a = stack(phi_p), stack(phi_a), stack(psi_p), stack(psi_a)
    dt = float(np.median(np.diff(t)))
    T = window * dt
    u = np.arange(window + 1) * dt / T  # 0 … 1 across the window
    w = np.sin(np.pi * u) ** 2
    w_dot = (np.pi / T) * np.sin(2.0 * np.pi * u)
    trap = np.full(window + 1, dt)
    trap[0] = trap[-1] = 0.5 * dt
    w_mid = np.sin(np.pi * (np.arange(window) + 0.5) * dt / T) ** 2 * dt  # ∫ w over each hold interval
    starts = np.arange(0, n - window, max(1, window // 2))
    X = np.empty((2 * starts.size, cols))
    y = np.zeros(2 * starts.size)
    for j, i0 in enumerate(starts):
        sl = slice(i0, i0 + window + 1)
        X[j] = -(w_dot * trap) @ Phi_p[sl] - (w * trap) @ Psi_p[sl]
        X[starts.size + j] = -(w_dot * trap) @ Phi_a[sl] - (w * trap) @ Psi_a[sl]
        y[starts.size + j] = w_mid @ tau_a[i0 : i0 + window]
    return X, y


__all__ = [
    "BASE_PARAMETERS",
    "UNITS",
    "base_parameters",
    "momentum_rows",
    "rate_rows",
    "windowed_regression",
]
