"""`acrobot-hil margins`: how accurately a rig must be identified for a fixed law to balance it."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from acrobot_hil.cli.common import announce, resolve_config
from acrobot_hil.cli.controllers import CONTROLLER_NAMES, check_controllers

if TYPE_CHECKING:
    from acrobot_hil.control.margins import Margins


def _c(z: complex) -> str:
    return f"{z.real:+.4f}" if abs(z.imag) < 1e-12 else f"{z.real:+.4f}{z.imag:+.4f}j"


def _text(m: Margins) -> str:
    lines = [
        "linearised at the upright, x = (θ_p, θ_a, θ̇_p, θ̇_a), input τ_a (Coulomb friction left out)",
        f"open-loop poles (1/s):        {', '.join(_c(p) for p in m.poles)}",
        f"zeros of τ_a → θ_a (1/s):     {', '.join(_c(z) for z in m.zeros) or '-'}",
        f"unstable poles:               {', '.join(_c(p) for p in m.unstable_poles) or '-'}",
        f"right-half-plane zeros:       {', '.join(_c(z) for z in m.rhp_zeros) or '-'}",
        "PBH σ_min([A−λI, B]) at each unstable pole: " + (", ".join(f"{v:.3g}" for v in m.pbh_unstable) or "-"),
        f"distance to uncontrollability: {m.distance_to_uncontrollability:.3g}",
        f"controller: {m.controller}",
    ]
    if m.not_applicable is not None:
        lines.append(f"stable ranges: n/a ({m.not_applicable})")
        return "\n".join(lines)
    lines.append("stable range of the true plant's parameter, as a factor on the controller's model (scan 0.5–1.5):")
    for name, rng in m.stable_range.items():
        if rng is None:
            lines.append(f"  {name:4s} not stable even at the nominal model")
        else:
            lo, hi = rng
            lines.append(f"  {name:4s} {lo:.4f} … {hi:.4f}   ({(lo - 1) * 100:+.1f} % / {(hi - 1) * 100:+.1f} %)")
    lines.append(
        f"configured `plant` under this controller, linearised: {'stable' if m.true_plant_stable else 'UNSTABLE'}"
    )
    return "\n".join(lines)


def margins(
    config: Annotated[
        Path | None, typer.Option(help="Config file (default configs/paper.yaml, else the packaged copy).")
    ] = None,
    controller: Annotated[
        str | None, typer.Option(help=f"Controller kind (default: the config's): {', '.join(CONTROLLER_NAMES)}.")
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON instead of text.")] = False,
) -> None:
    """Poles, zeros and controllability at the upright, and the parameter ranges a fixed law tolerates."""
    if controller is not None:
        check_controllers([controller])
    cfg, source = resolve_config(config)
    announce(source)
    from acrobot_hil.control.margins import compute_margins

    result = compute_margins(cfg, controller)
    typer.echo(json.dumps(result.as_json(), indent=2) if as_json else _text(result))
