"""Generalised Kapitza averaging (paper section III, eqs 29–47) applied to logged forces.

* Fourier coefficients (eqs 30–31) of a sampled force over a span T:
  a_k = (2/N) Re X_k, b_k = −(2/N) Im X_k with X = rfft(f), k ≥ 1, at f_k = k/T.
* Fast/slow split (eq. 33): X(t) is a zero-phase Butterworth low-pass of θ_s at
  the separation frequency f_sep; ξ = θ_s − X.
* Effective-potential correction (eq. 47) for a particle of mass m driven by
  the fast part of the force:  U_corr = 1/(4m) Σ_k (a_k² + b_k²) / (k ω)².
  With ω = 2π/T the sum is Σ over the FFT bins of |F_k|² / (2π f_k)², so it
  does not depend on which window length is called "the period". Only bins
  above f_sep enter: eq. 47 is derived for the fast, zero-mean part of F.
  Along the tangential direction the coordinate is the arc length r_s θ_s and
  m = m_s, so U_corr is in joules, comparable with U = m_s g r_s cos θ_s.

Whether the averaging is allowed is decided by ``assess``: the derivation
assumes a forcing much faster than the pendulum's own frequency
f_0 = √(g/r_s)/2π, carrying most of the forcing power above f_sep, and a
fast displacement ξ small enough for the first-order Taylor expansion of
eqs 34–35.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import signal


def fourier_coefficients(f: np.ndarray, fs: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(f_k in Hz, a_k, b_k) for k = 1 … N/2 over the whole span of ``f`` (eqs 30–31)."""
    n = len(f)
    spec = np.fft.rfft(f)
    freqs = np.fft.rfftfreq(n, 1.0 / fs)
    return freqs[1:], 2.0 / n * spec.real[1:], -2.0 / n * spec.imag[1:]


def correction_from_coefficients(freqs: np.ndarray, a: np.ndarray, b: np.ndarray, mass: float, f_sep: float) -> float:
    """Eq. 47's correction 1/(4m) Σ (a_k² + b_k²)/(2π f_k)² over the bins above ``f_sep``."""
    sel = freqs > f_sep
    if not np.any(sel):
        return 0.0
    w = 2.0 * math.pi * freqs[sel]
    return float(np.sum((a[sel] ** 2 + b[sel] ** 2) / (w * w)) / (4.0 * mass))


def welch(x: np.ndarray, fs: float, seg_s: float) -> tuple[np.ndarray, np.ndarray]:
    """One-sided PSD (unit²/Hz) of the mean-removed signal."""
    nperseg = int(min(len(x), max(16, round(seg_s * fs))))
    freqs, psd = signal.welch(x - np.mean(x), fs=fs, nperseg=nperseg, detrend="constant")
    return np.asarray(freqs), np.asarray(psd)


def dominant_frequency(freqs: np.ndarray, psd: np.ndarray, lo: float = 0.0, hi: float = math.inf) -> float | None:
    """Frequency of the largest PSD bin in (lo, hi], ignoring DC; None if the band is empty or flat zero."""
    sel = (freqs > max(lo, 0.0)) & (freqs <= hi)
    if not np.any(sel) or float(np.max(psd[sel])) <= 0.0:
        return None
    return float(freqs[sel][np.argmax(psd[sel])])


def power_share_above(freqs: np.ndarray, psd: np.ndarray, f_sep: float) -> float:
    """Share of the (mean-removed) power above ``f_sep``."""
    total = float(np.sum(psd[freqs > 0]))
    return float(np.sum(psd[freqs > f_sep]) / total) if total > 0 else 0.0


def split_fast_slow(x: np.ndarray, fs: float, f_sep: float) -> tuple[np.ndarray, np.ndarray]:
    """(slow X, fast ξ) with x = X + ξ (eq. 33); zero-phase 4th-order Butterworth at f_sep."""
    nyq = 0.5 * fs
    if f_sep >= nyq or len(x) < 64:
        return x.copy(), np.zeros_like(x)
    sos = signal.butter(4, f_sep, btype="low", fs=fs, output="sos")
    slow = signal.sosfiltfilt(sos, x)
    return slow, x - slow


@dataclass
class Windows:
    """Sliding-window Fourier analysis: one row per window."""

    t_center: np.ndarray  # s
    theta_slow: np.ndarray  # rad, mean slow CoM angle in the window
    r_mean: np.ndarray  # m
    dominant_hz: np.ndarray  # Hz, largest |F_k| above DC in the window (NaN if none)
    u_corr_t: np.ndarray  # J, eq. 47 correction from the tangential force
    u_corr_r: np.ndarray  # J, eq. 47 correction from the radial force
    window_s: float
    hop_s: float


