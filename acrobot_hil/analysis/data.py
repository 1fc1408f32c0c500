"""Load what the analysis needs from a log onto one uniform time grid."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.recorder import topics
from acrobot_hil.recorder.columns import Columns, read_columns
from acrobot_hil.recorder.reader import LogError, LogInfo

WANTED = {
    topics.STATE: ["theta_p", "theta_a", "omega_p", "omega_a"],
    topics.COMMAND: ["tau_a"],
    topics.DISTURBANCE: ["fx", "fy"],
    topics.DRIVE_STATUS: ["torque_actual"],
}
MAX_INVALID_SHARE = 0.05


class AnalysisError(Exception):
    """The log is readable but cannot be analysed; ``str()`` is one line."""


@dataclass
class RunData:
    path: Path
    info: LogInfo
    config: AcrobotConfig
    t: np.ndarray  # s, uniform grid
    fs: float  # Hz
    theta_p: np.ndarray
    theta_a: np.ndarray
    omega_p: np.ndarray
    omega_a: np.ndarray
    tau_cmd: np.ndarray  # N·m, zero-order hold of /acrobot/command tau_a
    tau_meas: np.ndarray | None  # N·m, /drive/status torque_actual, if logged
    fx: np.ndarray
    fy: np.ndarray
    resampled: bool
    invalid_samples: int


def _hold(src_t: np.ndarray, src_v: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Zero-order hold of (src_t, src_v) at times t (a command holds until the next one)."""
    ok = np.isfinite(src_v)
    src_t, src_v = src_t[ok], src_v[ok]
    if len(src_t) == 0:
        return np.full(len(t), np.nan)
    i = np.searchsorted(src_t, t, side="right") - 1
    return src_v[np.clip(i, 0, len(src_v) - 1)]


def _fill(x: np.ndarray) -> int:
    """Interpolate NaNs in place; returns how many there were."""
    bad = ~np.isfinite(x)
    nbad = int(bad.sum())
    if nbad and nbad < len(x):
        idx = np.arange(len(x))
        x[bad] = np.interp(idx[bad], idx[~bad], x[~bad])
    return nbad


def load_run(path: Path, allow_truncated: bool = False) -> RunData:
    """Read state, command, disturbance and measured torque; LogError/AnalysisError (one line) on failure."""
    cols, info = read_columns(path, WANTED)
    if info.truncated and not allow_truncated:
        raise LogError(
            f"{path}: {info.describe_truncation()} (use `acrobot-hil log recover` to analyse the readable part)"
        )
    for need in (topics.STATE, topics.COMMAND):
        if need not in cols or len(cols[need]) == 0:
            present = ", ".join(sorted(info.topics)) or "none"
            raise AnalysisError(f"{path}: required topic {need} is missing (topics present: {present})")
    cfg = info.config()
    state: Columns = cols[topics.STATE]
    if len(state) < 64:
        raise AnalysisError(f"{path}: only {len(state)} state samples; at least 64 are needed")
    for name in WANTED[topics.STATE]:
        if np.all(np.isnan(state[name])):
            raise AnalysisError(f"{path}: topic {topics.STATE} has no values for field {name!r} (renamed field?)")
    if np.all(np.isnan(cols[topics.COMMAND]["tau_a"])):
        raise AnalysisError(f"{path}: topic {topics.COMMAND} has no values for field 'tau_a' (renamed field?)")
    ts = state.t
    dt = np.diff(ts)
    if np.any(dt <= 0):
        keep = np.concatenate([[True], dt > 0])  # duplicate stamps: keep the first
        ts = ts[keep]
        state = Columns(state.topic, ts, state.log_time[keep], {k: v[keep] for k, v in state.fields.items()})
        dt = np.diff(ts)
    step = float(np.median(dt))
    fs = 1.0 / step
    uniform = bool(np.max(np.abs(dt - step)) <= 0.25 * step)
    if uniform:
        t = ts
        series = {k: state[k].copy() for k in WANTED[topics.STATE]}
    else:
        t = ts[0] + step * np.arange(int(np.floor((ts[-1] - ts[0]) / step)) + 1)
        series = {k: np.interp(t, ts, state[k]) for k in WANTED[topics.STATE]}
    invalid = sum(_fill(v) for v in series.values())
    if invalid > MAX_INVALID_SHARE * 4 * len(t):
        raise AnalysisError(f"{path}: {invalid} of {4 * len(t)} state values are null/non-finite")
    cmd = cols[topics.COMMAND]
    tau = _hold(cmd.t, cmd["tau_a"], t)
    invalid += _fill(tau)
    tau_meas = None
    drive = cols.get(topics.DRIVE_STATUS)
    if drive is not None and len(drive) and np.any(np.isfinite(drive["torque_actual"])):
        tau_meas = _hold(drive.t, drive["torque_actual"], t)
        _fill(tau_meas)
    dist = cols.get(topics.DISTURBANCE)
    if dist is not None and len(dist):
        fx, fy = _hold(dist.t, dist["fx"], t), _hold(dist.t, dist["fy"], t)
        np.nan_to_num(fx, copy=False)
        np.nan_to_num(fy, copy=False)
    else:
        fx = fy = np.zeros(len(t))
    return RunData(
        path=path,
        info=info,
        config=cfg,
        t=t,
        fs=fs,
        theta_p=series["theta_p"],
        theta_a=series["theta_a"],
        omega_p=series["omega_p"],
        omega_a=series["omega_a"],
        tau_cmd=tau,
        tau_meas=tau_meas,
        fx=fx,
        fy=fy,
        resampled=not uniform,
        invalid_samples=invalid,
    )
