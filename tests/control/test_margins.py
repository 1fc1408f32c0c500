"""`margins`: poles, zeros, controllability and the stable parameter ranges, each checked independently."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from scipy.signal import ss2tf

from acrobot_hil.config import AcrobotConfig
from acrobot_hil.config.loader import load_config
from acrobot_hil.control.lqr import LqrController
from acrobot_hil.control.lqr_integral import LqrIntegralController
from acrobot_hil.control.margins import (
    closed_loop,
    compute_margins,
    distance_to_uncontrollability,
    linear_law,
    linearised_plant,
    pbh_measure,
    stable_range,
    transmission_zeros,
)


@pytest.fixture(scope="module")
def paper() -> AcrobotConfig:
    return load_config("configs/paper.yaml")


def test_zero_of_tau_to_theta_a_sits_beside_the_unstable_pole(paper: AcrobotConfig) -> None:
    A, B = linearised_plant(paper.controller_model)
    C = np.array([[0.0, 1.0, 0.0, 0.0]])
    # Independent route: the numerator polynomial of the transfer function, then its roots.
    num, _den = ss2tf(A, B, C, np.zeros((1, 1)))
    coeffs = np.where(np.abs(num[0]) < 1e-9 * np.abs(num[0]).max(), 0.0, num[0])  # round-off leading terms
    expected = np.sort(np.roots(np.trim_zeros(coeffs, "f")).real)
    got = np.sort(transmission_zeros(A, B, C).real)
    np.testing.assert_allclose(got, expected, rtol=1e-6)
    m = compute_margins(paper, "lqr")
    (pole_u, _fast) = sorted(p.real for p in m.unstable_poles)
    (zero_r,) = (z.real for z in m.rhp_zeros)
    # The section IV plant: pole ≈ 3.001, zero ≈ 3.017 (1/s): a gap of ~0.016 1/s.
    assert pole_u == pytest.approx(3.0009, abs=5e-4)
    assert zero_r == pytest.approx(3.0168, abs=5e-4)
    assert 0.0 < zero_r - pole_u < 0.03


def test_pbh_and_distance_vanish_for_an_uncontrollable_mode() -> None:
    A = np.diag([1.0, -2.0])
    B = np.array([[0.0], [1.0]])  # the unstable mode at +1 cannot be moved
    assert pbh_measure(A, B, 1.0) == pytest.approx(0.0, abs=1e-12)
    assert distance_to_uncontrollability(A, B) == pytest.approx(0.0, abs=1e-8)
    B2 = np.array([[1.0], [1.0]])
    assert distance_to_uncontrollability(A, B2) > 0.1


def test_the_unstable_mode_is_nearly_uncontrollable(paper: AcrobotConfig) -> None:
    m = compute_margins(paper, "lqr")
    slow, fast = m.pbh_unstable  # poles sorted: 3.0 then 7.8
    assert slow < 0.05 * fast
    assert 0.0 < m.distance_to_uncontrollability <= slow + 1e-9


def test_linear_law_of_lqr_is_its_gain(paper: AcrobotConfig) -> None:
    ctrl = LqrController(paper)
    law = linear_law(ctrl)
    np.testing.assert_allclose(law.D, -ctrl.K, rtol=1e-6, atol=1e-6)


def test_lqr_integral_law_includes_its_integrator(paper: AcrobotConfig) -> None:
    cfg = paper.model_copy(deep=True)
    ctrl = LqrIntegralController(cfg)
    law = linear_law(ctrl)
    A, B = linearised_plant(cfg.controller_model)
    a_aug = np.zeros((5, 5))
    a_aug[:4, :4] = A
    a_aug[4, 0] = 1.0
    b_aug = np.vstack([B, [[0.0]]])
    expected = a_aug - b_aug @ np.asarray(ctrl.gain).reshape(1, 5)
    np.testing.assert_allclose(closed_loop(A, B, law), expected, atol=1e-9)


def test_lqr_ranges_are_the_edges_of_stability(paper: AcrobotConfig) -> None:
    """Just inside each end the loop −K on the scaled plant is stable, just outside it is not (computed apart)."""
    ctrl = LqrController(paper)
    model = paper.controller_model
    law = linear_law(ctrl)

    def abscissa(**f: float) -> float:
        A, B = linearised_plant(model.scaled(**f))
        return float(np.max(np.linalg.eigvals(A - B @ ctrl.K).real))

    ranges = {}
    for name in ("m_p", "m_a", "l_p", "l_a"):
        rng = stable_range(model, law, name)
        assert rng is not None
        lo, hi = rng
        assert 0.5 < lo < 1.0 < hi < 1.5
        for edge, side in ((lo, -1.0), (hi, 1.0)):
            assert abscissa(**{name: edge - side * 1e-3}) < 0.0
            assert abscissa(**{name: edge + side * 1e-3}) > 0.0
        ranges[name] = rng
    # The figures docs/findings.md quotes (l_p about −5 %/+4 %, l_a −4 %/+6 %, masses about ±11 %).
    assert ranges["l_p"] == pytest.approx((0.948, 1.038), abs=2e-3)
    assert ranges["l_a"] == pytest.approx((0.963, 1.058), abs=2e-3)
    assert ranges["m_p"] == pytest.approx((0.888, 1.116), abs=2e-3)
    assert ranges["m_a"] == pytest.approx((0.890, 1.145), abs=2e-3)


def test_literal_law_is_not_stable_and_mpc_is_not_applicable(paper: AcrobotConfig) -> None:
    lit = compute_margins(paper, "kapitza-literal")
    assert lit.not_applicable is None
    assert all(v is None for v in lit.stable_range.values())
    assert lit.true_plant_stable is False
    mpc = compute_margins(paper, "mpc")
    assert mpc.not_applicable is not None and "mpc" in mpc.not_applicable
    assert mpc.stable_range == {}


def test_cli_json_keys_and_bad_controller() -> None:
    run = subprocess.run(
        [sys.executable, "-m", "acrobot_hil.cli", "margins", "--config", "configs/paper.yaml", "--json"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 0, run.stderr
    data = json.loads(run.stdout)
    assert {"poles", "zeros", "unstable_poles", "rhp_zeros", "stable_range"} <= set(data)
    assert set(data["stable_range"]) == {"m_p", "m_a", "l_p", "l_a"}
    lo, hi = data["stable_range"]["l_p"]
    assert lo < 1.0 < hi
    bad = subprocess.run(
        [sys.executable, "-m", "acrobot_hil.cli", "margins", "--controller", "bogus"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert bad.returncode == 2
    assert bad.stderr.strip().count("\n") == 0 and bad.stderr.startswith("error:")
