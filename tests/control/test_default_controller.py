"""The default controller as shipped (configs/paper.yaml: kapitza behind the Kalman stage) on realistic plants.

Offline, through ``sim.offline.simulate``: the closed-loop core's true plant (``config.emulator.true_plant``: the
realistic twin unless said otherwise) with the drive's quantised, differenced velocity and the motor's lag and
ripple, the controller built on the NOMINAL model. Convergence is checked here from the raw true trajectory
(twin-spec part 3: over the last second |θ_p|, |θ_a unwrapped| ≤ 2°, rates ≤ 0.1 rad/s), not from the
simulator's own verdict.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from acrobot_hil.config.loader import load_config
from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.control import make_controller
from acrobot_hil.estimation import EstimatedController
from acrobot_hil.sim.offline import SimResult, simulate

ANGLE = math.radians(2.0)
RATE = 0.1


@pytest.fixture(scope="module")
def paper() -> AcrobotConfig:
    return load_config("configs/paper.yaml")


def last_second(res: SimResult) -> dict[str, float]:
    a = res.arrays()
    tail = a["t"] >= a["t"][-1] - 1.0
    wrapped_p = np.remainder(a["theta_p"][tail] + math.pi, 2.0 * math.pi) - math.pi
    return {
        "theta_p": float(np.max(np.abs(wrapped_p))),
        "theta_a": float(np.max(np.abs(a["theta_a"][tail]))),  # unwrapped: a full elbow turn fails
        "omega_p": float(np.max(np.abs(a["omega_p"][tail]))),
        "omega_a": float(np.max(np.abs(a["omega_a"][tail]))),
        "duration": float(a["t"][-1]),
    }


def assert_converged(res: SimResult, cfg: AcrobotConfig) -> None:
    m = last_second(res)
    assert m["duration"] >= cfg.sim.duration - 2.0 / cfg.sim.control_rate, m  # ran to the end, did not fall
    assert m["theta_p"] <= ANGLE and m["theta_a"] <= ANGLE, m
    assert m["omega_p"] <= RATE and m["omega_a"] <= RATE, m


def with_scale(cfg: AcrobotConfig, l_p: float, l_a: float, m_p: float, m_a: float) -> AcrobotConfig:
    twin = cfg.emulator.twin
    scale = twin.scale.model_copy(update={"l_p": l_p, "l_a": l_a, "m_p": m_p, "m_a": m_a})
    emu = cfg.emulator.model_copy(update={"twin": twin.model_copy(update={"scale": scale})})
    return cfg.model_copy(update={"emulator": emu})


def test_the_default_is_kapitza_on_the_estimate_against_the_realistic_twin(paper: AcrobotConfig) -> None:
    assert paper.controller.kind == "kapitza" and paper.estimator.kind == "kalman"
    assert paper.emulator.plant is None and paper.emulator.twin.kind == "realistic"
    assert paper.controller.kapitza.posture.derived
    assert isinstance(make_controller(paper.controller.kind, paper), EstimatedController)


@pytest.mark.slow
def test_default_run_converges_on_the_realistic_twin_from_fig3(paper: AcrobotConfig) -> None:
    res = simulate(paper, make_controller(paper.controller.kind, paper))
    # The controller did see the drive's differenced velocity, not the true one (so the test is about the twin).
    a = res.samples
    assert max(abs(s.measured.omega_a - s.true.omega_a) for s in a[100:]) > 0.01
    assert_converged(res, paper)
    assert res.peak_torque < paper.limits.torque  # never leaned on the clamp


# The corners of ±1 % where l_p is long and l_a short are the hardest (the pole–zero gap of `margins` is
# smallest there); the opposite corner for contrast. Friction, CoM offset, inertias and rotor: the twin's,
# none of it in the controller's model.
CORNERS = [
    (1.01, 0.99, 0.99, 0.99),
    (1.01, 0.99, 1.01, 0.99),
    (1.01, 0.99, 1.01, 1.01),
    (1.01, 0.99, 0.99, 1.01),
    (0.99, 1.01, 1.01, 1.01),
]


@pytest.mark.slow
@pytest.mark.parametrize("scale", CORNERS, ids=lambda s: "-".join(f"{v:g}" for v in s))
def test_default_run_converges_on_plants_one_percent_off(paper: AcrobotConfig, scale: tuple[float, ...]) -> None:
    cfg = with_scale(paper, *scale)
    res = simulate(cfg, make_controller(cfg.controller.kind, cfg))
    assert_converged(res, cfg)
