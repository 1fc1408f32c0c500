"""PNG plots of an analysis (matplotlib, Agg backend: no display needed)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from scipy import signal

if TYPE_CHECKING:
    from acrobot_hil.analysis.analyze import AnalysisResult

MAX_POINTS = 20000  # per plotted line; a one-hour log has 3.6 M samples


def _decimate(t: np.ndarray, *ys: np.ndarray) -> tuple[np.ndarray, ...]:
    """Min/max envelope decimation so that peaks survive in long plots."""
    n = len(t)
    if n <= MAX_POINTS:
        return (t, *ys)
    step = int(np.ceil(n / (MAX_POINTS // 2)))
    m = (n // step) * step
    tt = np.repeat(t[:m:step], 2)
    out = [tt]
    for y in ys:
        blocks = y[:m].reshape(-1, step)
        pair = np.stack([blocks.min(axis=1), blocks.max(axis=1)], axis=1).ravel()
        out.append(pair)
    return tuple(out)


def _save(fig: Any, path: Path) -> None:
    # Fixed margins: constrained/tight layout costs seconds per figure on a loaded machine.
    fig.subplots_adjust(left=0.1, right=0.95, bottom=0.09, top=0.93, hspace=0.4)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _invalid_banner(ax: Any, r: AnalysisResult) -> None:
    if not r.verdict.holds:
        ax.text(
            0.5,
            0.5,
            "Kapitza assumptions do not hold:\nnot evidence of stability",
            transform=ax.transAxes,
            ha="center",
            va="center",
            fontsize=14,
            color="red",
            alpha=0.6,
            rotation=20,
        )


def plot_spectrum(r: AnalysisResult, path: Path) -> None:
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(9, 7))
    c = r.commanded
    ax1.loglog(c.psd_freqs[1:], c.psd_t[1:], label="F_t (commanded τ)", lw=1)
    ax1.loglog(c.psd_freqs[1:], c.psd_r[1:], label="F_r (commanded τ)", lw=1, alpha=0.8)
    if r.measured is not None:
        ax1.loglog(r.measured.psd_freqs[1:], r.measured.psd_t[1:], label="F_t (measured τ)", lw=1, alpha=0.8)
    for freq, name, style in ((r.f0, "f₀ pendulum", "--"), (r.f_sep, "f_sep", ":")):
        ax1.axvline(freq, color="k", ls=style, lw=1, label=f"{name} = {freq:.3g} Hz")
    if c.dominant_hz is not None:
        ax1.axvline(c.dominant_hz, color="r", ls="-.", lw=1, label=f"dominant forcing {c.dominant_hz:.3g} Hz")
    ax1.set_xlabel("frequency (Hz)")
    ax1.set_ylabel("PSD (N²/Hz)")
    ax1.set_title("Equivalent CoM forces (Welch)")
    ax1.legend(fontsize=8)
    th_f, th_p = r.theta_psd
    if np.any(th_p[1:] > 0):
        ax2.loglog(th_f[1:], th_p[1:], lw=1, label="θ_s")
    else:
        ax2.plot(th_f[1:], th_p[1:], lw=1, label="θ_s (constant)")
        ax2.set_xscale("log")
    ax2.axvline(r.f_sep, color="k", ls=":", lw=1)
    ax2.axvline(r.f0, color="k", ls="--", lw=1)
    ax2.set_xlabel("frequency (Hz)")
    ax2.set_ylabel("PSD (rad²/Hz)")
    ax2.set_title("CoM angle")
    ax2.legend(fontsize=8)
    _save(fig, path)


def plot_spectrogram(r: AnalysisResult, path: Path) -> None:
    fs = r.data.fs
    x = r.forces.f_t - np.mean(r.forces.f_t)
    nperseg = int(min(len(x), max(256, round(r.windows.window_s * fs))))
    # At most ~1500 columns: the hop grows with the log length.
    hop = max(nperseg // 2, len(x) // 1500)
    noverlap = max(0, nperseg - hop)
    f, t, sxx = signal.spectrogram(x, fs=fs, nperseg=nperseg, noverlap=noverlap)
    fmax = min(fs / 2, max(10.0 * r.f_sep, 4.0 * (r.commanded.dominant_hz or 0.0)))
    keep = f <= fmax
    fig, ax = plt.subplots(figsize=(9, 5))
    img = 10.0 * np.log10(sxx[keep] + 1e-12)
    mesh = ax.imshow(
        img,
        origin="lower",
        aspect="auto",
        extent=(float(t[0]) if len(t) else 0.0, float(t[-1]) if len(t) else 1.0, float(f[keep][0]), float(f[keep][-1])),
        cmap="viridis",
    )
    ax.axhline(r.f_sep, color="w", ls=":", lw=1)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("frequency (Hz)")
    ax.set_title(f"Spectrogram of F_t (window {nperseg / fs:.3g} s)")
    fig.colorbar(mesh, ax=ax, label="dB (N²/Hz)")
    _save(fig, path)


def plot_decomposition(r: AnalysisResult, path: Path) -> None:
    t = r.data.t
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(9, 7))
    tt, th, sl = _decimate(t, r.theta_s, r.slow)
    ax1.plot(tt, th, lw=0.6, label="θ_s")
    ax1.plot(tt, sl, lw=1.2, label="slow X (eq. 33)")
    ax1.set_xlabel("time (s)")
    ax1.set_ylabel("rad")
    ax1.set_title(f"Fast/slow split at f_sep = {r.f_sep:.3g} Hz (whole run)")
    ax1.legend(fontsize=8)
    span = min(len(t), int(max(10.0, 5.0 / r.f0) * r.data.fs))
    s0 = max(0, len(t) // 2 - span // 2)
    z = slice(s0, s0 + span)
    ax2.plot(t[z], r.slow[z], lw=1.2, label="slow X")
    ax2.plot(t[z], r.fast[z], lw=0.8, label="fast ξ")
    ax2.set_xlabel("time (s)")
    ax2.set_ylabel("rad")
    ax2.set_title("Zoom (middle of the run)")
    ax2.legend(fontsize=8)
    _save(fig, path)


def plot_u_eff(r: AnalysisResult, path: Path) -> None:
    fig, ax = plt.subplots(figsize=(8, 5))
    centres, ucorr, _ = r.potential
    lo, hi = float(np.min(r.slow)), float(np.max(r.slow))
    grid = np.linspace(lo, hi, 200) if hi > lo else np.array([lo - 0.1, lo + 0.1])
    ax.plot(grid, r.u_of(grid), "k--", lw=1, label="U = m_s g r̄_s cos θ")
    if len(centres):
        ax.plot(centres, ucorr, "o-", ms=3, label="U_corr (eq. 47, tangential)")
        ax.plot(centres, r.u_of(centres) + ucorr, "s-", ms=3, label="U_eff = U + U_corr")
    ax.set_xlabel("slow CoM angle X (rad)")
    ax.set_ylabel("J")
    title = "Effective potential along the slow CoM angle"
    ax.set_title(title if r.verdict.holds else title + " — NOT MEANINGFUL for this run")
    ax.legend(fontsize=8)
    _invalid_banner(ax, r)
    _save(fig, path)


def write_plots(r: AnalysisResult, out_dir: Path) -> list[str]:
    names = {
        "spectrum.png": plot_spectrum,
        "spectrogram.png": plot_spectrogram,
        "fast_slow.png": plot_decomposition,
        "u_eff.png": plot_u_eff,
    }
    for name, fn in names.items():
        fn(r, out_dir / name)
    return list(names)
