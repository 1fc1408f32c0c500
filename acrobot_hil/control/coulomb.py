"""Coulomb friction at the unactuated base (issue 12 section 4): the physics of a stuck base, and a rerun.

    .venv/bin/python -m acrobot_hil.control.coulomb [--config F] [--controller K ...] [--starts 8] [--seed 0]
                                                    [--base-damping D] [--dither A F] [--waveform square|sine]
                                                    [--fade-deg FULL ZERO] [--fade-time T] [--hold]
                                                    [--also CATEGORY ...]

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
``--dither A F`` sets ``controller.dither`` (``control.dither``): amplitude A (N·m) at F (Hz) added to the
law's torque, faded by the state envelope between ``--fade-deg FULL ZERO`` (degrees, on the command line only;
the config's fields are in rad) with decay ``--fade-time`` (s); without ``--fade-deg`` the config's fade.
``--hold`` adds the stuck-base elbow hold (``DitherSettings.hold``).
``--also`` adds other categories of the same study (``viscous friction``, ``velocity noise``, ...) to the same
batch, so what a dither buys on Coulomb friction is seen beside what it costs there.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from acrobot_hil.closedloop.success import CONVERGE_ANGLE
from acrobot_hil.config import AcrobotConfig, load_config
from acrobot_hil.config.dither import DitherSettings
from acrobot_hil.config.models import PlantParams
from acrobot_hil.controller_names import CONTROLLER_NAMES
from acrobot_hil.dynamics import AcrobotModel
from acrobot_hil.robustness.study import Level, StudyResult, default_levels, run_study

REPO = Path(__file__).resolve().parents[2]
CATEGORY = "Coulomb friction"


def coulomb_levels(torque_limit: float = 150.0, also: tuple[str, ...] = ()) -> list[Level]:
    """The nominal row and the study's Coulomb levels, exactly as ``acrobot-hil robust`` runs them, then the
    levels of the ``also`` categories."""
    want = ("nominal", CATEGORY, *also)
    return [lv for lv in default_levels(torque_limit) if lv.category in want]


def study_categories(torque_limit: float = 150.0) -> tuple[str, ...]:
    """Every category of ``robustness.study.default_levels`` but the nominal row, in its order."""
    return tuple(dict.fromkeys(lv.category for lv in default_levels(torque_limit) if lv.category != "nominal"))


def with_dither_settings(
    cfg: AcrobotConfig,
    amplitude: float,
    frequency: float,
    *,
    waveform: str | None = None,
    fade: tuple[float, float] | None = None,
    fade_time: float | None = None,
    hold: bool | None = None,
) -> AcrobotConfig:
    """``cfg`` with ``controller.dither`` set (validated as a config is: a bad value is a ValueError).
    ``fade``: (full, zero) in rad; None keeps the config's."""
    upd: dict[str, object] = {"amplitude": amplitude, "frequency": frequency}
    if waveform is not None:
        upd["waveform"] = waveform
    if fade is not None:
        upd["fade_full"], upd["fade_zero"] = fade
    if fade_time is not None:
        upd["fade_time"] = fade_time
    if hold is not None:
        upd["hold"] = hold
    d = DitherSettings.model_validate({**cfg.controller.dither.model_dump(), **upd})
    return cfg.model_copy(update={"controller": cfg.controller.model_copy(update={"dither": d})})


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


def dither_slip(cfg: AcrobotConfig) -> tuple[float, float]:
    """Velocity amplitudes (rad/s) of the base and the elbow that ``controller.dither`` alone drives on the
    plant's upright mass matrix, friction and gravity left out: a square wave of amplitude a at f gives a
    triangle of amplitude |M⁻¹_ja|·a/(4f), a sine |M⁻¹_ja|·a/(2πf)."""
    from acrobot_hil.dynamics import mass_matrix

    d = cfg.controller.dither
    mm = mass_matrix(AcrobotModel.from_params(cfg.plant), 0.0)
    det = mm.m_pp * mm.m_aa - mm.m_pa * mm.m_pa
    per_torque = (
        d.amplitude / (4.0 * d.frequency) if d.waveform == "square" else d.amplitude / (2 * math.pi * d.frequency)
    )
    return abs(mm.m_pa / det) * per_torque, abs(mm.m_pp / det) * per_torque


