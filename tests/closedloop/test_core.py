"""The closed-loop core: one plant step for floats and batches; ``sim`` on the true plant with the firmware's
sensing; one success criterion with the active angle UNWRAPPED."""

from __future__ import annotations

import math

import numpy as np
import pytest

from acrobot_hil.closedloop.actuation import Actuator
from acrobot_hil.closedloop.core import PlantStep, Sensor, SensorSpec, sensor_spec
from acrobot_hil.closedloop.success import Settling, converged, is_upright
from acrobot_hil.config import parse_config
from acrobot_hil.config.emulator import true_plant
from acrobot_hil.config.models import AcrobotConfig, TipForce
from acrobot_hil.control import make_controller
from acrobot_hil.control.base import Controller
from acrobot_hil.dynamics import AcrobotModel, JointState, advance
from acrobot_hil.sim import simulate
from acrobot_hil.sim.batch import BatchSettings, Outcome, simulate_batch


class Constant(Controller):
    def __init__(self, tau: float = 0.0) -> None:
        self.tau = tau
        self.seen: list[JointState] = []

    def torque(self, state: JointState, t: float) -> float:
        self.seen.append(state)
        return self.tau

    def reset(self) -> None:
        self.seen.clear()


def _gain_law(s: JointState) -> object:
    # A fixed linear law: the same arithmetic on floats and arrays.
    return 300.0 * s.theta_p + 60.0 * s.theta_a + 80.0 * s.omega_p + 20.0 * s.omega_a


def test_one_core_serves_a_float_run_and_a_batch() -> None:
    """A batch of cases through Sensor/Actuator/PlantStep with xp=numpy equals each case run with floats.

    The sensor and actuator are bit for bit; the RK4 stages call numpy's tanh/sin in the batch and libm's
    for floats, which differ in the last bit on some hosts, so states are compared to 1e-9."""
    cfg = parse_config({})
    plant = true_plant(cfg)  # the realistic twin: friction, rotor, distributed inertia
    model = AcrobotModel.from_params(plant)
    h, sub, periods, n = 2.5e-4, 4, 300, 4
    spec_kw = {"velocity_sample_steps": 4, "velocity_filter_tau": 1e-3}
    push = (TipForce(t_start=0.02, t_end=0.1, fx=3.0),)
    rng = np.random.default_rng(3)
    init = JointState(rng.uniform(-0.02, 0.02, n), rng.uniform(-0.02, 0.02, n), np.zeros(n), np.zeros(n))

    def run(xp_batch: bool, i: int = 0) -> tuple[list[JointState], list[JointState]]:
        xp = np if xp_batch else math
        s0 = init if xp_batch else JointState(*(float(v[i]) for v in init))
        spec = SensorSpec(counts_p=65536, counts_a=131072, difference_velocity=True, **spec_kw)  # type: ignore[arg-type]
        sensor = Sensor(spec, h, xp=xp)
        act = Actuator(limit=40.0, lag_time_constant=2e-4, substep=h, initial=np.zeros(n) if xp_batch else 0.0, xp=xp)
        step = PlantStep(model, h, disturbances=push, xp=xp)
        state = s0
        seen: list[JointState] = []
        states: list[JointState] = []
        sensor.observe(0, state)
        for k in range(periods):
            m = sensor.read()
            seen.append(m)
            act.command(-_gain_law(m))  # type: ignore[operator]
            state = step.period(state, act, sensor, [k * sub * h + j * h for j in range(sub)], k * sub)
            states.append(state)
        return seen, states

    b_seen, b_states = run(True)
    for i in range(n):
        seen, states = run(False, i)
        got = np.array([[float(v[i]) for v in s] for s in b_states])
        np.testing.assert_allclose(got, np.array(states), rtol=1e-9, atol=1e-12)
        # What the controller saw: counts and count differences, identical unless a state crossed a count
        # boundary within the 1e-12 above (not with these seeds).
        assert [[float(v[i]) for v in s] for s in b_seen] == [list(s) for s in seen]
    assert abs(float(b_states[-1].theta_p[0])) > 1e-4  # the law and the push really moved it


def test_sim_runs_the_true_plant_not_the_model() -> None:
    """With the motor made ideal, ``sim`` under constant torque is RK4 on ``true_plant(cfg)`` exactly."""
    cfg = parse_config(
        {
            "sim": {"duration": 0.05, "step": 1e-4, "initial": {"theta_p_deg": 5.0}},
            "emulator": {"motor": {"torque_time_constant": 0.0, "ripple_fraction": 0.0}},
        }
    )
    res = simulate(cfg, Constant(3.0))
    s0 = JointState(math.radians(5.0), 0.0, 0.0, 0.0)
    twin = advance(AcrobotModel.from_params(true_plant(cfg)), s0, 3.0, 0.05, 1e-4)
    model = advance(AcrobotModel.from_params(cfg.plant), s0, 3.0, 0.05, 1e-4)
    assert res.final == pytest.approx(twin, abs=1e-12)
    assert max(abs(a - b) for a, b in zip(res.final, model, strict=True)) > 1e-6


