"""The |τ_a| bound a controller designs with itself, as distinct from the host clamp ``limits.torque``.

The MPC bounds its plan and LQR-I stops integrating at this bound. By default it *is*
``limits.torque`` (a plan above the clamp would be cut by the safety layer; integrating while the
clamp saturates the command is wind-up). A configured bound can only lower it, and
``torque_bound_note`` says so in one line where a run starts.
"""

from __future__ import annotations

from acrobot_hil.config.models import AcrobotConfig

_FIELDS = {"mpc": "controller.mpc.torque_limit", "lqr-integral": "controller.lqr_integral.torque_limit"}


def design_torque_limit(configured: float | None, limits_torque: float) -> float:
    """The controller's own |τ_a| bound (N·m): ``limits_torque`` unless ``configured`` is lower."""
    return limits_torque if configured is None else min(configured, limits_torque)


def controller_torque_limit(cfg: AcrobotConfig, kind: str | None = None) -> float | None:
    """The bound controller ``kind`` (default ``controller.kind``) designs with; None if it has none."""
    kind = cfg.controller.kind if kind is None else kind
    if kind == "mpc":
        return design_torque_limit(cfg.controller.mpc.torque_limit, cfg.limits.torque)
    if kind == "lqr-integral":
        return design_torque_limit(cfg.controller.lqr_integral.torque_limit, cfg.limits.torque)
    return None


def torque_bound_note(cfg: AcrobotConfig, kind: str | None = None) -> str | None:
    """One line when the controller's own bound differs from ``limits.torque``, else None."""
    kind = cfg.controller.kind if kind is None else kind
    bound = controller_torque_limit(cfg, kind)
    if bound is None or bound == cfg.limits.torque:
        return None
    what = "plans with" if kind == "mpc" else "stops integrating above"
    return (
        f"note: {kind} {what} |τ_a| <= {bound:g} N·m ({_FIELDS[kind]}), below limits.torque = {cfg.limits.torque:g} N·m"
    )


def sweep_bound_note(cfg: AcrobotConfig, kind: str, clamp: float) -> str | None:
    """One line when a sweep clamps at ``clamp`` (``--torque-limit``) but ``kind`` designs with another bound.

    E.g. ``roa --torque-limit 150`` on a config with ``limits.torque: 500``: the MPC plans with 500 N·m
    and the sweep cuts its plan to 150, which is not the MPC of configs/evidence-150.yaml."""
    bound = controller_torque_limit(cfg, kind)
    if bound is None or bound == clamp:
        return None
    return (
        f"note: {kind} designs with |τ_a| <= {bound:g} N·m ({_FIELDS[kind]} / limits.torque), "
        f"the sweep clamps at {clamp:g} N·m"
    )