def sliding_windows(
    f_t: np.ndarray,
    f_r: np.ndarray,
    theta_slow: np.ndarray,
    r_s: np.ndarray,
    fs: float,
    mass: float,
    f_sep: float,
    window_s: float,
    hop_s: float,
    block: int = 256,
) -> Windows:
    """a_k, b_k per window (eqs 30–31, rectangular window) and the eq. 47 correction per window."""
    n = len(f_t)
    w = round(window_s * fs)
    h = max(1, round(hop_s * fs))
    if w < 8 or n < w:
        empty = np.zeros(0)
        return Windows(empty, empty, empty, empty, empty, empty, window_s, hop_s)
    starts = np.arange(0, n - w + 1, h)
    freqs = np.fft.rfftfreq(w, 1.0 / fs)[1:]
    sel = freqs > f_sep
    inv_w2 = 1.0 / (2.0 * math.pi * freqs[sel]) ** 2
    out_t: list[np.ndarray] = []
    out_th: list[np.ndarray] = []
    out_r: list[np.ndarray] = []
    out_dom: list[np.ndarray] = []
    out_ut: list[np.ndarray] = []
    out_ur: list[np.ndarray] = []
    for b0 in range(0, len(starts), block):
        st = starts[b0 : b0 + block]
        idx = st[:, None] + np.arange(w)[None, :]
        for src, sink in ((f_t, out_ut), (f_r, out_ur)):
            seg = src[idx]
            seg = seg - seg.mean(axis=1, keepdims=True)
            spec = np.fft.rfft(seg, axis=1)[:, 1:]
            a = 2.0 / w * spec.real
            bb = -2.0 / w * spec.imag
            power = a * a + bb * bb
            sink.append((power[:, sel] * inv_w2).sum(axis=1) / (4.0 * mass))
            if src is f_t:
                peak = np.argmax(power, axis=1)
                dom = freqs[peak]
                dom[power.max(axis=1) <= 0] = np.nan
                out_dom.append(dom)
        out_t.append((st + w / 2) / fs)
        out_th.append(theta_slow[idx].mean(axis=1))
        out_r.append(r_s[idx].mean(axis=1))
    cat = np.concatenate
    return Windows(cat(out_t), cat(out_th), cat(out_r), cat(out_dom), cat(out_ut), cat(out_ur), window_s, hop_s)


@dataclass
class Assumption:
    name: str
    value: float | None
    threshold: str
    holds: bool
    explanation: str


@dataclass
class Verdict:
    holds: bool
    assumptions: list[Assumption]

    @property
    def sentence(self) -> str:
        if self.holds:
            return "Kapitza assumptions hold for this run (within the thresholds below)."
        failed = ", ".join(a.name for a in self.assumptions if not a.holds)
        return (
            f"Kapitza assumptions do not hold for this run ({failed}); "
            "the effective-potential estimate is not meaningful."
        )


def pendulum_frequency(g: float, r_s: float) -> float:
    """The CoM pendulum's own frequency √(g/r_s)/2π (Hz)."""
    return math.sqrt(g / r_s) / (2.0 * math.pi)


def assess(
    f_force: float | None,
    f_0: float,
    fast_share: float,
    xi_rms: float,
    duration: float,
    min_ratio: float = 10.0,
    min_fast_share: float = 0.8,
    max_xi_rms: float = 0.1,
    min_periods: float = 2.0,
) -> Verdict:
    """Check the averaging assumptions of section III (thresholds documented in the report)."""
    ratio = None if f_force is None else f_force / f_0
    items = [
        Assumption(
            "frequency separation",
            ratio,
            f">= {min_ratio:g}",
            ratio is not None and ratio >= min_ratio,
            "dominant forcing frequency over the pendulum's own frequency √(g/r_s)/2π; "
            "averaging over the fast period needs the forcing to be much faster",
        ),
        Assumption(
            "fast forcing power",
            fast_share,
            f">= {min_fast_share:g}",
            fast_share >= min_fast_share,
            "share of the tangential force's power above the separation frequency; eq. 47 treats F as zero-mean "
            "and fast, so slow feedback torque must not dominate",
        ),
        Assumption(
            "small fast motion",
            xi_rms,
            f"<= {max_xi_rms:g} rad",
            xi_rms <= max_xi_rms,
            "RMS of the fast CoM angle ξ; eqs 34–35 expand U and F to first order in ξ",
        ),
        Assumption(
            "long enough",
            duration * f_0,
            f">= {min_periods:g} pendulum periods",
            duration * f_0 >= min_periods,
            "the slow motion must be observed over a few of its own periods",
        ),
    ]
    return Verdict(all(a.holds for a in items), items)


def binned_potential(
    theta: np.ndarray, u_corr: np.ndarray, bins: int = 31
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean correction per slow-angle bin: (bin centres, mean U_corr, count)."""
    ok = np.isfinite(theta) & np.isfinite(u_corr)
    if not np.any(ok):
        return np.zeros(0), np.zeros(0), np.zeros(0)
    lo, hi = float(np.min(theta[ok])), float(np.max(theta[ok]))
    if hi - lo < 1e-9:
        return np.array([lo]), np.array([float(np.mean(u_corr[ok]))]), np.array([float(ok.sum())])
    edges = np.linspace(lo, hi, bins + 1)
    count, _ = np.histogram(theta[ok], edges)
    total, _ = np.histogram(theta[ok], edges, weights=u_corr[ok])
    keep = count > 0
    centres = 0.5 * (edges[1:] + edges[:-1])
    return centres[keep], total[keep] / count[keep], count[keep].astype(float)
