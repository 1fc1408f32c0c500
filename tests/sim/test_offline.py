"""Offline simulator: sampling, zero-order hold, delay, quantisation, saturation, disturbances."""

from __future__ import annotations

import math

import pytest

from acrobot_hil.config import AcrobotConfig, parse_config
from acrobot_hil.control.base import Controller
from acrobot_hil.dynamics import AcrobotModel, JointState, advance
from acrobot_hil.sim import is_upright, simulate, tip_force_at


class Recording(Controller):
    """Constant torque; remembers what it saw and when."""

    def __init__(self, tau: float = 0.0) -> None:
        self.tau = tau
        self.seen: list[tuple[float, JointState]] = []

    def torque(self, state: JointState, t: float) -> float:
        self.seen.append((t, state))
        return self.tau

    def reset(self) -> None:
        self.seen.clear()


def cfg_with(**sim: object) -> AcrobotConfig:
    """The perfect twin: these tests pin the simulator's own timing against references on ``cfg.plant``."""
    return parse_config(
        {
            "sim": {"duration": 0.05, "step": 1e-4, "control_rate": 1000.0, **sim},
            "emulator": {"twin": {"kind": "perfect"}},
        }
    )


def test_controller_sampled_at_control_rate_with_zero_order_hold() -> None:
    cfg = cfg_with(initial={"theta_p_deg": 5.0})
    ctl = Recording(tau=3.0)
    res = simulate(cfg, ctl)
    times = [t for t, _ in ctl.seen]
    assert times == pytest.approx([k * 1e-3 for k in range(50)])
    # Independent reference: hold 3 N·m for 50 ms with the same RK4 step.
    ref = advance(AcrobotModel.from_params(cfg.plant), JointState(math.radians(5.0), 0, 0, 0), 3.0, 0.05, 1e-4)
    assert res.final == pytest.approx(ref, abs=1e-12)


def test_measurement_delay_shifts_what_the_controller_sees() -> None:
    init = {"theta_p_deg": 20.0}
    undelayed = Recording()
    simulate(cfg_with(initial=init), undelayed)
    delayed = Recording()
    simulate(cfg_with(initial=init, measurement_delay=0.003), delayed)
    for k in range(3, 50):
        assert delayed.seen[k][1] == pytest.approx(undelayed.seen[k - 3][1], abs=1e-12)
    assert delayed.seen[0][1] == undelayed.seen[0][1]


def test_encoder_quantisation_rounds_angles_to_counts() -> None:
    counts = 4096
    ctl = Recording()
    simulate(cfg_with(initial={"theta_p": 0.1234567}, encoder_counts_per_rev=counts), ctl)
    q = 2 * math.pi / counts
    for _, s in ctl.seen:
        assert s.theta_p / q == pytest.approx(round(s.theta_p / q), abs=1e-9)
    assert abs(ctl.seen[0][1].theta_p - 0.1234567) <= q / 2


def test_noise_is_seeded_and_reproducible() -> None:
    a, b, c = Recording(), Recording(), Recording()
    simulate(cfg_with(velocity_noise_std=0.05, seed=7), a)
    simulate(cfg_with(velocity_noise_std=0.05, seed=7), b)
    simulate(cfg_with(velocity_noise_std=0.05, seed=8), c)
    assert [s for _, s in a.seen] == [s for _, s in b.seen]
    assert [s for _, s in a.seen] != [s for _, s in c.seen]


def test_torque_saturation_clamps_to_the_limit() -> None:
    cfg = parse_config({"limits": {"torque": 20.0}, "sim": {"duration": 0.01}})
    res = simulate(cfg, Recording(tau=1e4))
    assert res.peak_torque == pytest.approx(20.0)
    assert {s.tau_a for s in res.samples} == {20.0}
    assert {s.tau_raw for s in res.samples} == {1e4}


def test_upright_equilibrium_is_kept_and_a_push_tips_it_over() -> None:
    still = simulate(cfg_with(duration=1.0), Recording())
    assert still.converged and still.settling_time == 0.0
    pushed = simulate(cfg_with(duration=3.0, disturbances=[{"t_start": 0.0, "t_end": 1.0, "fx": 5.0}]), Recording())
    assert not pushed.converged
    assert abs(pushed.final.theta_p) > math.radians(30)


def test_tip_force_schedule_is_half_open_and_additive() -> None:
    cfg = cfg_with(disturbances=[{"t_start": 1, "t_end": 2, "fx": 1}, {"t_start": 1.5, "t_end": 3, "fy": 2}])
    sched = cfg.sim.disturbances
    assert tip_force_at(sched, 0.999) == (0.0, 0.0)
    assert tip_force_at(sched, 1.0) == (1.0, 0.0)
    assert tip_force_at(sched, 1.7) == (1.0, 2.0)
    assert tip_force_at(sched, 2.0) == (0.0, 2.0)


def test_upright_check_wraps_theta_p_but_not_theta_a() -> None:
    assert is_upright(JointState(2 * math.pi, 0.0, 0.0, 0.0))  # the base link over the top: upright again
    assert not is_upright(JointState(0.0, 2 * math.pi, 0.0, 0.0))  # a full elbow turn is a failure
    assert not is_upright(JointState(0.0, math.radians(3), 0.0, 0.0))
    assert not is_upright(JointState(0.0, 0.0, 0.0, 0.2))


def test_runaway_spin_stops_early_as_diverged() -> None:
    res = simulate(cfg_with(duration=30.0), Recording(tau=400.0), divergence_angle=20.0)
    assert res.diverged and not res.converged
    assert res.samples[-1].t < 30.0
