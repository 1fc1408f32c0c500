"""What ``/acrobot/estimate`` holds each cycle, for ``run`` and ``sim`` alike (one reporter, two drivers)."""

from __future__ import annotations

from typing import Any

from acrobot_hil.control.base import Controller
from acrobot_hil.estimation.stage import EstimatedController


def estimate_sources(controller: Controller) -> tuple[EstimatedController | None, Any]:
    """The stages whose estimates are logged: the Kalman stage, and a law with a disturbance observer (the
    MPC's ``last_disturbance``), behind the stage or not."""
    kalman = controller if isinstance(controller, EstimatedController) else None
    law: Any = kalman.inner if kalman is not None else controller
    # Only while the law's own observer is what it plans with: behind the stage the MPC reads the filter's d̂,
    # which the Kalman message already carries (``disturbance_source``: estimator/observer/none).
    own = hasattr(law, "last_disturbance") and getattr(law, "disturbance_source", "observer") == "observer"
    return kalman, (law if own else None)


def has_estimates(controller: Controller) -> bool:
    return any(src is not None for src in estimate_sources(controller))


def estimate_messages(kalman: EstimatedController | None, observer: Any) -> list[dict[str, Any]]:
    """This cycle's messages, one per source (SI: rad, rad/s, N·m)."""
    out: list[dict[str, Any]] = []
    if kalman is not None:
        e = kalman.last_estimate  # None until the law first ran: the message then carries the source only
        out.append(
            {"source": "kalman"}
            if e is None
            else {
                "source": "kalman",
                "theta_p": float(e.theta_p),
                "theta_a": float(e.theta_a),
                "omega_p": float(e.omega_p),
                "omega_a": float(e.omega_a),
                "d_p": float(e.d_p),
                "d_a": float(e.d_a),
            }
        )
    if observer is not None:
        d_p, d_a = observer.last_disturbance
        out.append({"source": "mpc_observer", "d_p": float(d_p), "d_a": float(d_a)})
    return out


__all__ = ["estimate_messages", "estimate_sources", "has_estimates"]
