"""The two-gain posture-loop tuning of ``kapitza`` and the upright spectra the docs quote, computed.

    .venv/bin/python -m acrobot_hil.control.tuning [--config configs/paper.yaml] [--json]

Everything here is the closed loop *linearised at upright*: the plant's vector field with the
controller's own ``torque`` fed back, differentiated by the central differences of
:mod:`acrobot_hil.control.linearise`. The posture clamp is inactive there, so only the gains
matter.

* :func:`literal_law_eigenvalues`: the law as printed (``kapitza-literal``). Its spectrum has a
  double zero (a Jordan block: neither posture nor angular momentum about the base is
  regulated), which central differences with step h resolve only as a pair ±O(h) (about ±2e-5
  at the default 1e-6 step); it is a zero, not a slow unstable mode.
* :func:`tune_posture`: the θ_a/θ̇_a-only posture loop (the one ``kapitza`` shipped with before its four
  gains were derived from the model by :mod:`acrobot_hil.control.posture`) that minimises the
  spectral abscissa (the largest closed-loop real part), by Nelder-Mead from a fixed start and
  a fixed initial simplex, so every run gives the same numbers. The spectral abscissa is not
  smooth at its minimum (three real parts coincide there), which a derivative-free simplex
  handles and a gradient method would not.
* :func:`weak_mode_coupling`: how weakly τ_a reaches the open-loop ±3 1/s mode, |wᵀB| for its
  left eigenvector w under the two usual normalisations (the number depends on it).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import scipy.linalg
from scipy.optimize import minimize

from acrobot_hil.config import AcrobotConfig, load_config
from acrobot_hil.control.kapitza import KapitzaController, KapitzaLiteralController
from acrobot_hil.control.linearise import jacobians, plant_vector_field, upright_linearisation
from acrobot_hil.dynamics import AcrobotModel, JointState

REPO = Path(__file__).resolve().parents[2]
# Start at "no posture loop": the literal law's double zero, the point the tuning departs from.
START = (0.0, 0.0)
# Initial simplex edge: the scale of the gains (θ_sdes per rad of θ_a, per rad/s of θ̇_a).
SIMPLEX_STEP = 0.01


def closed_loop_matrix(cfg: AcrobotConfig, *, literal: bool) -> np.ndarray:
    """A_cl = ∂ẋ/∂x at upright of ``cfg.plant`` under ``kapitza`` (or ``kapitza-literal``) from ``cfg``."""
    ctrl = KapitzaLiteralController(cfg) if literal else KapitzaController(cfg)
    f = plant_vector_field(AcrobotModel.from_params(cfg.plant))

    def f_cl(x: np.ndarray, _u: float) -> np.ndarray:
        tau = ctrl.torque(JointState(float(x[0]), float(x[1]), float(x[2]), float(x[3])), 0.0)
        return f(x, tau)

    a_cl, _ = jacobians(f_cl, np.zeros(4), 0.0)
    return a_cl


def _sorted(eig: np.ndarray) -> np.ndarray:
    """Eigenvalues by real part, most negative first (imaginary part breaks ties)."""
    return np.asarray(sorted(eig, key=lambda z: (z.real, z.imag)))


def literal_law_eigenvalues(cfg: AcrobotConfig) -> np.ndarray:
    """Closed-loop eigenvalues (1/s) at upright of the law exactly as printed, sorted by real part."""
    return _sorted(np.linalg.eigvals(closed_loop_matrix(cfg, literal=True)))


def with_posture(cfg: AcrobotConfig, k_a: float, d_a: float) -> AcrobotConfig:
    """``cfg`` with the posture loop's θ_a/θ̇_a gains replaced (θ_p feeds and the clamp kept)."""
    gains = cfg.controller.kapitza
    posture = gains.posture.model_copy(update={"k_a": k_a, "d_a": d_a})
    controller = cfg.controller.model_copy(update={"kapitza": gains.model_copy(update={"posture": posture})})
    return cfg.model_copy(update={"controller": controller})


def posture_eigenvalues(cfg: AcrobotConfig, k_a: float, d_a: float) -> np.ndarray:
    """Closed-loop eigenvalues (1/s) at upright of ``kapitza`` with posture gains (k_a, d_a)."""
    return _sorted(np.linalg.eigvals(closed_loop_matrix(with_posture(cfg, k_a, d_a), literal=False)))


def spectral_abscissa(cfg: AcrobotConfig, k_a: float, d_a: float) -> float:
    """The largest real part of :func:`posture_eigenvalues`; +inf where the linearisation is not finite."""
    a_cl = closed_loop_matrix(with_posture(cfg, k_a, d_a), literal=False)
    if not np.all(np.isfinite(a_cl)):
        return math.inf
    return float(np.max(np.linalg.eigvals(a_cl).real))


@dataclass(frozen=True)
class PostureTuning:
    """The minimiser's result: the gains, the spectral abscissa there (1/s) and the spectrum."""

    k_a: float
    d_a: float
    abscissa: float
    eigenvalues: np.ndarray
    evaluations: int