def test_sim_sees_the_firmware_velocity_not_the_true_one() -> None:
    cfg = parse_config(
        {
            "sim": {"duration": 0.3, "step": 1e-4, "initial": {"theta_p_deg": 5.0}},
            "emulator": {"sensing": {"velocity_filter_tau": 0.0}},
        }
    )
    ctl = Constant(0.0)
    res = simulate(cfg, ctl)
    q_p, q_a = 2 * math.pi / 65536, 2 * math.pi / 131072
    step_p, step_a = q_p / 1e-3, q_a / 1e-3  # one count per 1 ms sample: 0.096 and 0.048 rad/s
    for smp in res.samples[1:]:
        m = smp.measured
        assert m.theta_p / q_p == pytest.approx(round(m.theta_p / q_p), abs=1e-9)
        assert m.theta_a / q_a == pytest.approx(round(m.theta_a / q_a), abs=1e-9)
        assert m.omega_p / step_p == pytest.approx(round(m.omega_p / step_p), abs=1e-6)
        assert m.omega_a / step_a == pytest.approx(round(m.omega_a / step_a), abs=1e-6)
    true_w = np.array([s.true.omega_p for s in res.samples])
    seen_w = np.array([s.measured.omega_p for s in res.samples])
    assert not np.any(seen_w[1:] == true_w[1:])
    assert abs(true_w[-1]) > 0.1 and abs(seen_w[-1] - true_w[-1]) < 2 * step_p  # it follows the fall


def test_perfect_twin_keeps_exact_sensing() -> None:
    cfg = parse_config({"sim": {"duration": 0.02}, "emulator": {"twin": {"kind": "perfect"}}})
    spec = sensor_spec(cfg, cfg.sim.step)
    assert not spec.quantised and not spec.difference_velocity
    ctl = Constant(1.0)
    res = simulate(cfg, ctl)
    assert all(s.measured == s.true for s in res.samples)


def test_velocity_sample_time_must_be_whole_steps() -> None:
    cfg = parse_config({})  # the config itself refuses such a pair (config.emulator); the core checks again
    with pytest.raises(ValueError, match="whole number"):
        sensor_spec(cfg, 3e-4)


# -- success criterion ---------------------------------------------------------------------------------------


def _perfect(**sim: object) -> AcrobotConfig:
    return parse_config({"sim": {"step": 1e-3, **sim}, "emulator": {"twin": {"kind": "perfect"}}})


def test_a_full_elbow_turn_is_not_converged_in_sim_or_batch() -> None:
    """Resting at θ_a = 2π (one full elbow turn from upright) is physically the upright, and modulo-2π checks
    (the push sweep's, before) call it converged; a rig's elbow has wound its cable: not converged."""
    cfg = _perfect(duration=2.0, initial={"theta_a": 2 * math.pi})
    res = simulate(cfg, Constant(0.0))
    assert abs(res.final.theta_a - 2 * math.pi) < 1e-6 and abs(res.final.theta_p) < 1e-9  # it stayed there
    assert not res.converged
    up = simulate(_perfect(duration=2.0), Constant(0.0))
    assert up.converged  # the same run one turn back is

    st = BatchSettings(duration=2.0, step=1e-3)
    init = JointState(np.zeros(2), np.array([0.0, 2 * math.pi]), np.zeros(2), np.zeros(2))
    out = simulate_batch(cfg.plant, lambda: make_controller("none", cfg), init, st)
    assert out.outcome.tolist() == [Outcome.CONVERGED, Outcome.DIVERGED]


def test_a_trajectory_that_turns_the_elbow_over_and_settles_at_two_pi_is_not_converged() -> None:
    t = np.arange(0.0, 4.0, 1e-3)
    # θ_a: 0 → 2π over the first 2 s (a full revolution), then at rest at 2π for 2 s.
    ta = np.where(t < 2.0, math.pi * (1 - np.cos(math.pi * t / 2.0)), 2 * math.pi)
    wa = np.where(t < 2.0, math.pi**2 / 2.0 * np.sin(math.pi * t / 2.0), 0.0)
    tr = Settling()
    for k in range(len(t)):
        tr.update(float(t[k]), JointState(0.0, float(ta[k]), 0.0, float(wa[k])))
    final = JointState(0.0, float(ta[-1]), 0.0, 0.0)
    assert not tr.converged(4.0, final)
    # The same motion judged modulo 2π (the old check) would have passed: the test can tell them apart.
    assert converged(JointState(0.0, float(ta[-1]) - 2 * math.pi, 0.0, 0.0), 2.0, 4.0)


def test_upright_must_hold_over_the_last_second() -> None:
    still = JointState(0.0, 0.0, 0.0, 0.0)
    assert converged(still, 0.0, 10.0) and converged(still, 9.0, 10.0)
    assert not converged(still, 9.5, 10.0)  # inside for only the last half second
    assert not converged(still, None, 10.0)
    assert converged(still, 0.0, 0.5)  # a run shorter than the window: inside all along
    arr = converged(JointState(*np.zeros((4, 3))), np.array([0.0, 9.5, np.nan]), 10.0)
    assert arr.tolist() == [True, False, False]
    assert not is_upright(JointState(0.0, math.radians(2.5), 0.0, 0.0))
    assert not is_upright(JointState(0.0, 0.0, 0.11, 0.0))
