"""``lqr.gain_factors`` and the scenario design that writes them (control.scenario_gain)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError

from acrobot_hil.config import AcrobotConfig
from acrobot_hil.config.loader import load_config
from acrobot_hil.config.models import LqrWeights
from acrobot_hil.control.lqr import LqrController
from acrobot_hil.control.robust_gain import closed_loop
from acrobot_hil.control.scenario_gain import Scenarios, config_text, design, lqr_gains, main, scenarios
from acrobot_hil.robustness.study import Level, run_study

DT = 1e-3
SHIPPED = Path("configs/scenario-150.yaml")


@pytest.fixture(scope="module")
def shipped() -> AcrobotConfig:
    return load_config(SHIPPED)


@pytest.fixture(scope="module")
def exact() -> AcrobotConfig:
    cfg = load_config("configs/evidence-150.yaml")
    return cfg.model_copy(update={"controller": cfg.controller.model_copy(update={"kind": "lqr"})})


def _factors(cfg: AcrobotConfig) -> np.ndarray:
    f = cfg.controller.lqr.gain_factors
    assert f is not None
    return np.asarray(f, dtype=float)


def test_shipped_config_is_the_evidence_config_with_factors(shipped: AcrobotConfig, exact: AcrobotConfig) -> None:
    assert shipped.controller.kind == "lqr" and shipped.estimator.kind == "none"
    assert shipped.plant == exact.plant and shipped.limits == exact.limits
    f = _factors(shipped)
    # Not the LQR: the design moved every gain (measured 1.123, 1.117, 0.985, 0.962).
    assert np.all(np.abs(f - 1.0) > 0.005)


def test_gain_factors_multiply_the_lqr_gain_of_the_controller_model(
    shipped: AcrobotConfig, exact: AcrobotConfig
) -> None:
    f = _factors(shipped)
    np.testing.assert_allclose(LqrController(shipped).K[0], LqrController(exact).K[0] * f, rtol=1e-12)
    # The rule follows the model the controller is given (the study's levels scale it).
    other = shipped.plant.scaled(l_p=0.97)
    scaled = shipped.model_copy(update={"controller": shipped.controller.model_copy(update={"model": other})})
    k_lqr = lqr_gains(shipped, [other])[0]
    np.testing.assert_allclose(LqrController(scaled).K[0], k_lqr * f, rtol=1e-12)
    assert not np.allclose(LqrController(scaled).K[0], LqrController(shipped).K[0], rtol=1e-3)


@pytest.mark.parametrize(
    "bad", [(1.0, 1.0, 1.0), (1.0, 0.0, 1.0, 1.0), (1.0, -1.0, 1.0, 1.0), (1.0, math.nan, 1.0, 1.0)]
)
def test_gain_factors_are_validated(bad: tuple[float, ...]) -> None:
    with pytest.raises(ValidationError):
        LqrWeights.model_validate({"gain_factors": list(bad)})


def test_linearised_loop_is_stable_on_every_study_level_to_3_percent(shipped: AcrobotConfig) -> None:
    # The study scales the MODEL by f with the plant nominal; the law is the factors on that model's LQR gain.
    f = _factors(shipped)
    plant = shipped.plant
    worst = -math.inf
    for name in ("m_p", "m_a", "l_p", "l_a"):
        for s in (0.97, 0.98, 0.99, 1.01, 1.02, 1.03):
            model = plant.scaled(**{name: s})
            k = lqr_gains(shipped, [model]) * f[None, :]
            phi, _, _ = closed_loop(model, plant, k, DT)
            abscissa = math.log(float(np.max(np.abs(np.linalg.eigvals(phi))))) / DT
            worst = max(worst, abscissa)
            assert abscissa < -0.3, (name, s, abscissa)
    assert math.isfinite(worst)


def test_shipped_factors_keep_study_starts_the_nominal_lqr_loses(shipped: AcrobotConfig, exact: AcrobotConfig) -> None:
    # The study's own level l_p × 0.97 and l_a × 1.03, seed 0 (exact state, 10 s, 150 N·m): measured nominal
    # LQR 4/8 and 4/8, the scenario factors 8/8 and 8/8 (stage 1 alone: 7/8 and 7/8).
    levels = [
        Level("l_p", 0.97, "× nominal", model_scale={"l_p": 0.97}),
        Level("l_a", 1.03, "", model_scale={"l_a": 1.03}),
    ]
    base = run_study(exact, "lqr", levels=levels, seed=0).success
    ours = run_study(shipped, "lqr", levels=levels, seed=0).success
    assert base.sum(axis=1).tolist() == [4, 4]
    assert ours.sum(axis=1).tolist() == [8, 8]
    assert np.all(ours | ~base)  # every start the LQR keeps is kept


def _small_set(cfg: AcrobotConfig) -> Scenarios:
    # Two hard training models, 4 starts from a training seed (3: not the study's 0 or 1), 2 s: measured, the
    # LQR loses 4 of these 8 (falls within 1 s) and five Nelder–Mead iterations from it find factors that lose 0.
    m = cfg.controller_model
    return scenarios(m, seeds=(3,), starts=4, models=[m.scaled(l_p=0.97), m.scaled(l_a=1.03)])


SMALL = {"maxiter": 5, "horizon": 2.0, "step": 0.02}


@pytest.fixture(scope="module")
def small(exact: AcrobotConfig) -> tuple[np.ndarray, dict[str, float]]:
    return design(exact, sc=_small_set(exact), **SMALL)  # type: ignore[arg-type]


def test_design_keeps_training_starts_the_lqr_loses(small: tuple[np.ndarray, dict[str, float]]) -> None:
    factors, summary = small
    assert summary["cases"] == 8
    assert summary["lost_start"] == 4  # the LQR (factors 1) loses half of these
    assert summary["lost"] <= 1
    assert summary["cost"] < summary["cost_start"]
    assert not np.allclose(factors, 1.0)


def test_design_is_deterministic(exact: AcrobotConfig, small: tuple[np.ndarray, dict[str, float]]) -> None:
    again, summary = design(exact, sc=_small_set(exact), **SMALL)  # type: ignore[arg-type]
    assert again.tolist() == small[0].tolist()
    assert summary["cost"] == small[1]["cost"]


def test_training_set_avoids_the_study_seeds(exact: AcrobotConfig) -> None:
    from acrobot_hil.robustness.study import seeded_starts

    sc = scenarios(exact.controller_model)
    train = set(np.round(np.asarray(sc.start.theta_p), 12).tolist())
    for seed in (0, 1):
        test = set(
            np.round(np.asarray(seeded_starts(8, seed, math.radians(0.5), math.radians(1.0)).theta_p), 12).tolist()
        )
        assert not (train & test)
    assert len(sc.models) == len(sc.start.theta_p) == 41 * 8
    # Stage 2 adds the box's four corners to every model's starts.
    with_corners = scenarios(exact.controller_model, corners=True)
    assert len(with_corners.models) == 41 * 12
    assert np.allclose(np.abs(with_corners.start.theta_p[8:12]), math.radians(0.5))


@pytest.mark.parametrize(
    "argv",
    [
        ["--config", "no/such.yaml", "--out", "x.yaml"],
        ["--config", "configs/evidence-150.yaml", "--out", "x.yaml", "--maxiter", "0"],
    ],
)
def test_cli_refuses_bad_input(argv: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = [str(tmp_path / a) if a == "x.yaml" else a for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1
    assert not (tmp_path / "x.yaml").exists()


def test_cli_refuses_a_robust_design(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    src = tmp_path / "robust.yaml"
    src.write_text("controller:\n  kind: lqr\n  lqr:\n    design: robust\n", encoding="utf-8")
    assert main(["--config", str(src), "--out", str(tmp_path / "out.yaml")]) == 2
    assert capsys.readouterr().err.startswith("error: ")


def test_shipped_config_is_what_the_module_writes(shipped: AcrobotConfig) -> None:
    import yaml

    from acrobot_hil.config.loader import parse_config_text

    src = "configs/evidence-150.yaml"
    text = SHIPPED.read_text(encoding="utf-8")
    note = text.splitlines()[1].split(": ", 1)[1]
    base = yaml.safe_load(Path(src).read_text(encoding="utf-8"))
    written = config_text(base, src, list(_factors(shipped)), note)
    assert written == text
    cfg = parse_config_text(written, "written")
    assert cfg.controller.kind == "lqr" and cfg.controller.lqr.gain_factors == shipped.controller.lqr.gain_factors


def test_a_kept_case_with_a_large_swing_is_not_counted_lost(shipped: AcrobotConfig) -> None:
    from acrobot_hil.control.scenario_gain import BOX, case_cost, rollout
    from acrobot_hil.dynamics import JointState

    # The box's corner (+0.5°, +1°) on the exact model: measured, the LQR falls from it (even without a torque
    # limit) and the scenario law keeps it with a 50° elbow swing, so its cost exceeds a lost case's 30.
    start = JointState(np.array([BOX[0]] * 2), np.array([BOX[1]] * 2), np.zeros(2), np.zeros(2))
    k = lqr_gains(shipped, [shipped.controller_model] * 2) * np.array([[1.0] * 4, list(_factors(shipped))])
    res = rollout(shipped, k, start, horizon=10.0)
    cost, lost = case_cost(res)
    assert lost.tolist() == [True, False]
    assert cost[1] > 30.0 and math.degrees(float(np.max(np.abs(res.trajectory[:, 1, 1])))) > 30.0
