"""Section III maths on signals whose answer is known in closed form."""

from __future__ import annotations

import math

import numpy as np
import pytest

from acrobot_hil.analysis import kapitza

FS = 1000.0


def test_fourier_coefficients_of_a_known_forcing() -> None:
    t = np.arange(4000) / FS  # T = 4 s, so 5 Hz is harmonic k = 20
    a_true, b_true = 3.0, -2.0
    f = (
        7.0
        + a_true * np.cos(2 * math.pi * 5 * t)
        + b_true * np.sin(2 * math.pi * 5 * t)
        + 0.5 * np.sin(2 * math.pi * 40 * t)
    )
    freqs, a, b = kapitza.fourier_coefficients(f, FS)
    k = int(np.argmin(np.abs(freqs - 5.0)))
    assert freqs[k] == pytest.approx(5.0)
    assert a[k] == pytest.approx(a_true, abs=1e-9)
    assert b[k] == pytest.approx(b_true, abs=1e-9)
    k40 = int(np.argmin(np.abs(freqs - 40.0)))
    assert b[k40] == pytest.approx(0.5, abs=1e-9)
    others = np.ones(len(freqs), bool)
    others[[k, k40]] = False
    assert np.max(np.hypot(a[others], b[others])) < 1e-9  # the mean (7) is not a harmonic


def test_eq47_correction_matches_closed_form_and_ignores_slow_bins() -> None:
    t = np.arange(10000) / FS
    amp, f0, mass = 12.0, 20.0, 15.0
    f = amp * np.sin(2 * math.pi * f0 * t) + 30.0 * np.sin(2 * math.pi * 0.3 * t)
    freqs, a, b = kapitza.fourier_coefficients(f, FS)
    expected = amp**2 / (4 * mass * (2 * math.pi * f0) ** 2)  # 1/(4 m ω²) Σ (a_k² + b_k²)/k², one harmonic
    assert kapitza.correction_from_coefficients(freqs, a, b, mass, f_sep=2.0) == pytest.approx(expected, rel=1e-9)
    assert kapitza.correction_from_coefficients(freqs, a, b, mass, f_sep=25.0) < 1e-20 * expected


def test_sliding_windows_give_the_same_correction_per_window() -> None:
    n = 20000
    t = np.arange(n) / FS
    amp, f0, mass = 5.0, 25.0, 15.0
    f_t = amp * np.cos(2 * math.pi * f0 * t)
    f_r = np.zeros(n)
    w = kapitza.sliding_windows(f_t, f_r, np.zeros(n), np.ones(n), FS, mass, 2.0, window_s=2.0, hop_s=1.0)
    assert len(w.t_center) == 19
    assert np.allclose(w.u_corr_t, amp**2 / (4 * mass * (2 * math.pi * f0) ** 2), rtol=1e-9)
    assert np.allclose(w.dominant_hz, f0)
    assert np.allclose(w.u_corr_r, 0.0)


def test_fast_slow_split_recovers_both_parts() -> None:
    t = np.arange(30000) / FS
    slow = 0.3 * np.sin(2 * math.pi * 0.2 * t)
    fast = 0.01 * np.sin(2 * math.pi * 30 * t)
    x_slow, xi = kapitza.split_fast_slow(slow + fast, FS, f_sep=2.0)
    inner = slice(2000, -2000)
    assert np.sqrt(np.mean((x_slow - slow)[inner] ** 2)) < 1e-3
    assert np.sqrt(np.mean((xi - fast)[inner] ** 2)) < 1e-3
    freqs, psd = kapitza.welch(slow + fast, FS, 16.0)
    assert kapitza.dominant_frequency(freqs, psd, hi=2.0) == pytest.approx(0.2, abs=0.07)
    assert kapitza.dominant_frequency(freqs, psd, lo=2.0) == pytest.approx(30.0, abs=0.07)
    assert kapitza.power_share_above(freqs, psd, 2.0) == pytest.approx(0.01**2 / (0.3**2 + 0.01**2), rel=0.05)


@pytest.mark.parametrize(
    ("f_force", "share", "xi", "expect"),
    [(20.0, 0.99, 0.01, True), (0.6, 0.99, 0.01, False), (20.0, 0.3, 0.01, False), (20.0, 0.99, 0.5, False)],
)
def test_verdict_needs_every_assumption(f_force: float, share: float, xi: float, expect: bool) -> None:
    v = kapitza.assess(f_force, 0.5, share, xi, duration=30.0)
    assert v.holds is expect
    assert v.sentence.startswith("Kapitza assumptions hold" if expect else "Kapitza assumptions do not hold")
