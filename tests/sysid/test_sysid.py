"""System identification: the regressor against the model, and recovery of seeded hidden plants."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from acrobot_hil.config import AcrobotConfig
from acrobot_hil.config.loader import load_config
from acrobot_hil.config.models import Friction, PlantParams
from acrobot_hil.dynamics import AcrobotModel, JointState, accelerations, rk4_step
from acrobot_hil.sim.offline import simulate
from acrobot_hil.sysid import ExcitationSettings, IdentificationError, MultisineExcitation, Record, identify
from acrobot_hil.sysid.fit import fit_base, physical_vector, plant_from_base, regression
from acrobot_hil.sysid.regressor import base_parameters, momentum_rows, rate_rows
from acrobot_hil.sysid.validate import plot_replay, replay

COUNTS = 131072  # a 17-bit encoder, quantising the angles the fit sees


@pytest.fixture(scope="module")
def paper() -> AcrobotConfig:
    return load_config("configs/paper.yaml")


def hidden_plant(nominal: PlantParams, seed: int) -> PlantParams:
    """±20 % on each of m_p, m_a, l_p, l_a, and friction at both joints (seeded)."""
    rng = np.random.default_rng(seed)
    f = {k: float(rng.uniform(0.8, 1.2)) for k in ("m_p", "m_a", "l_p", "l_a")}
    fr = Friction(
        viscous_p=float(rng.uniform(0.02, 0.1)),
        viscous_a=float(rng.uniform(0.05, 0.2)),
        coulomb_p=float(rng.uniform(0.1, 0.4)),
        coulomb_a=float(rng.uniform(0.2, 0.6)),
        coulomb_smoothing=0.01,
    )
    return nominal.scaled(**f).model_copy(update={"friction": fr})


def experiment(cfg: AcrobotConfig, plant: PlantParams, settings: ExcitationSettings, duration: float) -> Record:
    """The sysid experiment offline: hanging at rest, the multisine, quantised angles, applied torque."""
    sim = cfg.sim.model_copy(
        update={
            "duration": duration,
            "step": 1e-3,
            "control_rate": 1000.0,
            "initial": cfg.sim.initial.model_copy(
                update={"theta_p": math.pi, "theta_a": 0.0, "omega_p": 0.0, "omega_a": 0.0}
            ),
            "encoder_counts_per_rev": COUNTS,
            "disturbances": [],
            "torque_saturation": False,
        }
    )
    # The hidden plant is the TRUE plant (emulator.plant), not the realistic twin built from it.
    emulator = cfg.emulator.model_copy(update={"plant": plant})
    res = simulate(
        cfg.model_copy(update={"plant": plant, "sim": sim, "emulator": emulator}),
        MultisineExcitation(settings),
        divergence_angle=1e9,
    )
    col = lambda f: np.array([f(s) for s in res.samples])  # noqa: E731
    return Record(
        col(lambda s: s.t), col(lambda s: s.measured.theta_p), col(lambda s: s.measured.theta_a), col(lambda s: s.tau_a)
    )


def test_momentum_form_matches_the_models_accelerations(paper: AcrobotConfig) -> None:
    """d/dt (Φ π) along the model's own motion equals Ψ π + (0, τ): a second derivation of the same physics."""
    plant = hidden_plant(paper.plant, 7).model_copy(update={"rotor_inertia": 0.002, "gear_ratio": 6.0})
    m = AcrobotModel.from_params(plant)
    pi = base_parameters(m)
    rng = np.random.default_rng(0)
    h = 1e-5
    for _ in range(20):
        s = JointState(*rng.uniform(-3.0, 3.0, 2), *rng.uniform(-4.0, 4.0, 2))
        tau = float(rng.uniform(-20.0, 20.0))

        def momentum(x: JointState) -> np.ndarray:
            rp, ra = momentum_rows(x.theta_a, x.omega_p, x.omega_a)
            return np.array([np.dot(rp, pi), np.dot(ra, pi)])

        dp = (momentum(rk4_step(m, s, tau, h)) - momentum(rk4_step(m, s, tau, -h))) / (2.0 * h)
        qp, qa = rate_rows(*s, plant.g, plant.friction.coulomb_smoothing)
        np.testing.assert_allclose(dp, [np.dot(qp, pi), np.dot(qa, pi) + tau], rtol=1e-6, atol=1e-6)
        assert accelerations(m, *s, tau) is not None