def lqr_damping_limit(cfg: AcrobotConfig, hi: float = 1e3) -> float:
    """The largest viscous base damping D (N·m·s/rad) up to which ``lqr``'s gain keeps the upright
    linearisation of ``cfg.plant`` (with D added at the base) stable: where its last eigenvalue crosses
    into the right half plane. A stuck base of the tanh model is D ≈ c/ε at rest (c/coulomb_smoothing)."""
    from dataclasses import replace

    from acrobot_hil.control.linearise import upright_linearisation
    from acrobot_hil.control.lqr import LqrController

    k = LqrController(cfg).K
    m = AcrobotModel.from_params(cfg.plant)

    def stable(d: float) -> bool:
        a, b = upright_linearisation(replace(m, viscous_p=m.viscous_p + d))
        return bool(np.max(np.linalg.eigvals(a - b @ k).real) < 0.0)

    if not stable(0.0):
        return 0.0
    lo, up = 0.0, hi
    if stable(up):
        return up
    # Stable at 0 and not at ``hi``: bisect for the first crossing (the scan in docs/controllers.md has one).
    for _ in range(50):
        mid = 0.5 * (lo + up)
        lo, up = (mid, up) if stable(mid) else (lo, mid)
    return lo


def with_base_damping(cfg: AcrobotConfig, damping: float) -> AcrobotConfig:
    """``cfg`` whose controller is designed on its model plus a viscous base damping (N·m·s/rad)."""
    model = cfg.controller_model
    fr = model.friction.model_copy(update={"viscous_p": model.friction.viscous_p + damping})
    ctl = cfg.controller.model_copy(update={"model": model.model_copy(update={"friction": fr})})
    return cfg.model_copy(update={"controller": ctl})


def coulomb_study(
    cfg: AcrobotConfig, controller: str, *, starts: int = 8, seed: int = 0, also: tuple[str, ...] = ()
) -> StudyResult:
    return run_study(cfg, controller, starts=starts, seed=seed, levels=coulomb_levels(also=also))


