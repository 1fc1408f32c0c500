"""`acrobot-hil analyze`: section III of the paper applied to one log.

See ``forces`` for how the equivalent CoM forces are formed from the commanded
and measured torque, and ``kapitza`` for the Fourier coefficients, the fast/slow
split, the eq. 47 correction and the assumption checks.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from acrobot_hil.analysis import kapitza
from acrobot_hil.analysis.data import RunData, load_run
from acrobot_hil.analysis.forces import ComForces, com_forces
from acrobot_hil.dynamics import AcrobotModel, com_state

TOP_HARMONICS = 10


@dataclass(frozen=True)
class AnalysisOptions:
    f_sep: float | None = None  # Hz; None = sep_factor × pendulum frequency
    sep_factor: float = 3.0
    window_s: float | None = None  # sliding window; None = 4 periods of f_sep
    min_ratio: float = 10.0
    min_fast_share: float = 0.8
    max_xi_rms: float = 0.1
    plots: bool = True
    allow_truncated: bool = False


@dataclass
class ForcingSummary:
    dominant_hz: float | None
    ratio_to_pendulum: float | None
    fast_power_share: float
    mean_n: float
    rms_n: float
    radial_dominant_hz: float | None
    radial_fast_power_share: float
    radial_mean_n: float
    top_harmonics: list[dict[str, float]]
    psd_freqs: np.ndarray
    psd_t: np.ndarray
    psd_r: np.ndarray

    def to_json(self) -> dict[str, Any]:
        return {
            "dominant_hz": self.dominant_hz,
            "ratio_to_pendulum": self.ratio_to_pendulum,
            "fast_power_share": self.fast_power_share,
            "mean_N": self.mean_n,
            "rms_N": self.rms_n,
            "radial": {
                "dominant_hz": self.radial_dominant_hz,
                "fast_power_share": self.radial_fast_power_share,
                "mean_N": self.radial_mean_n,
            },
            "top_harmonics": self.top_harmonics,
        }


@dataclass
class AnalysisResult:
    data: RunData
    options: AnalysisOptions
    mass: float
    g: float
    r_mean: float
    f0: float
    f_sep: float
    seg_s: float
    forces: ComForces
    forces_meas: ComForces | None
    theta_s: np.ndarray  # unwrapped
    slow: np.ndarray
    fast: np.ndarray
    theta_psd: tuple[np.ndarray, np.ndarray]
    slow_dominant_hz: float | None
    fast_dominant_hz: float | None
    xi_rms: float
    commanded: ForcingSummary
    measured: ForcingSummary | None
    verdict: kapitza.Verdict
    windows: kapitza.Windows
    u_corr_t_whole: float
    u_corr_r_whole: float
    potential: tuple[np.ndarray, np.ndarray, np.ndarray]  # slow angle bins, mean U_corr, count
    model_residual_rms: float
    cmd_vs_meas_rms: float | None

    @property
    def duration(self) -> float:
        return float(self.data.t[-1] - self.data.t[0])

    def u_of(self, theta: np.ndarray) -> np.ndarray:
        """Gravity potential of the CoM pendulum, m_s g r̄_s cos θ (J)."""
        return np.asarray(self.mass * self.g * self.r_mean * np.cos(theta))

    def to_json(self) -> dict[str, Any]:
        d = self.data
        valid = self.verdict.holds
        w = self.windows
        windows: dict[str, Any] = {
            "window_s": w.window_s,
            "hop_s": w.hop_s,
            "count": len(w.t_center),
            "t_center_s": _list(w.t_center),
            "theta_slow_rad": _list(w.theta_slow),
            "dominant_hz": _list(w.dominant_hz),
        }
        effective: dict[str, Any] | None = None
        if valid:
            windows["u_corr_tangential_J"] = _list(w.u_corr_t)
            windows["u_corr_radial_J"] = _list(w.u_corr_r)
            centres, ucorr, count = self.potential
            effective = {
                "u_corr_tangential_whole_run_J": self.u_corr_t_whole,
                "u_corr_radial_whole_run_J": self.u_corr_r_whole,
                "gravity_scale_J": self.mass * self.g * self.r_mean,
                "theta_bins_rad": _list(centres),
                "u_J": _list(self.u_of(centres)),
                "u_corr_J": _list(ucorr),
                "u_eff_J": _list(self.u_of(centres) + ucorr),
                "windows_per_bin": _list(count),
            }
        return {
            "log": str(d.path),
            "truncated": d.info.truncated,
            "duration_s": self.duration,
            "samples": len(d.t),
            "rate_hz": d.fs,
            "resampled": d.resampled,
            "invalid_samples": d.invalid_samples,
            "plant": {"m_s_kg": self.mass, "g_m_s2": self.g, "r_s_mean_m": self.r_mean},
            "pendulum_frequency_hz": self.f0,
            "separation_frequency_hz": self.f_sep,
            "forcing": {
                "commanded": self.commanded.to_json(),
                "measured": None if self.measured is None else self.measured.to_json(),
            },
            "motion": {
                "theta_s_slow_dominant_hz": self.slow_dominant_hz,
                "theta_s_fast_dominant_hz": self.fast_dominant_hz,
                "xi_rms_rad": self.xi_rms,
                "slow_theta_range_rad": [float(np.min(self.slow)), float(np.max(self.slow))],
            },
            "kapitza": {
                "assumptions_hold": valid,
                "verdict": self.verdict.sentence,
                "assumptions": [
                    {"name": a.name, "value": a.value, "threshold": a.threshold, "holds": a.holds}
                    for a in self.verdict.assumptions
                ],
            },
            "effective_potential": effective,
            "effective_potential_withheld": None
            if valid
            else "the averaging assumptions of section III do not hold, so eq. 47 says nothing about this run",
            "windows": windows,
            "model_residual_rms_N": self.model_residual_rms,
            "commanded_vs_measured_rms_N": self.cmd_vs_meas_rms,
        }


def _list(a: np.ndarray) -> list[float | None]:
    return [float(x) if math.isfinite(x) else None for x in np.asarray(a, dtype=float).tolist()]


def _summary(forces: ComForces, fs: float, seg_s: float, f0: float, f_sep: float) -> ForcingSummary:
    freqs, psd_t = kapitza.welch(forces.f_t, fs, seg_s)
    _, psd_r = kapitza.welch(forces.f_r, fs, seg_s)
    dom = kapitza.dominant_frequency(freqs, psd_t)
    rdom = kapitza.dominant_frequency(freqs, psd_r)
    fk, a, b = kapitza.fourier_coefficients(forces.f_t - np.mean(forces.f_t), fs)
    mag = a * a + b * b
    top = np.argsort(mag)[::-1][:TOP_HARMONICS]
    harmonics = [{"k": int(i + 1), "f_hz": float(fk[i]), "a_k_N": float(a[i]), "b_k_N": float(b[i])} for i in top]
    return ForcingSummary(
        dominant_hz=dom,
        ratio_to_pendulum=None if dom is None else dom / f0,
        fast_power_share=kapitza.power_share_above(freqs, psd_t, f_sep),
        mean_n=float(np.mean(forces.f_t)),
        rms_n=float(np.sqrt(np.mean((forces.f_t - np.mean(forces.f_t)) ** 2))),
        radial_dominant_hz=rdom,
        radial_fast_power_share=kapitza.power_share_above(freqs, psd_r, f_sep),
        radial_mean_n=float(np.mean(forces.f_r)),
        top_harmonics=harmonics,
        psd_freqs=freqs,
        psd_t=psd_t,
        psd_r=psd_r,
    )


def analyze_data(d: RunData, opts: AnalysisOptions) -> AnalysisResult:
    model = AcrobotModel.from_params(d.config.plant)
    mass, g = model.total_mass, model.g
    forces = com_forces(model, d.theta_p, d.theta_a, d.omega_p, d.omega_a, d.tau_cmd, d.fx, d.fy)
    forces_meas = None
    if d.tau_meas is not None:
        forces_meas = com_forces(model, d.theta_p, d.theta_a, d.omega_p, d.omega_a, d.tau_meas, d.fx, d.fy)
    r_mean = float(np.mean(forces.r_s))
    f0 = kapitza.pendulum_frequency(g, r_mean)
    f_sep = opts.f_sep if opts.f_sep is not None else opts.sep_factor * f0
    duration = float(d.t[-1] - d.t[0])
    seg_s = min(duration, max(16.0, 8.0 / f0))
    theta = np.unwrap(forces.theta_s)
    slow, fast = kapitza.split_fast_slow(theta, d.fs, f_sep)
    th_freqs, th_psd = kapitza.welch(theta, d.fs, seg_s)
    slow_dom = kapitza.dominant_frequency(th_freqs, th_psd, hi=f_sep)
    fast_dom = kapitza.dominant_frequency(th_freqs, th_psd, lo=f_sep)
    xi_rms = float(np.sqrt(np.mean(fast**2)))
    commanded = _summary(forces, d.fs, seg_s, f0, f_sep)
    measured = None if forces_meas is None else _summary(forces_meas, d.fs, seg_s, f0, f_sep)
    verdict = kapitza.assess(
        commanded.dominant_hz,
        f0,
        commanded.fast_power_share,
        xi_rms,
        duration,
        opts.min_ratio,
        opts.min_fast_share,
        opts.max_xi_rms,
    )
    window_s = opts.window_s if opts.window_s is not None else min(duration, 4.0 / f_sep)
    windows = kapitza.sliding_windows(
        forces.f_t, forces.f_r, slow, forces.r_s, d.fs, mass, f_sep, window_s, window_s / 2.0
    )
    fk, a, b = kapitza.fourier_coefficients(forces.f_t - np.mean(forces.f_t), d.fs)
    u_t = kapitza.correction_from_coefficients(fk, a, b, mass, f_sep)
    fk, a, b = kapitza.fourier_coefficients(forces.f_r - np.mean(forces.f_r), d.fs)
    u_r = kapitza.correction_from_coefficients(fk, a, b, mass, f_sep)
    potential = kapitza.binned_potential(windows.theta_slow, windows.u_corr_t)
    # Does the recorded model, driven by the logged torque, explain the logged motion?
    com = com_state(model, d.theta_p, d.theta_a, d.omega_p, d.omega_a, xp=np)
    vx, vy = com.vx, com.vy
    dt = 1.0 / d.fs
    res = mass * np.hypot(np.gradient(vx, dt) - forces.ax, np.gradient(vy, dt) - forces.ay)
    cmd_vs_meas = None
    if forces_meas is not None:
        cmd_vs_meas = float(np.sqrt(np.mean((forces_meas.f_t - forces.f_t) ** 2)))
    return AnalysisResult(
        data=d,
        options=opts,
        mass=mass,
        g=g,
        r_mean=r_mean,
        f0=f0,
        f_sep=f_sep,
        seg_s=seg_s,
        forces=forces,
        forces_meas=forces_meas,
        theta_s=theta,
        slow=slow,
        fast=fast,
        theta_psd=(th_freqs, th_psd),
        slow_dominant_hz=slow_dom,
        fast_dominant_hz=fast_dom,
        xi_rms=xi_rms,
        commanded=commanded,
        measured=measured,
        verdict=verdict,
        windows=windows,
        u_corr_t_whole=u_t,
        u_corr_r_whole=u_r,
        potential=potential,
        model_residual_rms=float(np.sqrt(np.mean(res[2:-2] ** 2))),
        cmd_vs_meas_rms=cmd_vs_meas,
    )


def analyze_log(path: Path, out_dir: Path | None, opts: AnalysisOptions | None = None) -> dict[str, Any]:
    """Analyse one log; write plots, report.md and summary.json to ``out_dir``; return the summary."""
    opts = opts or AnalysisOptions()
    result = analyze_data(load_run(path, opts.allow_truncated), opts)
    summary = result.to_json()
    if out_dir is not None:
        from acrobot_hil.analysis.report import write_outputs

        summary = write_outputs(result, summary, out_dir)
    return summary


def dumps(summary: dict[str, Any]) -> str:
    return json.dumps(summary, indent=2, allow_nan=False)
