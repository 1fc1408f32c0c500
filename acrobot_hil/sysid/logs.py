"""Experiment records from run logs: what `acrobot-hil identify` reads."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from acrobot_hil.analysis.data import AnalysisError, load_run
from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.recorder.reader import LogError
from acrobot_hil.sysid.fit import IdentificationError, Record


@dataclass(frozen=True)
class LoggedRecord:
    record: Record
    config: AcrobotConfig
    torque_source: str  # which torque the record holds: the drive's measured one, or the command


def load_records(paths: Sequence[Path], use_logged_rates: bool = False) -> list[LoggedRecord]:
    """One record per sysid log; IdentificationError (one line) for a log that is not one, or unreadable."""
    out: list[LoggedRecord] = []
    for path in paths:
        try:
            run = load_run(path)
        except (LogError, AnalysisError) as err:
            raise IdentificationError(str(err)) from None
        kind = run.config.controller.kind
        if kind != "sysid":
            raise IdentificationError(
                f"{path}: not a sysid run (controller.kind is {kind!r}); record one with controller.kind: sysid"
            )
        if run.tau_meas is not None and np.all(np.isfinite(run.tau_meas)):
            tau, source = run.tau_meas, "drive torque actual (/drive/status)"
        else:
            tau, source = run.tau_cmd, "commanded torque (/acrobot/command)"
        rec = Record(
            t=np.asarray(run.t, dtype=float),
            theta_p=np.asarray(run.theta_p, dtype=float),
            theta_a=np.asarray(run.theta_a, dtype=float),
            tau_a=np.asarray(tau, dtype=float),
            omega_p=np.asarray(run.omega_p, dtype=float) if use_logged_rates else None,
            omega_a=np.asarray(run.omega_a, dtype=float) if use_logged_rates else None,
        )
        out.append(LoggedRecord(rec, run.config, source))
    return out


__all__ = ["LoggedRecord", "load_records"]
