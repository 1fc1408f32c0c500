"""Rerun the paper's two examples (section IV, Figs 3 and 4) and plot them.

Fig. 3: θ_p = 10°, θ_a = −35°, at rest.
Fig. 4: upright, a 5 N force at the distal tip for 3 s. The paper does not give the
force's direction; we push horizontally (+x), the direction that tips the Acrobot over.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from acrobot_hil.config.models import AcrobotConfig, InitialState, TipForce
from acrobot_hil.control import make_controller
from acrobot_hil.dynamics import AcrobotModel, com_state
from acrobot_hil.sim.offline import SimResult
from acrobot_hil.sim.run import run_logged_sim

FIG4_FORCE = TipForce(t_start=0.0, t_end=3.0, fx=5.0, fy=0.0)


@dataclass(frozen=True)
class Case:
    name: str
    title: str
    initial: InitialState
    disturbances: tuple[TipForce, ...]


CASES = (
    Case("fig3", "Fig. 3: θp=10°, θa=−35°, at rest", InitialState(theta_p_deg=10.0, theta_a_deg=-35.0), ()),
    Case("fig4", "Fig. 4: upright, 5 N at the tip for 3 s", InitialState(), (FIG4_FORCE,)),
)


@dataclass(frozen=True)
class CaseResult:
    case: str
    controller: str
    result: SimResult
    log: Path
    plot: Path


def case_config(base: AcrobotConfig, case: Case, controller: str) -> AcrobotConfig:
    sim = base.sim.model_copy(update={"initial": case.initial, "disturbances": case.disturbances})
    ctl = base.controller.model_copy(update={"kind": controller})
    return base.model_copy(update={"sim": sim, "controller": ctl})


def plot_case(cfg: AcrobotConfig, result: SimResult, title: str, path: Path) -> None:
    a = result.arrays()
    model = AcrobotModel.from_params(cfg.plant)
    theta_s = com_state(model, a["theta_p"], a["theta_a"], a["omega_p"], a["omega_a"], xp=np).theta_s
    fig, (ax1, ax2) = plt.subplots(2, 1, sharex=True, figsize=(8, 6), constrained_layout=True)
    ax1.plot(a["t"], np.degrees(a["theta_p"]), label="θ_p")
    ax1.plot(a["t"], np.degrees(a["theta_a"]), label="θ_a")
    ax1.plot(a["t"], np.degrees(theta_s), label="θ_s (CoM)", linestyle="--")
    ax1.set_ylabel("angle (deg)")
    ax1.legend(loc="upper right")
    ax1.grid(True, alpha=0.3)
    ax2.plot(a["t"], a["tau_a"], color="tab:red", label="τ_a")
    ax2.set_ylabel("torque (N·m)")
    ax2.set_xlabel("time (s)")
    ax2.grid(True, alpha=0.3)
    for d in cfg.sim.disturbances:
        for ax in (ax1, ax2):
            ax.axvspan(d.t_start, min(d.t_end, cfg.sim.duration), color="grey", alpha=0.2)
    verdict = "converged" if result.converged else ("diverged" if result.diverged else "not converged")
    fig.suptitle(f"{title} — {cfg.controller.kind}: {verdict}, peak |τ_a| {result.peak_torque:.0f} N·m")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def reproduce(base: AcrobotConfig, controllers: tuple[str, ...], out_dir: Path) -> list[CaseResult]:
    rows = []
    for case in CASES:
        for kind in controllers:
            cfg = case_config(base, case, kind)
            log = out_dir / f"{case.name}-{kind}.mcap"
            result, _ = run_logged_sim(cfg, make_controller(kind, cfg), log)
            plot = out_dir / f"{case.name}-{kind}.png"
            plot_case(cfg, result, case.title, plot)
            rows.append(CaseResult(case.name, kind, result, log, plot))
    return rows


def markdown_table(rows: list[CaseResult]) -> str:
    lines = [
        "| case | controller | converged | settling time (s) | peak abs(τ_a) (N·m) | final θ_p, θ_a (deg) |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        res = r.result
        settle = f"{res.settling_time:.2f}" if res.settling_time is not None else "—"
        verdict = "yes" if res.converged else ("diverged" if res.diverged else "no")
        f = res.final
        lines.append(
            f"| {r.case} | {r.controller} | {verdict} | {settle} | {res.peak_torque:.1f} | "
            f"{math.degrees(f.theta_p):.1f}, {math.degrees(f.theta_a):.1f} |"
        )
    return "\n".join(lines)
