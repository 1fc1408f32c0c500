"""Linearisation of the Acrobot at upright, by central differences of the model's accelerations."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from acrobot_hil.config.models import PlantParams
from acrobot_hil.dynamics import AcrobotModel, accelerations

_STEP = 1e-6  # central-difference step: truncation ~1e-12, round-off ~1e-10 relative


def without_coulomb(p: PlantParams) -> PlantParams:
    """``p`` with its Coulomb friction removed (viscous kept).

    What a controller or estimator built on an identified model uses: a Coulomb term sign(θ̇)·c is
    discontinuous at rest, so compensating it from an estimated or differenced rate turns every sign flip
    of the rate's noise into a torque step of 2c (measured: with the identified Coulomb friction of a
    hidden plant in the model, kapitza fell from Fig. 3; without it, it converged). The estimator's
    disturbance states absorb the friction instead; linear analysis has no slope for it at rest either."""
    fr = p.friction.model_copy(update={"coulomb_p": 0.0, "coulomb_a": 0.0})
    return p.model_copy(update={"friction": fr})


def jacobians(
    f: Callable[[np.ndarray, float], np.ndarray], x0: np.ndarray, u0: float, h: float = _STEP
) -> tuple[np.ndarray, np.ndarray]:
    """(∂f/∂x, ∂f/∂u) at (x0, u0) by central differences; f maps (state, input) to ẋ."""
    n = x0.size
    A = np.zeros((n, n))
    for i in range(n):
        e = np.zeros(n)
        e[i] = h
        A[:, i] = (f(x0 + e, u0) - f(x0 - e, u0)) / (2.0 * h)
    B = ((f(x0, u0 + h) - f(x0, u0 - h)) / (2.0 * h)).reshape(n, 1)
    return A, B


def plant_vector_field(m: AcrobotModel) -> Callable[[np.ndarray, float], np.ndarray]:
    """ẋ = f(x, τ_a) for x = (θ_p, θ_a, θ̇_p, θ̇_a)."""

    def f(x: np.ndarray, tau: float) -> np.ndarray:
        ap, aa = accelerations(m, float(x[0]), float(x[1]), float(x[2]), float(x[3]), tau)
        return np.array([x[2], x[3], ap, aa])

    return f


def upright_linearisation(m: AcrobotModel) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of the plant linearised at upright with τ_a as input."""
    return jacobians(plant_vector_field(m), np.zeros(4), 0.0)