def level_name(lv: Level) -> str:
    if lv.category == "nominal":
        return "nominal"
    if lv.category == CATEGORY:
        return f"Coulomb {lv.value:g} N·m"
    return lv.note or f"{lv.category} {lv.value:g} {lv.unit}"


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
        name = level_name(lv)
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
    scores = r.category_scores()
    lines.append(f"{r.controller} Coulomb friction score {scores.get(CATEGORY, 0.0):.3f}")
    lines += [f"{r.controller} {k} score {v:.3f}" for k, v in scores.items() if k not in ("nominal", CATEGORY)]
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m acrobot_hil.control.coulomb", description=__doc__.splitlines()[0])
    ap.add_argument("--config", type=Path, default=REPO / "configs" / "evidence-150.yaml")
    ap.add_argument("--controller", nargs="+", default=None, help="laws to run (default: the config's kind)")
    ap.add_argument("--starts", type=int, default=8)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--base-damping", type=float, default=0.0, help="N·m·s/rad added to the design model's base")
    ap.add_argument("--dither", type=float, nargs=2, metavar=("A", "F"), help="dither amplitude (N·m), frequency (Hz)")
    ap.add_argument("--waveform", choices=("square", "sine"), default=None, help="the dither's waveform")
    ap.add_argument("--fade-deg", type=float, nargs=2, metavar=("FULL", "ZERO"), help="the dither's fade band (°)")
    ap.add_argument("--fade-time", type=float, default=None, help="the dither envelope's decay time (s)")
    ap.add_argument("--hold", action="store_true", help="with --dither: the stuck-base elbow hold too")
    ap.add_argument("--also", nargs="+", default=[], metavar="CATEGORY", help="other study categories to run too")
    args = ap.parse_args(argv)
    if args.starts < 1 or args.seed < 0:
        print("error: --starts must be ≥ 1 and --seed ≥ 0", file=sys.stderr)
        return 2
    if not (math.isfinite(args.base_damping) and args.base_damping >= 0.0):
        print(f"error: --base-damping must be a finite number ≥ 0, not {args.base_damping!r}", file=sys.stderr)
        return 2
    valid = study_categories()
    bad_cat = [c for c in args.also if c not in valid]
    if bad_cat:
        print(f"error: unknown category {bad_cat[0]!r}; valid: {', '.join(valid)}", file=sys.stderr)
        return 2
    if args.dither is None and (args.waveform or args.fade_deg or args.fade_time is not None or args.hold):
        print("error: --waveform, --fade-deg, --fade-time and --hold need --dither A F", file=sys.stderr)
        return 2
    kinds = args.controller or []
    bad = [k for k in kinds if k not in CONTROLLER_NAMES]
    if bad:
        print(f"error: unknown controller {bad[0]!r}; valid: {', '.join(CONTROLLER_NAMES)}", file=sys.stderr)
        return 2
    from pydantic import ValidationError

    from acrobot_hil.config.loader import ConfigError, format_validation_error

    try:
        cfg = load_config(args.config)
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    if args.base_damping:
        cfg = with_base_damping(cfg, args.base_damping)
    if args.dither is not None:
        fade = None if args.fade_deg is None else (math.radians(args.fade_deg[0]), math.radians(args.fade_deg[1]))
        try:
            cfg = with_dither_settings(
                cfg,
                *args.dither,
                waveform=args.waveform,
                fade=fade,
                fade_time=args.fade_time,
                hold=True if args.hold else None,
            )
        except ValidationError as err:
            print(f"error: {format_validation_error('--dither', err).splitlines()[0]}", file=sys.stderr)
            return 2
    d = cfg.controller.dither
    if d.enabled and 2.0 * d.frequency > cfg.sim.control_rate:
        print(
            f"error: --dither: {d.frequency:g} Hz is above half the control rate ({cfg.sim.control_rate:g} Hz)",
            file=sys.stderr,
        )
        return 2
    if d.enabled:
        fade_txt = (
            f"faded from {math.degrees(d.fade_full):g}° to {math.degrees(d.fade_zero):g}° (decay {d.fade_time:g} s)"
            if d.fade_full
            else "no fade"
        )
        hold_txt = (
            f"; stuck-base hold below |θ_p| {math.degrees(d.hold_angle):g}° and |θ̇_p| {d.hold_rate_enter:g} rad/s"
            if d.hold
            else ""
        )
        print(f"dither: {d.waveform} {d.amplitude:g} N·m at {d.frequency:g} Hz, {fade_txt}{hold_txt}")
        v_p, v_a = dither_slip(cfg)
        slopes = ", ".join(f"{c / v_p:.2f}" for c in (0.1, 0.25, 0.5, 1.0))
        print(
            f"dither alone: base slip amplitude {v_p:.3f} rad/s, elbow {v_a:.3f} rad/s; the mean Coulomb friction"
            f" of a triangle slip is c·v/v_d, slope {slopes} N·m·s/rad at 0.1, 0.25, 0.5, 1 N·m"
        )
    for c in (0.1, 0.25, 0.5, 1.0):
        lim = stuck_theta_p_limit(cfg.plant, c)
        print(f"a base stuck under {c:g} N·m rests inside the box only within |θ_p| ≤ {math.degrees(lim):.2f}°")
    eps = cfg.plant.friction.coulomb_smoothing
    print(
        f"lqr's upright closed loop is stable for a viscous base damping up to {lqr_damping_limit(cfg):.2f} N·m·s/rad;"
        f" a base stuck in the tanh model is {0.1 / eps:g} to {1.0 / eps:g} N·m·s/rad (c/ε)"
    )
    for kind in kinds or [cfg.controller.kind]:
        try:
            r = coulomb_study(cfg, kind, starts=args.starts, seed=args.seed, also=tuple(args.also))
        except ValueError as err:  # a law or dither the config cannot build (a frequency above half the rate)
            print(f"error: {one_line(err)}", file=sys.stderr)
            return 2
        for line in report(r):
            print(line, flush=True)
    return 0


def one_line(err: Exception) -> str:
    """A pydantic or other error's message on one line."""
    return " ".join(str(err).split())


if __name__ == "__main__":
    raise SystemExit(main())
