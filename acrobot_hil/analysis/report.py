"""Markdown report and JSON summary of an analysis."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from acrobot_hil.analysis.analyze import AnalysisResult


def _f(x: float | None, unit: str = "", digits: int = 4) -> str:
    if x is None:
        return "n/a"
    return f"{x:.{digits}g}{(' ' + unit) if unit else ''}"


def markdown(r: AnalysisResult, plots: list[str]) -> str:
    c = r.commanded
    lines = [
        f"# Kapitza analysis of `{r.data.path.name}`",
        "",
        f"**{r.verdict.sentence}**",
        "",
        "## Run",
        "",
        f"- duration {_f(r.duration, 's')}, {len(r.data.t)} samples at {_f(r.data.fs, 'Hz')}"
        + (" (resampled onto a uniform grid)" if r.data.resampled else ""),
        f"- CoM mass m_s = {_f(r.mass, 'kg')}, mean CoM radius r̄_s = {_f(r.r_mean, 'm')}",
        f"- pendulum frequency f₀ = √(g/r̄_s)/2π = {_f(r.f0, 'Hz')}; separation frequency f_sep = {_f(r.f_sep, 'Hz')}",
        "",
        "## Forcing (equivalent CoM forces from the commanded torque)",
        "",
        f"- dominant tangential forcing frequency: {_f(c.dominant_hz, 'Hz')} (ratio to f₀: {_f(c.ratio_to_pendulum)})",
        f"- share of tangential forcing power above f_sep: {_f(c.fast_power_share)}",
        f"- tangential force mean {_f(c.mean_n, 'N')}, RMS about the mean {_f(c.rms_n, 'N')}",
        f"- radial force: dominant {_f(c.radial_dominant_hz, 'Hz')}, mean {_f(c.radial_mean_n, 'N')}, "
        f"fast share {_f(c.radial_fast_power_share)}",
    ]
    if r.measured is not None:
        m = r.measured
        lines += [
            f"- from the measured torque: dominant {_f(m.dominant_hz, 'Hz')}, fast share {_f(m.fast_power_share)}; "
            f"RMS difference of F_t commanded vs measured {_f(r.cmd_vs_meas_rms, 'N')}",
        ]
    else:
        lines += ["- measured torque: not in this log (/drive/status absent)"]
    lines += [
        f"- model residual (recorded plant model driven by the logged torque vs logged motion): "
        f"{_f(r.model_residual_rms, 'N')} RMS",
        "",
        "## Motion (eq. 33: θ_s = X + ξ)",
        "",
        f"- dominant slow frequency of θ_s: {_f(r.slow_dominant_hz, 'Hz')}; "
        f"dominant fast frequency: {_f(r.fast_dominant_hz, 'Hz')}",
        f"- RMS of the fast part ξ: {_f(r.xi_rms, 'rad')}",
        "",
        "## Averaging assumptions of section III",
        "",
        "| assumption | value | needed | holds |",
        "|---|---|---|---|",
    ]
    for a in r.verdict.assumptions:
        lines.append(f"| {a.name} | {_f(a.value)} | {a.threshold} | {'yes' if a.holds else '**no**'} |")
    lines += [""]
    for a in r.verdict.assumptions:
        lines.append(f"- *{a.name}*: {a.explanation}.")
    lines += ["", "## Effective potential (eq. 47)", ""]
    if r.verdict.holds:
        lines += [
            f"- whole-run correction from the fast tangential force: {_f(r.u_corr_t_whole, 'J')}; "
            f"radial: {_f(r.u_corr_r_whole, 'J')}",
            f"- for scale: gravity's potential m_s g r̄_s = {_f(r.mass * r.g * r.r_mean, 'J')} "
            f"(correction/gravity = {_f(r.u_corr_t_whole / (r.mass * r.g * r.r_mean))}); a Kapitza-type "
            "stabilisation needs the correction's curvature in θ to exceed that of gravity",
            f"- {len(r.windows.t_center)} sliding windows of {_f(r.windows.window_s, 's')}; "
            "U_eff against the slow CoM angle is in `u_eff.png` and `summary.json`.",
            "- This is a first-order averaging estimate, not a stability proof: it holds only as far as the "
            "assumptions above do.",
        ]
    else:
        lines += [
            "Not reported. The forcing in this run is not a fast periodic forcing separated from the "
            "pendulum's own dynamics, so the averaging of eqs 36–47 does not apply and any U_eff number "
            "would look like a proof without being one. `u_eff.png` is drawn for inspection only and is "
            "marked as not meaningful.",
        ]
    lines += [
        "",
        "## Method",
        "",
        "The equivalent forces are the polar components of the force the base exerts on the whole Acrobot, "
        "treated as its CoM: F = m_s a_CoM − m_s g − F_tip, with a_CoM from the recorded plant model for "
        "the logged state and torque. r_s·F_t is the torque about the base that the internal motion driven "
        "by τ_a exerts on the CoM pendulum (the paper's 'torque about the base … divided by r_s'). "
        "Fourier coefficients use numpy.fft (a_k = 2/N·Re X_k, b_k = −2/N·Im X_k); spectra use "
        "scipy.signal.welch/spectrogram; the slow part is a zero-phase 4th-order Butterworth low-pass at "
        "f_sep (scipy.signal.sosfiltfilt). Eq. 47's correction is 1/(4 m_s) Σ (a_k² + b_k²)/(2π f_k)² "
        "over the bins above f_sep.",
        "",
        "## Files",
        "",
    ]
    lines += [f"- `{p}`" for p in plots] + ["- `summary.json`", ""]
    return "\n".join(lines)


def write_outputs(r: AnalysisResult, summary: dict[str, Any], out_dir: Path) -> dict[str, Any]:
    out_dir.mkdir(parents=True, exist_ok=True)
    plots: list[str] = []
    if r.options.plots:
        from acrobot_hil.analysis.plots import write_plots

        plots = write_plots(r, out_dir)
    summary = dict(summary)
    summary["outputs"] = {"dir": str(out_dir), "plots": plots, "report": "report.md", "summary": "summary.json"}
    (out_dir / "report.md").write_text(markdown(r, plots), encoding="utf-8")
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2, allow_nan=False), encoding="utf-8")
    return summary