def tune_posture(cfg: AcrobotConfig, start: Sequence[float] = START) -> PostureTuning:
    """(k_a, d_a) minimising the spectral abscissa of ``kapitza`` linearised at upright (Nelder-Mead)."""
    x0 = np.asarray(start, dtype=float)
    if x0.shape != (2,) or not np.all(np.isfinite(x0)):
        raise ValueError(f"start must be two finite numbers (k_a, d_a), got {list(start)!r}")
    simplex = x0 + SIMPLEX_STEP * np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    res = minimize(
        lambda p: spectral_abscissa(cfg, float(p[0]), float(p[1])),
        x0,
        method="Nelder-Mead",
        options={"initial_simplex": simplex, "xatol": 1e-7, "fatol": 1e-10, "maxiter": 2000},
    )
    if not res.success or not math.isfinite(float(res.fun)):
        raise RuntimeError(f"posture tuning did not converge: {res.message}")
    k_a, d_a = float(res.x[0]), float(res.x[1])
    return PostureTuning(k_a, d_a, float(res.fun), posture_eigenvalues(cfg, k_a, d_a), int(res.nfev))


@dataclass(frozen=True)
class ModeCoupling:
    """|wᵀB| ((rad/s²)/(N·m)) of one open-loop mode s for its left eigenvector w, two normalisations."""

    s: float
    unit_left: float  # ‖w‖₂ = 1
    dual_unit_right: float  # wᵀv = 1 with ‖v‖₂ = 1 (v the right eigenvector)


def weak_mode_coupling(cfg: AcrobotConfig) -> list[ModeCoupling]:
    """Input coupling of each open-loop upright mode of ``cfg.plant``, by eigenvalue, most negative first."""
    a, b = upright_linearisation(AcrobotModel.from_params(cfg.plant))
    s, left, right = scipy.linalg.eig(a, left=True, right=True)
    out = []
    for i in np.argsort(s.real):
        w, v = left[:, i], right[:, i]  # scipy returns both with unit 2-norm
        wb = abs(complex((w.conj() @ b)[0]))
        out.append(ModeCoupling(float(s[i].real), wb, wb / abs(complex(w.conj() @ v))))
    return out


def summary(cfg: AcrobotConfig) -> dict[str, Any]:
    """Every figure this module backs, for the README and ``--json``."""

    def eig_list(e: np.ndarray) -> list[list[float]]:
        return [[float(z.real), float(z.imag)] for z in e]

    opt = tune_posture(cfg)
    # The posture loop ``kapitza`` runs with for this config: derived from the model unless set (control.posture).
    resolved = KapitzaController(cfg).gains.posture
    at_config = _sorted(np.linalg.eigvals(closed_loop_matrix(cfg, literal=False)))
    return {
        "literal_eigenvalues": eig_list(literal_law_eigenvalues(cfg)),
        "optimum": {"k_a": opt.k_a, "d_a": opt.d_a, "abscissa": opt.abscissa, "evaluations": opt.evaluations},
        "optimum_eigenvalues": eig_list(opt.eigenvalues),
        "config_gains": {
            "k_p": resolved.k_p,
            "k_a": resolved.k_a,
            "d_p": resolved.d_p,
            "d_a": resolved.d_a,
            "derived": cfg.controller.kapitza.posture.derived,
            "abscissa": float(np.max(at_config.real)),
        },
        "config_eigenvalues": eig_list(at_config),
        "mode_coupling": [vars(m) for m in weak_mode_coupling(cfg)],
    }


def _fmt_eig(e: list[list[float]]) -> str:
    return ", ".join(f"{re:.4g}{im:+.4g}j" if im else f"{re:.4g}" for re, im in e)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m acrobot_hil.control.tuning", description=__doc__.splitlines()[0])
    ap.add_argument("--config", type=Path, default=REPO / "configs" / "paper.yaml")
    ap.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    args = ap.parse_args(argv)
    from acrobot_hil.config.loader import ConfigError

    try:
        cfg = load_config(args.config)
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    try:
        out = summary(cfg)
    except (ValueError, RuntimeError, ZeroDivisionError, np.linalg.LinAlgError) as err:
        print(f"error: {args.config}: {err}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(out))
        return 0
    o, c = out["optimum"], out["config_gains"]
    print(
        f"literal law at upright, eigenvalues (1/s): {_fmt_eig(out['literal_eigenvalues'])} "
        "(the pair next to 0 is a double zero, resolved by the central differences as ±O(step))"
    )
    print(
        f"posture optimum: k_a = {o['k_a']:.5f}, d_a = {o['d_a']:.5f} s, spectral abscissa {o['abscissa']:.4f} 1/s "
        f"({o['evaluations']} evaluations); eigenvalues {_fmt_eig(out['optimum_eigenvalues'])}"
    )
    how = "derived from the model (LQR-matched)" if c["derived"] else "as configured"
    print(
        f"config posture gains ({how}): k_p = {c['k_p']:.4g}, k_a = {c['k_a']:.4g}, d_p = {c['d_p']:.4g} s, "
        f"d_a = {c['d_a']:.4g} s: spectral abscissa {c['abscissa']:.4f} 1/s; "
        f"eigenvalues {_fmt_eig(out['config_eigenvalues'])}"
    )
    for m in out["mode_coupling"]:
        print(
            f"open-loop mode s = {m['s']:+.4f} 1/s: |wᵀB| = {m['unit_left']:.4g} (‖w‖ = 1), "
            f"{m['dual_unit_right']:.4g} (wᵀv = 1, ‖v‖ = 1)"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
