"""How far the true plant may differ from the controller's model before the balance is lost.

Everything here is about the plant linearised at the upright, x = (θ_p, θ_a, θ̇_p, θ̇_a), input τ_a:

- the open-loop poles (eigenvalues of A);
- the transmission zeros of τ_a → θ_a (finite generalised eigenvalues of the Rosenbrock pencil);
- how controllable the unstable mode is: the PBH measure σ_min([A − λI, B]) at each unstable pole, and the
  distance to uncontrollability min over complex λ of the same quantity (Eising);
- for a controller that is linear near the upright, per parameter (m_p, m_a, l_p, l_a), the contiguous range of
  factors on the controller's model, around 1, over which the linearised closed loop with that *true* plant stays
  stable.

Why this matters. The section IV plant has a right-half-plane zero of τ_a → θ_a almost on top of its unstable pole:
the unstable mode is nearly uncontrollable through the elbow, a fixed gain needs the pole–zero gap to be where the
model says it is, and a few per cent of error in any parameter moves it. The ranges say how accurately a lab must
identify its rig before a fixed law tuned on the model can be expected to balance it.

What the linear analysis leaves out, on purpose: Coulomb friction (not differentiable at rest; the smoothed tanh
model would give a huge, meaningless slope), the 1 kHz zero-order hold and bus delays, torque limits, and any
controller that is not linear time-invariant near the upright (the MPC): for those the ranges are not applicable.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import eig, svdvals
from scipy.optimize import minimize

from acrobot_hil.config.models import AcrobotConfig, PlantParams
from acrobot_hil.control.batch import BatchController
from acrobot_hil.control.kapitza import KapitzaController
from acrobot_hil.control.linearise import upright_linearisation
from acrobot_hil.control.lqr_integral import LqrIntegralController
from acrobot_hil.control.registry import make_controller
from acrobot_hil.dynamics import AcrobotModel, JointState
from acrobot_hil.estimation.stage import EstimatedController

Matrix = NDArray[np.float64]

SCANNED: tuple[str, ...] = ("m_p", "m_a", "l_p", "l_a")
SCAN_LOW, SCAN_HIGH = 0.5, 1.5
_SCAN_STEP = 0.005  # coarse grid; each edge is then bisected to _EDGE_TOL
_EDGE_TOL = 1e-5
_STABLE_MARGIN = 1e-9  # max Re(λ) must be below −this: a closed loop on the imaginary axis is not stable
_FD_STEP = 1e-6  # central difference on the controller's torque: truncation ~1e-12, round-off ~1e-10
_THETA_A = np.array([[0.0, 1.0, 0.0, 0.0]])  # output θ_a
# Kinds with dynamics of their own that no fixed gain describes (checked before the controller is built).
NOT_LINEAR: dict[str, str] = {
    "mpc": "mpc re-plans a constrained nonlinear problem; it has no fixed linear gain",
    "adaptive-lqr": "adaptive-lqr re-identifies the plant and re-solves its gain online; it has no fixed linear gain",
}


@dataclass(frozen=True)
class LinearLaw:
    """u = C z + D x, ż = A z + B x: a controller linearised at the upright (z: its internal state)."""

    A: Matrix
    B: Matrix
    C: Matrix
    D: Matrix


class NotLinearError(Exception):
    """The controller is not linear time-invariant near the upright (say why)."""


def plant_without_coulomb(p: PlantParams) -> PlantParams:
    """The plant the linear analysis can see: Coulomb friction has no slope at rest (see the module text)."""
    fr = p.friction.model_copy(update={"coulomb_p": 0.0, "coulomb_a": 0.0})
    return p.model_copy(update={"friction": fr})


def linearised_plant(p: PlantParams) -> tuple[Matrix, Matrix]:
    """(A, B) at the upright, Coulomb friction left out."""
    A, B = upright_linearisation(AcrobotModel.from_params(plant_without_coulomb(p)))
    return np.asarray(A, dtype=float), np.asarray(B, dtype=float)


def transmission_zeros(A: Matrix, B: Matrix, C: Matrix) -> NDArray[np.complex128]:
    """Finite zeros of the SISO system (A, B, C, 0): the generalised eigenvalues of the Rosenbrock pencil."""
    n = A.shape[0]
    pencil = np.block([[A, B], [C, np.zeros((1, 1))]])
    mass = np.zeros((n + 1, n + 1))
    mass[:n, :n] = np.eye(n)
    w = eig(pencil, mass, right=False)
    finite = w[np.isfinite(w)]
    return np.asarray(finite[np.abs(finite) < 1e12], dtype=np.complex128)


def pbh_measure(A: Matrix, B: Matrix, lam: complex) -> float:
    """σ_min([A − λI, B]): zero exactly when the mode at λ cannot be moved by the input."""
    n = A.shape[0]
    return float(svdvals(np.hstack([A - lam * np.eye(n), B]))[-1])


def distance_to_uncontrollability(A: Matrix, B: Matrix) -> float:
    """min over complex λ of σ_min([A − λI, B]) (Eising 1984), started from every open-loop pole.

    The minimiser is deterministic (Nelder–Mead from fixed starts). The figure carries the state's units
    (rad, rad/s) and the input's (N·m): compare it between plants, not with a universal threshold.
    """
    best = np.inf
    for lam in np.linalg.eigvals(A):
        res = minimize(
            lambda v: pbh_measure(A, B, complex(v[0], v[1])),
            x0=np.array([lam.real, lam.imag]),
            method="Nelder-Mead",
            options={"xatol": 1e-10, "fatol": 1e-14, "maxiter": 2000},
        )
        best = min(best, float(res.fun))
    return best


def linear_law(controller: BatchController) -> LinearLaw:
    """The controller's linearisation at the upright.

    Static laws are differentiated numerically through their own ``torque`` (so what is analysed is what runs);
    lqr-integral is its 5-state gain with the integrator ż = θ_p; kapitza with posture integral action
    (``posture.q_integral`` > 0) gets its integrator ż = θ_a; anything with its own dynamics otherwise
    (the MPC's plan and observer) is not linear time-invariant: ``NotLinearError``.
    """
    if isinstance(controller, LqrIntegralController):
        k = np.asarray(controller.gain, dtype=float)
        return LinearLaw(
            A=np.zeros((1, 1)), B=np.array([[1.0, 0.0, 0.0, 0.0]]), C=np.array([[-k[4]]]), D=-k[:4].reshape(1, 4)
        )
    if controller.name in NOT_LINEAR:
        raise NotLinearError(NOT_LINEAR[controller.name])
    integrator = isinstance(controller, KapitzaController) and bool(controller.law.posture_k_i)
    D = np.zeros((1, 4))
    for i in range(4):
        e = np.zeros(4)
        e[i] = _FD_STEP
        controller.reset()
        up = controller.torque(JointState(*e), 0.0)
        controller.reset()
        down = controller.torque(JointState(*(-e)), 0.0)
        D[0, i] = (up - down) / (2.0 * _FD_STEP)
    controller.reset()
    if integrator:
        # kapitza with posture integral action: ż = θ_a, and τ_a's slope in z through its own ``integral``.
        assert isinstance(controller, KapitzaController)
        slope = []
        for sign in (1.0, -1.0):
            controller.reset()
            controller.integral = sign * _FD_STEP
            slope.append(controller.torque(JointState(0.0, 0.0, 0.0, 0.0), 0.0))
        controller.reset()
        c_z = (slope[0] - slope[1]) / (2.0 * _FD_STEP)
        return LinearLaw(A=np.zeros((1, 1)), B=np.array([[0.0, 1.0, 0.0, 0.0]]), C=np.array([[c_z]]), D=D)
    return LinearLaw(A=np.zeros((0, 0)), B=np.zeros((0, 4)), C=np.zeros((1, 0)), D=D)


def closed_loop(A: Matrix, B: Matrix, law: LinearLaw) -> Matrix:
    """State matrix of plant (A, B) under ``law``, on (x, z)."""
    return np.block([[A + B @ law.D, B @ law.C], [law.B, law.A]]) if law.A.size else A + B @ law.D


def spectral_abscissa(M: Matrix) -> float:
    return float(np.max(np.linalg.eigvals(M).real))


def is_stable(model: PlantParams, law: LinearLaw, **factors: float) -> bool:
    A, B = linearised_plant(model.scaled(**factors))
    return spectral_abscissa(closed_loop(A, B, law)) < -_STABLE_MARGIN


def _edge(model: PlantParams, law: LinearLaw, name: str, stable: float, unstable: float) -> float:
    """Bisect between a stable and an unstable factor; the stable end is returned."""
    while abs(unstable - stable) > _EDGE_TOL:
        mid = 0.5 * (stable + unstable)
        if is_stable(model, law, **{name: mid}):
            stable = mid
        else:
            unstable = mid
    return stable


def stable_range(model: PlantParams, law: LinearLaw, name: str) -> tuple[float, float] | None:
    """The contiguous factor range around 1 on ``name`` (within [0.5, 1.5]) where the closed loop is stable.

    None when the loop is not stable at the nominal model itself. An end equal to 0.5 or 1.5 means "at least".
    """
    if not is_stable(model, law):
        return None
    ends: list[float] = []
    for direction, limit in ((-1.0, SCAN_LOW), (1.0, SCAN_HIGH)):
        last_stable = 1.0
        n_steps = round(abs(limit - 1.0) / _SCAN_STEP)
        end = limit
        for i in range(1, n_steps + 1):
            f = 1.0 + direction * i * _SCAN_STEP
            if not is_stable(model, law, **{name: f}):
                end = _edge(model, law, name, last_stable, f)
                break
            last_stable = f
        ends.append(end)
    return ends[0], ends[1]


@dataclass
class Margins:
    """What ``acrobot-hil margins`` prints; ``as_json`` gives the keys the CLI documents."""

    poles: list[complex]
    zeros: list[complex]
    unstable_poles: list[complex]
    rhp_zeros: list[complex]
    pbh_unstable: list[float]
    distance_to_uncontrollability: float
    controller: str
    stable_range: dict[str, tuple[float, float] | None] = field(default_factory=dict)
    not_applicable: str | None = None  # why the ranges are missing
    true_plant_stable: bool | None = None  # the configured `plant` under the controller, linearised

    def as_json(self) -> dict[str, object]:
        def cx(v: list[complex]) -> list[list[float]]:
            return [[float(z.real), float(z.imag)] for z in v]

        return {
            "poles": cx(self.poles),
            "zeros": cx(self.zeros),
            "unstable_poles": cx(self.unstable_poles),
            "rhp_zeros": cx(self.rhp_zeros),
            "pbh_unstable": self.pbh_unstable,
            "distance_to_uncontrollability": self.distance_to_uncontrollability,
            "controller": self.controller,
            "stable_range": {k: (list(v) if v is not None else None) for k, v in self.stable_range.items()},
            "not_applicable": self.not_applicable,
            "true_plant_stable": self.true_plant_stable,
        }


def _sorted(v: NDArray[np.generic]) -> list[complex]:
    return sorted((complex(z) for z in v), key=lambda z: (z.real, z.imag))


def compute_margins(cfg: AcrobotConfig, kind: str | None = None) -> Margins:
    """Margins of ``cfg.controller_model`` under controller ``kind`` (default: the configured one)."""
    kind = kind or cfg.controller.kind
    model = cfg.controller_model
    A, B = linearised_plant(model)
    poles = _sorted(np.linalg.eigvals(A))
    zeros = _sorted(transmission_zeros(A, B, _THETA_A))
    unstable = [p for p in poles if p.real > 0]
    out = Margins(
        poles=poles,
        zeros=zeros,
        unstable_poles=unstable,
        rhp_zeros=[z for z in zeros if z.real > 0],
        pbh_unstable=[pbh_measure(A, B, p) for p in unstable],
        distance_to_uncontrollability=distance_to_uncontrollability(A, B),
        controller=kind,
    )
    if kind in NOT_LINEAR:
        out.not_applicable = NOT_LINEAR[kind]
        return out
    ctrl = make_controller(kind, cfg)
    # The estimator stage is left out: at the upright it passes the state through, up to its own dynamics.
    law = linear_law(ctrl.inner if isinstance(ctrl, EstimatedController) else ctrl)
    out.stable_range = {name: stable_range(model, law, name) for name in SCANNED}
    At, Bt = linearised_plant(cfg.plant)
    out.true_plant_stable = spectral_abscissa(closed_loop(At, Bt, law)) < -_STABLE_MARGIN
    return out


__all__ = [
    "NOT_LINEAR",
    "SCANNED",
    "LinearLaw",
    "Margins",
    "NotLinearError",
    "closed_loop",
    "compute_margins",
    "distance_to_uncontrollability",
    "linear_law",
    "linearised_plant",
    "pbh_measure",
    "stable_range",
    "transmission_zeros",
]
