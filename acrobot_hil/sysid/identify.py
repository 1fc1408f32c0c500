"""Identify a plant from experiment records: fit on the first part of each, validate on the rest."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from acrobot_hil.config.models import PlantParams
from acrobot_hil.sysid.fit import (
    MAX_CONDITION,
    PHYSICAL,
    BaseFit,
    IdentificationError,
    Record,
    fit_base,
    physical_stderr,
    physical_vector,
    plant_from_base,
    regression,
)
from acrobot_hil.sysid.regressor import BASE_PARAMETERS, UNITS
from acrobot_hil.sysid.validate import Replay, equation_error, replay

DEFAULT_WINDOW_S = 0.4  # the modulating window: long enough to average the rate's noise, short against drift
DEFAULT_HOLDOUT = 0.25
PHYSICAL_UNITS = {
    "m_p": "kg",
    "m_a": "kg",
    "l_p": "m",
    "l_a": "m",
    "com_p": "m",
    "com_a": "m",
    "inertia_p": "kg·m²",
    "rotor_inertia": "kg·m²",
    "viscous_p": "N·m·s/rad",
    "viscous_a": "N·m·s/rad",
    "coulomb_p": "N·m",
    "coulomb_a": "N·m",
}


@dataclass(frozen=True)
class Identification:
    fit: BaseFit
    plant: PlantParams
    physical_se: np.ndarray
    equation_error: float
    replay: Replay
    records: int
    samples: int

    def lines(self) -> list[str]:
        out = [
            f"{self.records} record(s), {self.samples} samples; {self.fit.rows} equations; "
            f"condition number {self.fit.condition:.3g} (limit {MAX_CONDITION:.0e})",
            "base parameters (the identifiable set) ± standard error:",
        ]
        for name, v, se in zip(BASE_PARAMETERS, self.fit.pi, self.fit.stderr, strict=True):
            out.append(f"  {name:10s} {v:+.6g} ± {se:.2g} {UNITS[name]}")
        out.append("plant written out (point masses reproducing the base parameters) ± standard error:")
        for name, v, se in zip(PHYSICAL, physical_vector(self.plant), self.physical_se, strict=True):
            out.append(f"  {name:13s} {v:.6g} ± {se:.2g} {PHYSICAL_UNITS[name]}")
        out.append(
            f"held-out validation: torque-equation error {self.equation_error * 100:.3g} %; replay RMS "
            f"θ_p {self.replay.rms[0]:.3g} rad, θ_a {self.replay.rms[1]:.3g} rad"
        )
        return out


def identify(
    records: Sequence[Record],
    base: PlantParams,
    *,
    window_s: float = DEFAULT_WINDOW_S,
    holdout: float = DEFAULT_HOLDOUT,
    replay_horizon: float = 1.0,
) -> Identification:
    """Fit π on the first ``1 − holdout`` of every record and validate on the rest of each."""
    if not records:
        raise IdentificationError("no records")
    if not 0.0 < holdout < 0.9:
        raise IdentificationError(f"holdout must be in (0, 0.9), got {holdout}")
    parts = [r.split(1.0 - holdout) for r in records]
    g, eps = base.g, base.friction.coulomb_smoothing
    fit = fit_base(regression([p[0] for p in parts], window_s=window_s, g=g, coulomb_eps=eps))
    plant = plant_from_base(fit.pi, base)
    held = regression([p[1] for p in parts], window_s=window_s, g=g, coulomb_eps=eps)
    rp = replay(plant, parts[0][1], replay_horizon)
    return Identification(
        fit=fit,
        plant=plant,
        physical_se=physical_stderr(fit, base),
        equation_error=equation_error(fit, held),
        replay=rp,
        records=len(records),
        samples=int(sum(r.t.size for r in records)),
    )


__all__ = ["DEFAULT_HOLDOUT", "DEFAULT_WINDOW_S", "Identification", "identify"]
