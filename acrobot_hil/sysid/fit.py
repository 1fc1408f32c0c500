"""Least squares on the base parameters, their standard errors, and a plant that has exactly those parameters.

The pipeline, each step a small function: rates from positions (one Savitzky–Golay derivative, zero phase,
offline) → the windowed momentum regression (``regressor.py``) → an excitation check (condition number of the
column-scaled regressor) → ordinary least squares with the covariance σ² (XᵀX)⁻¹ → the physical parameters and
their standard errors (delta method) → a validation on data the fit never saw.

Why Savitzky–Golay. Identification runs after the experiment, so the rate may use samples on both sides of t
(zero phase lag), and a local cubic fit differentiates the quantised position once without the ringing of a
plain difference. scipy's ``savgol_filter`` is the well-kept implementation; there is no second derivative
anywhere (``regressor.py`` says why).

From π to a plant. Only π is identifiable; many inertial parameter sets share it and give the same motion. The
plant written out is the one with point masses (no link inertia about the CoM) that reproduces π exactly:
l_p = a_c/k_a always; with the base config's links "mass at the tip" (com_* unset) the masses sit at the tips and
any remainder of a_pp is reported as inertia_p; with com_* set, the CoMs move instead. A rotor on the elbow is
separable only through a gear ratio N > 1 (a_aa − a_pa = (N² − N) J_r).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.signal import savgol_filter

from acrobot_hil.config.models import Friction, PlantParams
from acrobot_hil.sysid.regressor import BASE_PARAMETERS, windowed_regression

FloatArray = NDArray[np.float64]

MAX_CONDITION = 1e4  # of the column-scaled regressor: above this, the excitation does not separate the parameters
PHYSICAL: tuple[str, ...] = (
    "m_p",
    "m_a",
    "l_p",
    "l_a",
    "com_p",
    "com_a",
    "inertia_p",
    "rotor_inertia",
    "viscous_p",
    "viscous_a",
    "coulomb_p",
    "coulomb_a",
)


class IdentificationError(Exception):
    """The data cannot identify the plant (say why in one line)."""


@dataclass(frozen=True)
class Record:
    """One uniformly sampled experiment: time (s), measured angles (rad), applied elbow torque (N·m)."""

    t: FloatArray
    theta_p: FloatArray
    theta_a: FloatArray
    tau_a: FloatArray
    omega_p: FloatArray | None = None  # the drive's rates, if the log has trustworthy ones; else derived
    omega_a: FloatArray | None = None

    def __post_init__(self) -> None:
        n = self.t.size
        for name in ("theta_p", "theta_a", "tau_a"):
            if getattr(self, name).shape != (n,):
                raise IdentificationError(f"{name} has {getattr(self, name).size} samples, t has {n}")
        if n < 3:
            raise IdentificationError(f"a record needs at least 3 samples, got {n}")
        if not all(np.isfinite(getattr(self, k)).all() for k in ("t", "theta_p", "theta_a", "tau_a")):
            raise IdentificationError("a record holds non-finite samples")
        dt = np.diff(self.t)
        if dt.min() <= 0.0 or (dt.max() - dt.min()) > 1e-6 * max(1.0, float(np.median(dt))) + 1e-9:
            raise IdentificationError("samples are not uniformly spaced in time (resample first)")

    def split(self, fraction: float) -> tuple[Record, Record]:
        """(first part, held-out rest) at ``fraction`` of the samples."""
        k = int(self.t.size * fraction)

        def part(s: slice) -> Record:
            return Record(
                self.t[s],
                self.theta_p[s],
                self.theta_a[s],
                self.tau_a[s],
                None if self.omega_p is None else self.omega_p[s],
                None if self.omega_a is None else self.omega_a[s],
            )

        return part(slice(0, k)), part(slice(k, None))


def rates(t: FloatArray, theta: FloatArray, window_s: float = 0.021) -> FloatArray:
    """θ̇ from sampled θ: a zero-phase local cubic fit (Savitzky–Golay), one derivative."""
    dt = float(np.median(np.diff(t)))
    n = max(5, round(window_s / dt) | 1)
    n = min(n, theta.size - (1 - theta.size % 2))
    return np.asarray(savgol_filter(theta, n, 3, deriv=1, delta=dt, mode="interp"))


@dataclass(frozen=True)
class Regression:
    X: FloatArray
    y: FloatArray


def regression(records: Sequence[Record], *, window_s: float, g: float, coulomb_eps: float) -> Regression:
    Xs, ys = [], []
    for r in records:
        wp = r.omega_p if r.omega_p is not None else rates(r.t, r.theta_p)
        wa = r.omega_a if r.omega_a is not None else rates(r.t, r.theta_a)
        dt = float(np.median(np.diff(r.t)))
        window = max(2, round(window_s / dt))
        if r.t.size < window + 1:
            continue
        X, y = windowed_regression(
            r.t, r.theta_p, r.theta_a, wp, wa, r.tau_a, window=window, g=g, coulomb_eps=coulomb_eps
        )
        Xs.append(X)
        ys.append(y)
    if not Xs:
        raise IdentificationError(f"no record is longer than one {window_s} s window")
    return Regression(np.concatenate(Xs), np.concatenate(ys))


def condition_number(X: FloatArray) -> float:
    """Of the regressor with unit-norm columns: insensitive to the parameters' units."""
    norms = np.linalg.norm(X, axis=0)
    if np.any(norms == 0.0):
        return float("inf")
    s = np.linalg.svd(X / norms, compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > 0 else float("inf")


@dataclass(frozen=True)
class BaseFit:
    pi: FloatArray
    cov: FloatArray
    condition: float
    rows: int
    residual_rms: float

    @property
    def stderr(self) -> FloatArray:
        return np.sqrt(np.maximum(np.diag(self.cov), 0.0))


def fit_base(reg: Regression, max_condition: float = MAX_CONDITION) -> BaseFit:
    X, y = reg.X, reg.y
    p = X.shape[1]
    if X.shape[0] <= p:
        raise IdentificationError(f"{X.shape[0]} equations for {p} parameters: record longer data")
    cond = condition_number(X)
    if not cond <= max_condition:
        norms = np.linalg.norm(X, axis=0)
        dead = [BASE_PARAMETERS[i] for i in np.flatnonzero(norms == 0.0)]
        why = f" ({', '.join(dead)} not excited at all)" if dead else ""
        raise IdentificationError(
            f"excitation too poor: condition number {cond:.3g} > {max_condition:.3g}{why}; "
            "excite more (amplitude, band, duration)"
        )
    norms = np.linalg.norm(X, axis=0)
    Xs = X / norms
    sol, *_ = np.linalg.lstsq(Xs, y, rcond=None)
    pi = sol / norms
    resid = y - X @ pi
    dof = X.shape[0] - p
    sigma2 = float(resid @ resid) / dof
    cov_s = sigma2 * np.linalg.inv(Xs.T @ Xs)
    cov = cov_s / np.outer(norms, norms)
    return BaseFit(pi=pi, cov=cov, condition=cond, rows=X.shape[0], residual_rms=float(np.sqrt(sigma2)))


def plant_from_base(pi: FloatArray, base: PlantParams) -> PlantParams:
    """The point-mass plant with base parameters ``pi`` (see the module text); geometry flags from ``base``."""
    a_pp, a_pa, a_aa, a_c, k_p, k_a, v_p, v_a, c_p, c_a = (float(v) for v in pi)
    if not (k_a > 0.0 and a_c > 0.0 and a_aa > 0.0):
        raise IdentificationError(f"identified k_a={k_a:.4g}, a_c={a_c:.4g}, a_aa={a_aa:.4g} must be positive")
    n = base.gear_ratio
    j_r = (a_aa - a_pa) / (n * n - n) if n > 1.0 else 0.0
    j_r = max(0.0, j_r)
    a_link = a_aa - n * n * j_r  # m_a lc_a² (+ I_a): the distal link alone
    l_p = a_c / k_a
    lc_a = a_link / k_a
    m_a = k_a * k_a / a_link
    s1 = k_p - m_a * l_p  # m_p lc_p
    s2 = a_pp - j_r - m_a * l_p * l_p - a_link  # m_p lc_p² + I_p
    if not (s1 > 0.0 and s2 > 0.0):
        raise IdentificationError(f"identified parameters imply a non-positive proximal mass (k_p={k_p:.4g})")
    if base.com_p is None:
        m_p, com_p, inertia_p = s1 / l_p, None, max(0.0, s2 - s1 * l_p)
    else:
        m_p, com_p, inertia_p = s1 * s1 / s2, min(l_p, s2 / s1), 0.0
    if base.com_a is None:
        l_a, com_a = lc_a, None
    else:
        l_a, com_a = max(base.l_a, lc_a), lc_a
    friction = Friction(
        viscous_p=max(0.0, v_p),
        viscous_a=max(0.0, v_a),
        coulomb_p=max(0.0, c_p),
        coulomb_a=max(0.0, c_a),
        coulomb_smoothing=base.friction.coulomb_smoothing,
    )
    return base.model_copy(
        update={
            "m_p": m_p,
            "m_a": m_a,
            "l_p": l_p,
            "l_a": l_a,
            "com_p": com_p,
            "com_a": com_a,
            "inertia_p": inertia_p,
            "inertia_a": 0.0,
            "rotor_inertia": j_r,
            "friction": friction,
        }
    )


def physical_vector(p: PlantParams) -> FloatArray:
    f = p.friction
    return np.array(
        [
            p.m_p,
            p.m_a,
            p.l_p,
            p.l_a,
            p.l_p if p.com_p is None else p.com_p,
            p.l_a if p.com_a is None else p.com_a,
            p.inertia_p,
            p.rotor_inertia,
            f.viscous_p,
            f.viscous_a,
            f.coulomb_p,
            f.coulomb_a,
        ]
    )


def physical_stderr(fit: BaseFit, base: PlantParams) -> FloatArray:
    """Standard errors of ``PHYSICAL`` by the delta method (central differences of ``plant_from_base``)."""
    f: Callable[[FloatArray], FloatArray] = lambda pi: physical_vector(plant_from_base(pi, base))  # noqa: E731
    J = np.zeros((len(PHYSICAL), fit.pi.size))
    for i in range(fit.pi.size):
        h = 1e-6 * max(abs(float(fit.pi[i])), 1e-3)
        e = np.zeros_like(fit.pi)
        e[i] = h
        J[:, i] = (f(fit.pi + e) - f(fit.pi - e)) / (2.0 * h)
    return np.sqrt(np.maximum(np.diag(J @ fit.cov @ J.T), 0.0))


__all__ = [
    "MAX_CONDITION",
    "PHYSICAL",
    "BaseFit",
    "IdentificationError",
    "Record",
    "Regression",
    "condition_number",
    "fit_base",
    "physical_stderr",
    "physical_vector",
    "plant_from_base",
    "rates",
    "regression",
]
