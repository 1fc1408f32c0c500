"""`analyze` on real MCAP logs with a known answer, written by the recorder from small simulations."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from acrobot_hil.analysis.analyze import AnalysisOptions, analyze_log
from acrobot_hil.config import AcrobotConfig
from acrobot_hil.dynamics import AcrobotModel
from acrobot_hil.recorder import Recorder, RunMetadata, topics
from acrobot_hil.recorder.columns import read_columns
from tests.analysis.synthetic import lqr_law, simulate_to_log, sine_torque

CFG = AcrobotConfig()
MODEL = AcrobotModel.from_params(CFG.plant)


def _frozen_log(path: Path, amp: float, freq: float, seconds: float = 8.0) -> None:
    """Upright state held still, τ_a = amp·sin(2π f t): the CoM forces are then linear in τ."""
    with Recorder.open(path, RunMetadata.collect(command="test"), CFG) as rec:
        for i in range(round(seconds * 1000)):
            t = i * 1e-3
            rec.log(topics.STATE, t, {"theta_p": 0.0, "theta_a": 0.0, "omega_p": 0.0, "omega_a": 0.0})
            tau = amp * math.sin(2 * math.pi * freq * t)
            rec.log(topics.COMMAND, t, {"tau_a": tau, "tau_raw": tau})


def _upright_force_per_torque() -> float:
    """F_t per N·m of τ_a at the upright, from the point-mass model written out by hand."""
    p = CFG.plant
    m_pp = p.m_p * p.l_p**2 + p.m_a * (p.l_p + p.l_a) ** 2
    m_pa = p.m_a * (p.l_a**2 + p.l_p * p.l_a)
    m_aa = p.m_a * p.l_a**2
    det = m_pp * m_aa - m_pa**2
    alpha_p, alpha_a = -m_pa / det, m_pp / det  # M⁻¹ (0, 1)
    # Upright: x_CoM = −(m_p l_p θ_p + m_a (l_p θ_p + l_a (θ_p + θ_a)))/m_s, so ẍ is linear in the accelerations;
    # the base force's tangential part at θ_s = 0 is −m_s ẍ.
    x_ddot = -(p.m_p * p.l_p * alpha_p + p.m_a * (p.l_p * alpha_p + p.l_a * (alpha_p + alpha_a)))
    return -x_ddot  # m_s cancels


@pytest.mark.slow
def test_known_sinusoidal_forcing_gives_known_coefficients_and_correction(tmp_path: Path) -> None:
    path = tmp_path / "frozen.mcap"
    amp, freq = 40.0, 20.0
    _frozen_log(path, amp, freq)
    summary = analyze_log(path, tmp_path / "out")
    c = summary["forcing"]["commanded"]
    gain = _upright_force_per_torque()
    assert c["dominant_hz"] == pytest.approx(freq, abs=0.1)
    top = c["top_harmonics"][0]
    assert top["f_hz"] == pytest.approx(freq, abs=1e-3)
    assert top["b_k_N"] == pytest.approx(gain * amp, rel=1e-3)
    assert top["a_k_N"] == pytest.approx(0.0, abs=1e-3 * abs(gain * amp))
    m_s = CFG.plant.m_p + CFG.plant.m_a
    expected = (gain * amp) ** 2 / (4 * m_s * (2 * math.pi * freq) ** 2)
    assert summary["kapitza"]["assumptions_hold"] is True
    assert summary["effective_potential"]["u_corr_tangential_whole_run_J"] == pytest.approx(expected, rel=1e-3)
    assert summary["pendulum_frequency_hz"] == pytest.approx(math.sqrt(9.81 / 1.0166666) / (2 * math.pi), rel=1e-3)
    out = tmp_path / "out"
    for name in ("spectrum.png", "spectrogram.png", "fast_slow.png", "u_eff.png", "report.md", "summary.json"):
        assert (out / name).stat().st_size > 0
    assert json.loads((out / "summary.json").read_text())["kapitza"]["assumptions_hold"] is True
    assert "Kapitza assumptions hold" in (out / "report.md").read_text()


def test_slow_forcing_run_is_reported_as_not_meeting_the_assumptions(tmp_path: Path) -> None:
    path = tmp_path / "slow.mcap"
    simulate_to_log(path, CFG, 8.0, lqr_law(MODEL), force=lambda t: (0.3 * math.sin(2 * math.pi * 0.3 * t), 0.0))
    summary = analyze_log(path, tmp_path / "out", AnalysisOptions(plots=False))
    assert summary["kapitza"]["assumptions_hold"] is False
    assert summary["kapitza"]["verdict"].startswith("Kapitza assumptions do not hold")
    failed = {a["name"] for a in summary["kapitza"]["assumptions"] if not a["holds"]}
    assert "frequency separation" in failed
    assert summary["effective_potential"] is None
    assert "u_corr_tangential_J" not in summary["windows"]
    report = (tmp_path / "out" / "report.md").read_text()
    assert "Kapitza assumptions do not hold" in report
    assert "whole-run correction" not in report
    ratio = summary["forcing"]["commanded"]["ratio_to_pendulum"]
    assert ratio is not None and ratio < 10


@pytest.mark.slow
def test_forces_of_a_physical_run_match_the_angular_momentum_balance(tmp_path: Path) -> None:
    """r_s F_t must equal d/dt(m_s r_s² θ̇_s) − m_s g r_s sin θ_s, computed here from the logged CoM alone."""
    path = tmp_path / "fast.mcap"
    simulate_to_log(path, CFG, 6.0, sine_torque(30.0, 20.0, lqr_law(MODEL)))
    summary = analyze_log(path, None)
    assert summary["forcing"]["commanded"]["dominant_hz"] == pytest.approx(20.0, abs=0.1)
    assert summary["kapitza"]["assumptions_hold"] is True
    from acrobot_hil.analysis.analyze import analyze_data
    from acrobot_hil.analysis.data import load_run

    result = analyze_data(load_run(path), AnalysisOptions(plots=False))
    cols, _ = read_columns(path, {topics.COM: ["theta_s", "r_s", "omega_s"]})
    com = cols[topics.COM]
    m_s, g = 15.0, CFG.plant.g
    ang_mom = m_s * com["r_s"] ** 2 * com["omega_s"]
    # Forward differences: the torque is held over [t_n, t_n+1), so this is the rate under τ_n alone.
    grav = m_s * g * com["r_s"] * np.sin(com["theta_s"])
    torque_fd = np.diff(ang_mom) / 1e-3 - 0.5 * (grav[1:] + grav[:-1])
    tau_base = result.forces.tau_base[:-1]
    inner = slice(5, -5)
    err = np.sqrt(np.mean((torque_fd - tau_base)[inner] ** 2))
    scale = np.sqrt(np.mean(tau_base[inner] ** 2))
    assert err < 0.05 * scale
    assert summary["model_residual_rms_N"] < 0.1 * summary["forcing"]["commanded"]["rms_N"]


def test_measured_torque_is_analysed_when_the_drive_reports_it(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    simulate_to_log(path, CFG, 4.0, sine_torque(10.0, 15.0, lqr_law(MODEL)), run_topics=True)
    summary = analyze_log(path, None)
    measured = summary["forcing"]["measured"]
    assert measured is not None
    assert measured["dominant_hz"] == pytest.approx(summary["forcing"]["commanded"]["dominant_hz"])
    # The synthetic drive reports exactly the commanded torque.
    assert summary["commanded_vs_measured_rms_N"] == pytest.approx(0.0, abs=1e-9)
