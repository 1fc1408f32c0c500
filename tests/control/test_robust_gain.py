"""``lqr.design: robust`` (control.robust_gain): the analysis it rests on, and the design itself."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError

from acrobot_hil.config import AcrobotConfig
from acrobot_hil.config.loader import load_config
from acrobot_hil.config.models import ControllerConfig, LqrWeights
from acrobot_hil.control import make_controller
from acrobot_hil.control.lqr import LqrController
from acrobot_hil.control.robust_gain import closed_loop, plant_set, worst_cost
from acrobot_hil.dynamics import JointState
from acrobot_hil.sim.batch import BatchSettings, CaseParams, simulate_batch

DT = 1e-3


def _with_lqr(cfg: AcrobotConfig, **update: object) -> AcrobotConfig:
    lqr = cfg.controller.lqr.model_copy(update=update)
    return cfg.model_copy(update={"controller": cfg.controller.model_copy(update={"kind": "lqr", "lqr": lqr})})


@pytest.fixture(scope="module")
def paper() -> AcrobotConfig:
    return load_config("configs/paper.yaml")


def _quantum(cfg: AcrobotConfig) -> tuple[float, float]:
    return (2.0 * math.pi / cfg.bus.encoder_counts_per_rev, 2.0 * math.pi / cfg.bus.drive_counts_per_rev)


@pytest.fixture(scope="module")
def gains(paper: AcrobotConfig) -> tuple[np.ndarray, np.ndarray]:
    """(nominal LQR gain, robust gain) on the paper's model with the Kalman stage."""
    return LqrController(_with_lqr(paper)).K, LqrController(_with_lqr(paper, design="robust")).K


def test_linear_closed_loop_with_the_filter_matches_the_simulated_loop(paper: AcrobotConfig) -> None:
    # The analysis is only worth something if it is the loop that runs: the batch core (nonlinear plant, 1 ms
    # steps, the real Kalman stage on a 3 % short l_p model) from a tiny start must follow Φ's prediction.
    model = paper.plant.scaled(l_p=0.97)
    cfg = _with_lqr(paper).model_copy(
        update={"controller": ControllerConfig(**{**_with_lqr(paper).controller.__dict__, "model": model})}
    )
    ctrl = make_controller("lqr", cfg)
    start = (math.radians(-0.02), math.radians(0.01))
    st = BatchSettings(duration=0.3, step=DT, control_rate=1000.0, seed=0, record_every=1)
    res = simulate_batch(
        paper.plant,
        lambda: ctrl,
        JointState(np.array([start[0]]), np.array([start[1]]), np.zeros(1), np.zeros(1)),
        st,
        CaseParams.uniform(1, paper.plant, st),
    )
    phi, x_p, x_a = closed_loop(model, paper.plant, ctrl.inner.K, DT, paper.estimator, _quantum(paper))  # type: ignore[attr-defined]
    x = x_p * start[0] + x_a * start[1]
    predicted = []
    for _ in range(res.trajectory.shape[0]):
        predicted.append(x[1])
        x = phi @ x
    sim = res.trajectory[:, 0, 1]
    # The swing grows ~15× over these 0.3 s; the prediction must track it (quantisation and the plant's
    # nonlinearity are what is left: both small at this size).
    assert np.max(np.abs(sim)) > 5.0 * abs(start[1])
    assert np.max(np.abs(sim - np.array(predicted))) < 0.05 * np.max(np.abs(sim))


def test_robust_design_lowers_the_worst_transient_over_the_plant_set(
    paper: AcrobotConfig, gains: tuple[np.ndarray, np.ndarray]
) -> None:
    k0, k = gains
    plants = plant_set(paper.plant, LqrWeights().robust_spread)
    before = worst_cost(k0, paper.plant, plants, DT, paper.estimator, _quantum(paper))
    after = worst_cost(k, paper.plant, plants, DT, paper.estimator, _quantum(paper))
    # Measured 216 → 68 (the LQR's slow mode at l_p +3.5 % dominates its cost).
    assert after < 0.5 * before
    assert np.all(np.abs(np.log(k / k0)) <= math.log(LqrWeights().robust_gain_bound) + 1e-9)


def test_robust_closed_loop_is_schur_stable_at_every_study_level(
    paper: AcrobotConfig, gains: tuple[np.ndarray, np.ndarray]
) -> None:
    # The study scales the MODEL by f with the plant nominal: the true plant is the model ÷ f.
    _, k = gains
    for name in ("m_p", "m_a", "l_p", "l_a"):
        for f in (0.97, 0.98, 0.99, 1.01, 1.02, 1.03):
            phi, _, _ = closed_loop(paper.plant, paper.plant.scaled(**{name: 1.0 / f}), k, DT, paper.estimator)
            abscissa = math.log(float(np.max(np.abs(np.linalg.eigvals(phi))))) / DT
            assert abscissa < -0.3, (name, f, abscissa)


def test_robust_gain_is_computed_from_the_config_model(
    paper: AcrobotConfig, gains: tuple[np.ndarray, np.ndarray]
) -> None:
    k0, k = gains
    assert not np.allclose(k, k0, rtol=1e-4)
    other = paper.plant.scaled(l_a=1.02)
    cfg = _with_lqr(paper, design="robust")
    cfg = cfg.model_copy(update={"controller": cfg.controller.model_copy(update={"model": other})})
    assert not np.allclose(LqrController(cfg).K, k, rtol=1e-4)


@pytest.mark.parametrize("field, value", [("robust_spread", 0.0), ("robust_spread", 0.5), ("robust_gain_bound", 0.5)])
def test_robust_settings_are_validated(field: str, value: float) -> None:
    with pytest.raises(ValidationError):
        LqrWeights.model_validate({field: value})


@pytest.mark.parametrize("bad", [["--starts", "0"], ["--start-seed", "-1"]])
def test_evidence_levels_refuses_bad_counts(bad: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    from acrobot_hil.control.evidence import main

    assert main(["levels", *bad]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1
