"""Coulomb friction at the unactuated base (issue 12 section 4): the physics of a stuck base, and a rerun.

    .venv/bin/python -m acrobot_hil.control.coulomb [--config F] [--controller K ...] [--starts 8] [--seed 0]
                                                    [--base-damping D]

When the base sticks, the Acrobot is one link (the upper) on a fixed base, fully actuated by the elbow,
and static friction holds any posture whose gravity torque about the base is at most the friction level c.
A stuck rest state inside the convergence box (2°, ``closedloop.success``) therefore IS success, but only
where such a rest can be held with |θ_a| ≤ 2°: the gravity torque about the base at rest is
g·(A sin θ_p + B sin(θ_p + θ_a)) with A = m_p l_cp + m_a l_p and B = m_a l_ca, so θ_p must satisfy
|A sin θ_p + B sin(θ_p ± 2°)| ≤ c/g for some elbow angle within the box. :func:`stuck_theta_p_limit` is that
bound; on the section IV plant it is 0.56°, 0.62°, 0.72° and 0.91° at the study's 0.1, 0.25, 0.5 and 1 N·m.
A law scores on these levels only if its base comes to rest that close to upright.

``main`` reruns the study's Coulomb category (its levels taken from ``robustness.study.default_levels``, so
the same friction at BOTH joints, the same seeded starts, 10 s, 150 N·m) plus the nominal row, and prints per
level the starts kept, the score and the largest final |θ_p|, |θ_a|. ``--base-damping D`` designs the law on
the controller's model with a viscous base damping D (N·m·s/rad) added: a linear stand-in for a stuck base.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from acrobot_hil.closedloop.success import CONVERGE_ANGLE
from acrobot_hil.config import AcrobotConfig, load_config
from acrobot_hil.config.models import PlantParams
from acrobot_hil.controller_names import CONTROLLER_NAMES
from acrobot_hil.dynamics import AcrobotModel
from acrobot_hil.robustness.study import Level, StudyResult, default_levels, run_study

REPO = Path(__file__).resolve().parents[2]
CATEGORY = "Coulomb friction"


def coulomb_levels(torque_limit: float = 150.0) -> list[Level]:
    """The nominal row and the study's Coulomb levels, exactly as ``acrobot-hil robust`` runs them."""
    return [lv for lv in default_levels(torque_limit) if lv.category in ("nominal", CATEGORY)]


def neutral_posture(params: PlantParams, theta_p: float) -> float:
    """The elbow angle (rad) that puts the whole CoM over the base pivot at base angle ``theta_p``: the
    posture whose gravity torque about the base is zero, which a stuck base holds at any friction level."""
    m = AcrobotModel.from_params(params)
    s = m.grav_p / m.grav_a * math.sin(theta_p)
    if abs(s) > 1.0:
        raise ValueError(f"no neutral posture at θ_p = {theta_p!r} rad: the upper link cannot balance the lower")
    return -theta_p - math.asin(s)


def base_gravity_torque(params: PlantParams, theta_p: float, theta_a: float) -> float:
    """Gravity torque (N·m) about the base pivot at rest; positive tips θ_p further positive."""
    m = AcrobotModel.from_params(params)
    return m.grav_p * math.sin(theta_p) + m.grav_a * math.sin(theta_p + theta_a)


def stuck_theta_p_limit(params: PlantParams, coulomb: float, angle_box: float = CONVERGE_ANGLE) -> float:
    """The largest |θ_p| (rad) at which a base held by Coulomb friction ``coulomb`` (N·m) can rest with
    |θ_a| ≤ ``angle_box``: the elbow leans by the box's edge, the friction takes what gravity leaves over."""
    if not (math.isfinite(coulomb) and coulomb >= 0.0):
        raise ValueError(f"Coulomb friction must be a finite number ≥ 0, not {coulomb!r}")
    lo, hi = 0.0, angle_box
    # The residual torque at the best elbow angle grows monotonically with θ_p: bisect for where it meets c.
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if base_gravity_torque(params, mid, -angle_box) <= coulomb:
            lo = mid
        else:
            hi = mid
    return lo


