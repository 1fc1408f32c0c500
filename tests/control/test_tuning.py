"""The posture-loop tuning and the upright spectra docs/findings.md and the config defaults quote."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from acrobot_hil.config import AcrobotConfig, load_config
from acrobot_hil.config.models import PostureLoop
from acrobot_hil.control import tuning

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def paper() -> AcrobotConfig:
    return load_config(REPO / "configs" / "paper.yaml")


@pytest.fixture(scope="module")
def optimum(paper: AcrobotConfig) -> tuning.PostureTuning:
    return tuning.tune_posture(paper)


def test_literal_law_spectrum_is_minus_57_1_minus_0_94_and_a_double_zero(paper: AcrobotConfig) -> None:
    eig = tuning.literal_law_eigenvalues(paper)
    assert np.all(eig.imag == 0.0)
    assert eig[0].real == pytest.approx(-57.1, abs=0.05)
    assert eig[1].real == pytest.approx(-0.94, abs=0.005)
    # A Jordan block at 0: central differences with step 1e-6 split it into ±O(1e-5).
    assert np.abs(eig[2:]).max() < 1e-3


def test_two_gain_optimum_is_the_earlier_loop_to_three_decimals(optimum: tuning.PostureTuning) -> None:
    # The θ_a/θ̇_a-only loop that shipped before the posture gains were derived (docs/controllers.md).
    assert optimum.k_a == pytest.approx(-0.009, abs=5e-4)
    assert optimum.d_a == pytest.approx(-0.023, abs=5e-4)
    assert (round(optimum.k_a, 3), round(optimum.d_a, 3)) == (-0.009, -0.023)
    assert optimum.abscissa == pytest.approx(-0.401, abs=5e-4)
    assert float(np.max(optimum.eigenvalues.real)) == pytest.approx(optimum.abscissa, abs=1e-9)
    # The shipped default derives all four gains instead (tests/control/test_posture.py).
    assert PostureLoop().derived


def test_optimum_is_a_local_minimum_of_the_spectral_abscissa(
    paper: AcrobotConfig, optimum: tuning.PostureTuning
) -> None:
    # Checked independently of the minimiser: every nearby gain pair is slower.
    for dk, dd in [(1e-3, 0), (-1e-3, 0), (0, 1e-3), (0, -1e-3), (7e-4, 7e-4), (-7e-4, -7e-4), (7e-4, -7e-4)]:
        assert tuning.spectral_abscissa(paper, optimum.k_a + dk, optimum.d_a + dd) > optimum.abscissa + 1e-4


def test_minimiser_is_deterministic_and_independent_of_the_start(
    paper: AcrobotConfig, optimum: tuning.PostureTuning
) -> None:
    again = tuning.tune_posture(paper)
    assert (again.k_a, again.d_a, again.abscissa) == (optimum.k_a, optimum.d_a, optimum.abscissa)
    other = tuning.tune_posture(paper, start=(-0.02, -0.05))
    assert (other.k_a, other.d_a) == pytest.approx((optimum.k_a, optimum.d_a), abs=2e-5)


def test_default_gains_give_the_slowest_mode_minus_0_39(paper: AcrobotConfig) -> None:
    eig = tuning.posture_eigenvalues(paper, -0.009, -0.023)
    assert float(np.max(eig.real)) == pytest.approx(-0.39, abs=0.005)
    assert np.all(eig.real < 0)
    # Without the loop the spectrum is the literal law's (the loop is the only difference).
    no_loop = tuning.posture_eigenvalues(paper, 0.0, 0.0)
    assert no_loop.real == pytest.approx(tuning.literal_law_eigenvalues(paper).real, abs=1e-3)


def test_weak_mode_coupling_depends_on_the_normalisation(paper: AcrobotConfig) -> None:
    modes = tuning.weak_mode_coupling(paper)
    assert [m.s for m in modes] == pytest.approx([-7.8145, -3.0009, 3.0009, 7.8145], abs=1e-3)
    weak = modes[2]
    assert weak.unit_left == pytest.approx(0.0046, abs=5e-5)
    assert weak.dual_unit_right == pytest.approx(0.0077, abs=5e-5)
    assert modes[3].unit_left == pytest.approx(0.277, abs=5e-4)


def test_bad_start_is_an_error(paper: AcrobotConfig) -> None:
    with pytest.raises(ValueError, match="finite"):
        tuning.tune_posture(paper, start=(float("nan"), 0.0))


def test_cli_prints_json_and_rejects_a_bad_config(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert tuning.main(["--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["optimum"]["k_a"] == pytest.approx(-0.00879, abs=1e-5)
    assert out["literal_eigenvalues"][0][0] == pytest.approx(-57.11, abs=0.01)
    bad = tmp_path / "bad.yaml"
    bad.write_text("plant: {m_p: .nan}\n")
    assert tuning.main(["--config", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "plant.m_p" in err[0]