@pytest.mark.parametrize(
    "plant",
    [
        PlantParams(),
        PlantParams(com_p=0.6, com_a=0.4),
        PlantParams(rotor_inertia=0.003, gear_ratio=8.0),
    ],
    ids=["point-mass", "com-offsets", "geared-rotor"],
)
def test_plant_from_base_reproduces_the_base_parameters(plant: PlantParams) -> None:
    pi = base_parameters(AcrobotModel.from_params(plant))
    back = plant_from_base(pi, plant)
    np.testing.assert_allclose(base_parameters(AcrobotModel.from_params(back)), pi, rtol=1e-10, atol=1e-12)
    if plant.com_p is None and plant.com_a is None:
        np.testing.assert_allclose(physical_vector(back)[:4], physical_vector(plant)[:4], rtol=1e-10)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_identification_recovers_seeded_hidden_plants(paper: AcrobotConfig, seed: int, tmp_path: Path) -> None:
    truth = hidden_plant(paper.plant, seed)
    rec = experiment(paper, truth, ExcitationSettings(amplitude=20.0, seed=seed), duration=24.0)
    result = identify([rec], paper.plant)
    got, want = physical_vector(result.plant), physical_vector(truth)
    rel = np.abs(got[:4] / want[:4] - 1.0)
    assert rel.max() < 0.01, dict(zip(("m_p", "m_a", "l_p", "l_a"), rel, strict=True))
    # Friction, stated tolerance: viscous within 0.01 N·m·s/rad (the base's is the least excited term),
    # Coulomb within 10 %.
    np.testing.assert_allclose(got[8:10], want[8:10], rtol=0.0, atol=0.01)
    np.testing.assert_allclose(got[10:], want[10:], rtol=0.10)
    # The standard errors are honest: the truth lies within 4 σ of each of the four.
    assert np.all(np.abs(got[:4] - want[:4]) <= 4.0 * result.physical_se[:4] + 1e-6)
    # Validation separates a right model from a wrong one: the nominal model replays the held-out data worse.
    _, held = rec.split(0.75)
    nominal = replay(paper.plant, held)
    assert max(result.replay.rms) < 0.5 * max(nominal.rms)
    png = tmp_path / "replay.png"
    plot_replay(result.replay, png, "held-out")
    assert png.stat().st_size > 10_000
    assert any("condition number" in line for line in result.lines())


def test_poor_excitation_is_refused(paper: AcrobotConfig) -> None:
    rec = experiment(paper, paper.plant, ExcitationSettings(amplitude=1e-6, spring=0.0, damping=0.0), duration=4.0)
    with pytest.raises(IdentificationError, match="excitation too poor"):
        fit_base(regression([rec], window_s=0.4, g=9.81, coulomb_eps=1e-3))


def test_bad_records_are_one_line_errors() -> None:
    t = np.arange(100) * 1e-3
    z = np.zeros(100)
    with pytest.raises(IdentificationError, match="non-finite"):
        Record(t, z.copy(), np.where(t > 0.05, np.nan, 0.0), z)
    with pytest.raises(IdentificationError, match="uniformly"):
        Record(t**2, z, z, z)
    with pytest.raises(IdentificationError, match="samples"):
        Record(t, z[:50], z, z)


def test_excitation_is_bounded_and_seeded() -> None:
    s = ExcitationSettings(amplitude=15.0, seed=4)
    a, b = MultisineExcitation(s), MultisineExcitation(s)
    other = MultisineExcitation(s.model_copy(update={"seed": 5}))
    ts = np.linspace(0.0, 60.0, 6001)
    sig = np.array([a.signal(t) for t in ts])
    assert np.abs(sig).max() <= 15.0 * 1.05  # the peak is scaled to the amplitude
    assert np.array_equal(sig, [b.signal(t) for t in ts])
    assert not np.allclose(sig, [other.signal(t) for t in ts])
    rng = np.random.default_rng(1)
    for _ in range(200):
        x = JointState(*rng.uniform(-10, 10, 4))
        assert abs(a.torque(x, float(rng.uniform(0, 60)))) <= a._bound
