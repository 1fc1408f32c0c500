"""A state-feedback gain designed for a SET of plants, not for the nominal one (``lqr.design: robust``).

Why (measured, docs/controllers.md). With ±3 % on l_p or l_a the nominal LQR's linearised closed loop stays
stable (with the Kalman stage in the loop its slowest mode is about −0.55 1/s at every ±3 % level), yet half of
the robustness study's starts fall. They fall because of the TRANSIENT: the unstable mode is nearly
uncontrollable through the elbow (the zero at 3.017 1/s beside the pole at 3.001 1/s), so from a 1° start the
linear closed loop swings θ_a by about 33° on the nominal plant and by 55° with the model's l_p 3 % short; at
that size the plant is no longer linear and the swing runs away (saturating at 150 N·m within 0.3 s). The
spectral abscissa alone does not see that.

So the design minimises, over the plant set {model; each of m_p, m_a, l_p, l_a scaled by 1 ± ``spread``}, the
worst discrete-time (1 kHz zero-order hold) closed-loop transient from the robustness study's start box
(|θ_p| ≤ 0.5°, |θ_a| ≤ 1°, at rest), with the controller's own estimator in the loop when one is configured
(the Kalman filter built on the MODEL, the plant varied): the peak |θ_a| plus twice the peak |θ_p| plus ten
times what is left after ``HORIZON`` s (a slow mode), every term in degrees. By linearity the worst start in
the box is exact: the responses to the θ_p and the θ_a start add in absolute value. A closed loop that is not
Schur stable at any plant of the set costs more than any stable one. The variables are log-factors on the
nominal LQR gain (signs kept, each bounded by ``gain_bound``), minimised by Nelder–Mead from the LQR gain
(deterministic: no random start). The result is computed from the config's model when the controller is built,
and cached per (model, estimator, settings).
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import expm
from scipy.optimize import minimize

from acrobot_hil.config.estimator import EstimatorSettings
from acrobot_hil.config.models import PlantParams
from acrobot_hil.control.linearise import upright_linearisation, without_coulomb
from acrobot_hil.dynamics import AcrobotModel

Matrix = NDArray[np.float64]

PARAMS: tuple[str, ...] = ("m_p", "m_a", "l_p", "l_a")
BOX = (math.radians(0.5), math.radians(1.0))  # the robustness study's start box (θ_p, θ_a)
HORIZON = 4.0  # s of transient scored (measured: 4 s kept one more start than 3 s at l_a 1.03, seed 0)
_SAMPLE = 10  # periods between scored samples (the swing lasts ~0.3 s: 10 ms resolves its peak)
_UNSTABLE = 1e6  # cost floor of a closed loop that is not Schur stable


def zoh(A: Matrix, B: Matrix, dt: float) -> tuple[Matrix, Matrix]:
    """The zero-order-hold discretisation (Ad, Bd) of ẋ = A x + B u at period ``dt``."""
    n, k = B.shape
    big = np.zeros((n + k, n + k))
    big[:n, :n], big[:n, n:] = A, B
    phi = expm(big * dt)
    return np.asarray(phi[:n, :n]), np.asarray(phi[:n, n:])


@functools.lru_cache(maxsize=64)
def _plant_zoh(plant_json: str, dt: float) -> tuple[Matrix, Matrix]:
    p = PlantParams.model_validate_json(plant_json)
    A, B = upright_linearisation(AcrobotModel.from_params(without_coulomb(p)))
    return zoh(np.asarray(A, dtype=float), np.asarray(B, dtype=float), dt)


@functools.lru_cache(maxsize=16)
def _filter_matrices(model_json: str, est_json: str, dt: float, quantum: tuple[float, float]) -> tuple[Matrix, ...]:
    # The Kalman stage's one-step Jacobians and its constant gain, exactly as estimation.stage builds them.
    from acrobot_hil.estimation.kalman import linearisation, steady_gain

    m = AcrobotModel.from_params(without_coulomb(PlantParams.model_validate_json(model_json)))
    F, G = linearisation(m, dt)
    L = steady_gain(m, EstimatorSettings.model_validate_json(est_json), dt, quantum)
    return np.asarray(F), np.asarray(G), np.asarray(L)


def closed_loop(
    model: PlantParams,
    plant: PlantParams,
    K: Matrix,
    dt: float,
    estimator: EstimatorSettings | None = None,
    quantum: tuple[float, float] = (0.0, 0.0),
) -> tuple[Matrix, Matrix, Matrix]:
    """(Φ, x0_θp, x0_θa): the discrete closed loop x⁺ = Φ x of u = −K x̂ on ``plant`` and the two unit starts.

    Without an estimator x = the plant state and x̂ = x. With one, x = (plant state, filter state): the filter
    on ``model`` predicts with the held torque and corrects with the two angles (estimation.kalman), and
    starts, as it does, at the measured angles at rest."""
    Ad, Bd = _plant_zoh(plant.model_dump_json(), dt)
    k = np.asarray(K, dtype=float).reshape(1, 4)
    e_p, e_a = np.zeros(4), np.zeros(4)
    e_p[0], e_a[1] = 1.0, 1.0
    if estimator is None:
        return Ad - Bd @ k, e_p, e_a
    F, G, L = _filter_matrices(model.model_dump_json(), estimator.model_dump_json(), dt, quantum)
    H = np.zeros((2, 6))
    H[0, 0] = H[1, 1] = 1.0
    kx = np.zeros((1, 6))
    kx[0, :4] = k
    prior = F - G @ kx  # x̂⁻ as a function of x̂
    top = np.hstack([Ad, -Bd @ kx])
    bottom = np.hstack([L @ H[:, :4] @ Ad, prior - L @ H[:, :4] @ Bd @ kx - L @ H @ prior])
    x_p, x_a = np.zeros(10), np.zeros(10)
    x_p[0] = x_p[4] = 1.0
    x_a[1] = x_a[5] = 1.0
    return np.vstack([top, bottom]), x_p, x_a


def plant_set(model: PlantParams, spread: float) -> list[PlantParams]:
    """The model and each of m_p, m_a, l_p, l_a scaled by 1 − ``spread`` and 1 + ``spread``, one at a time."""
    out = [model]
    for name in PARAMS:
        out += [model.scaled(**{name: f}) for f in (1.0 - spread, 1.0 + spread)]
    return out


def transient_cost(phi: Matrix, x_p: Matrix, x_a: Matrix, dt: float) -> float:
    """Worst-start cost over the start box (module text), in degrees; ≥ ``_UNSTABLE`` when not Schur stable."""
    rho = float(np.max(np.abs(np.linalg.eigvals(phi))))
    if not math.isfinite(rho) or rho >= 1.0:
        return _UNSTABLE * (1.0 + min(rho, 1e6) if math.isfinite(rho) else 2.0)
    step = np.linalg.matrix_power(phi, _SAMPLE)
    x = np.stack([x_p * BOX[0], x_a * BOX[1]], axis=1)
    peak_p = peak_a = 0.0
    for _ in range(max(1, round(HORIZON / (dt * _SAMPLE)))):
        peak_p = max(peak_p, float(np.abs(x[0]).sum()))
        peak_a = max(peak_a, float(np.abs(x[1]).sum()))
        x = step @ x
    tail = float(np.abs(x[0]).sum() + np.abs(x[1]).sum())
    return math.degrees(peak_a + 2.0 * peak_p + 10.0 * tail)


def worst_cost(
    K: Matrix,
    model: PlantParams,
    plants: list[PlantParams],
    dt: float,
    estimator: EstimatorSettings | None,
    quantum: tuple[float, float],
) -> float:
    """max over ``plants`` of :func:`transient_cost` for u = −K x̂ designed on ``model``."""
    return max(transient_cost(*closed_loop(model, p, K, dt, estimator, quantum), dt) for p in plants)


@functools.lru_cache(maxsize=32)
def _design(
    model_json: str,
    k0: tuple[float, ...],
    dt: float,
    est_json: str | None,
    quantum: tuple[float, float],
    spread: float,
    gain_bound: float,
) -> tuple[float, ...]:
    model = PlantParams.model_validate_json(model_json)
    est = None if est_json is None else EstimatorSettings.model_validate_json(est_json)
    plants = plant_set(model, spread)
    base = np.asarray(k0, dtype=float)
    bound = math.log(gain_bound)

    def cost(z: Matrix) -> float:
        over = float(np.sum(np.maximum(0.0, np.abs(z) - bound)))
        if over > 0.0:
            return _UNSTABLE * (1.0 + over)  # outside the gain bound: worse than any admissible gain
        return worst_cost(base * np.exp(z), model, plants, dt, est, quantum)

    res = minimize(cost, np.zeros(4), method="Nelder-Mead", options={"maxiter": 600, "xatol": 1e-4, "fatol": 1e-3})
    z = res.x if float(res.fun) <= cost(np.zeros(4)) else np.zeros(4)
    k = base * np.exp(z)
    if not np.all(np.isfinite(k)):
        raise ValueError("lqr: the robust design gave a gain that is not finite")
    return tuple(float(v) for v in k)


def robust_gain(
    model: PlantParams,
    k0: Matrix,
    dt: float,
    estimator: EstimatorSettings | None = None,
    quantum: tuple[float, float] = (0.0, 0.0),
    spread: float = 0.035,
    gain_bound: float = 10.0,
) -> Matrix:
    """The gain (1×4, u = −K x̂) minimising the worst transient over :func:`plant_set`, started from ``k0``."""
    k = _design(
        model.model_dump_json(),
        tuple(float(v) for v in np.asarray(k0, dtype=float).ravel()),
        float(dt),
        None if estimator is None else estimator.model_dump_json(),
        (float(quantum[0]), float(quantum[1])),
        float(spread),
        float(gain_bound),
    )
    return np.array([k])


__all__ = ["closed_loop", "plant_set", "robust_gain", "transient_cost", "worst_cost", "zoh"]
