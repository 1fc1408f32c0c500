"""Actuation pipeline: non-finite, saturation, noise, command delay, hold, motor lag, ripple; scalar = batch."""

from __future__ import annotations

import math

import numpy as np
import pytest

from acrobot_hil.closedloop.actuation import Actuator, MotorLag, finite_or_zero, lag_gain, ripple, saturate


def test_saturation_and_non_finite_commands() -> None:
    assert saturate(500.0, 150.0) == 150.0
    assert saturate(-500.0, 150.0) == -150.0
    assert saturate(3.0, math.inf) == 3.0
    assert saturate(np.array([500.0, -2.0]), np.array([150.0, 1.0]), np).tolist() == [150.0, -1.0]
    assert finite_or_zero(math.nan) == 0.0 and finite_or_zero(math.inf) == 0.0 and finite_or_zero(2.5) == 2.5
    assert finite_or_zero(np.array([math.nan, -math.inf, 2.5]), np).tolist() == [0.0, 0.0, 2.5]


def test_motor_lag_is_the_exact_first_order_step_response() -> None:
    tau, h = 2e-4, 1e-4
    lag = MotorLag(tau, h)
    for k in range(1, 30):
        assert lag.update(10.0) == pytest.approx(10.0 * (1.0 - math.exp(-k * h / tau)), rel=1e-12)
    ideal = MotorLag(0.0, h)
    assert ideal.ideal and ideal.update(7.0) == 7.0
    with pytest.raises(ValueError, match="time constant"):
        lag_gain(h, -1.0)


def test_ripple_is_multiplicative_in_the_rotor_angle() -> None:
    n = 60
    quarter = math.pi / 2 / n  # sin(n θ) = 1
    assert ripple(100.0, quarter, 0.01, n) == pytest.approx(101.0, rel=1e-12)
    assert ripple(100.0, -quarter, 0.01, n) == pytest.approx(99.0, rel=1e-12)
    assert ripple(100.0, 0.3, 0.0, n) == 100.0


def test_actuator_delays_whole_periods_then_holds() -> None:
    act = Actuator(limit=20.0, delay_periods=2, substep=1e-4)
    held = [act.command(c) for c in (5.0, 50.0, math.nan, 1.0)]
    assert held == [0.0, 0.0, 5.0, 20.0]  # two periods late, saturated; the NaN arrives as 0 next
    assert [act.torque(0.0) for _ in range(3)] == [20.0, 20.0, 20.0]  # held over the sub-steps


def _drive(kw: dict[str, float], cmds: np.ndarray, angles: np.ndarray, sub: int) -> tuple[np.ndarray, np.ndarray]:
    """The same command and angle streams through a batch actuator and one scalar actuator per case."""
    periods, n = cmds.shape
    batch = Actuator(**kw, initial=np.zeros(n), xp=np)  # type: ignore[arg-type]
    got = np.empty((periods * sub, n))
    for p in range(periods):
        batch.command(cmds[p])
        for j in range(sub):
            got[p * sub + j] = batch.torque(angles[p * sub + j])
    ref = np.empty_like(got)
    for i in range(n):
        one = Actuator(**kw)  # type: ignore[arg-type]
        for p in range(periods):
            one.command(float(cmds[p, i]))
            for j in range(sub):
                ref[p * sub + j, i] = one.torque(float(angles[p * sub + j, i]))
    return got, ref


def test_actuator_scalar_and_batch_agree_bit_for_bit() -> None:
    rng = np.random.default_rng(9)
    n, periods, sub = 5, 40, 10
    cmds = rng.normal(0.0, 80.0, (periods, n))
    cmds[7, 2] = math.nan
    angles = rng.uniform(-4, 4, (periods * sub, n))
    kw = {"limit": 100.0, "delay_periods": 3, "lag_time_constant": 2e-4, "substep": 1e-4}
    got, ref = _drive(kw, cmds, angles, sub)
    assert got.tolist() == ref.tolist()  # == on floats: bit for bit (no transcendental in this chain)
    assert np.abs(got).max() <= 100.0 and np.abs(got).max() > 99.0
    # The ripple's sine is numpy's in a batch and libm's for a float: equal to the last bit on most hosts,
    # within an ulp or two where numpy uses its own SIMD sine (AVX-512), so compared to rounding here.
    got_r, ref_r = _drive(kw | {"ripple_fraction": 0.01, "ripple_per_rev": 60}, cmds, angles, sub)
    np.testing.assert_allclose(got_r, ref_r, rtol=1e-14, atol=0.0)
    assert np.abs(got_r).max() > 100.0  # ripple acts after the saturation, on the motor's torque
    assert np.abs(got_r).max() <= 100.0 * 1.01 + 1e-9


def test_torque_noise_is_seeded_and_after_saturation() -> None:
    a = Actuator(limit=10.0, noise_std=1.0, rng=np.random.default_rng(2))
    b = Actuator(limit=10.0, noise_std=1.0, rng=np.random.default_rng(2))
    xs = [a.command(1e3) for _ in range(4)]
    assert xs == [b.command(1e3) for _ in range(4)]
    assert all(x != 10.0 for x in xs) and max(abs(x - 10.0) for x in xs) < 5.0