def with_base_damping(cfg: AcrobotConfig, damping: float) -> AcrobotConfig:
    """``cfg`` whose controller is designed on its model plus a viscous base damping (N·m·s/rad)."""
    model = cfg.controller_model
    fr = model.friction.model_copy(update={"viscous_p": model.friction.viscous_p + damping})
    ctl = cfg.controller.model_copy(update={"model": model.model_copy(update={"friction": fr})})
    return cfg.model_copy(update={"controller": ctl})


def coulomb_study(cfg: AcrobotConfig, controller: str, *, starts: int = 8, seed: int = 0) -> StudyResult:
    return run_study(cfg, controller, starts=starts, seed=seed, levels=coulomb_levels())


def report(r: StudyResult) -> list[str]:
    """One line per level (starts kept, starts that blew up, largest final |θ_p|, |θ_a| in degrees, unwrapped θ_a,
    over the others: the batch freezes a blown-up case at zero), then the score."""
    assert r.result is not None
    n = r.success.shape[1]
    fell = np.asarray(r.result.blown_up).reshape(-1, n)
    tp = np.abs(np.remainder(np.asarray(r.result.final[0]) + math.pi, 2.0 * math.pi) - math.pi).reshape(-1, n)
    ta = np.abs(np.asarray(r.result.final[1])).reshape(-1, n)
    lines = []
    for k, lv in enumerate(r.levels):
        name = "nominal" if lv.category == "nominal" else f"Coulomb {lv.value:g} N·m"
        up = ~fell[k]
        finals = (
            f"largest final |θ_p| {math.degrees(float(np.max(tp[k][up]))):.2f}°, "
            f"|θ_a| {math.degrees(float(np.max(ta[k][up]))):.2f}°"
            if np.any(up)
            else "no final state"
        )
        lines.append(
            f"{r.controller} {name:18s} kept {int(np.sum(r.success[k]))}/{n}, blew up {int(np.sum(fell[k]))}, {finals}"
        )
    lines.append(f"{r.controller} Coulomb friction score {r.category_scores().get(CATEGORY, 0.0):.3f}")
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m acrobot_hil.control.coulomb", description=__doc__.splitlines()[0])
    ap.add_argument("--config", type=Path, default=REPO / "configs" / "evidence-150.yaml")
    ap.add_argument("--controller", nargs="+", default=None, help="laws to run (default: the config's kind)")
    ap.add_argument("--starts", type=int, default=8)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--base-damping", type=float, default=0.0, help="N·m·s/rad added to the design model's base")
    args = ap.parse_args(argv)
    if args.starts < 1 or args.seed < 0:
        print("error: --starts must be ≥ 1 and --seed ≥ 0", file=sys.stderr)
        return 2
    if not (math.isfinite(args.base_damping) and args.base_damping >= 0.0):
        print(f"error: --base-damping must be a finite number ≥ 0, not {args.base_damping!r}", file=sys.stderr)
        return 2
    kinds = args.controller or []
    bad = [k for k in kinds if k not in CONTROLLER_NAMES]
    if bad:
        print(f"error: unknown controller {bad[0]!r}; valid: {', '.join(CONTROLLER_NAMES)}", file=sys.stderr)
        return 2
    from acrobot_hil.config.loader import ConfigError

    try:
        cfg = load_config(args.config)
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    if args.base_damping:
        cfg = with_base_damping(cfg, args.base_damping)
    for c in (0.1, 0.25, 0.5, 1.0):
        lim = stuck_theta_p_limit(cfg.plant, c)
        print(f"a base stuck under {c:g} N·m rests inside the box only within |θ_p| ≤ {math.degrees(lim):.2f}°")
    for kind in kinds or [cfg.controller.kind]:
        for line in report(coulomb_study(cfg, kind, starts=args.starts, seed=args.seed)):
            print(line, flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
