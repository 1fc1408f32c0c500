"""Measurement pipeline: quantisation, firmware velocity (difference + low-pass), delay, noise; scalar = batch."""

from __future__ import annotations

import math

import numpy as np
import pytest

from acrobot_hil.closedloop.sensing import (
    DelayLine,
    DifferenceVelocity,
    add_noise,
    count_quantum,
    counts_to_angle,
    quantise,
)

DRIVE = 131072
ENCODER = 65536


def test_quantise_rounds_half_to_even_in_both_paths() -> None:
    q = count_quantum(DRIVE)
    halves = [0.5 * q, 1.5 * q, 2.5 * q, -0.5 * q, -1.5 * q]
    want = [0.0, 2.0, 2.0, 0.0, -2.0]
    assert [quantise(a, DRIVE) for a in halves] == want
    assert np.array_equal(quantise(np.array(halves), DRIVE, np), np.array(want))
    # Unwrapped: a full turn and a bit is more counts than one turn, not fewer.
    assert quantise(2.0 * math.pi + 3.2 * q, DRIVE) == DRIVE + 3


def test_counts_to_angle_is_within_half_a_count() -> None:
    rng = np.random.default_rng(1)
    a = rng.uniform(-20.0, 20.0, 1000)
    back = counts_to_angle(quantise(a, ENCODER, np), ENCODER)
    err = np.abs(back - a)
    assert err.max() <= count_quantum(ENCODER) / 2 * (1 + 1e-9)
    assert err.max() > count_quantum(ENCODER) / 4  # it really quantises


def test_velocity_step_is_one_count_per_sample_time() -> None:
    """131072 counts at 1 kHz: the raw difference moves in steps of 2π/131072·1000 = 0.0479 rad/s."""
    v = DifferenceVelocity(DRIVE, 1e-3, 0.0)
    assert v.gain == pytest.approx(0.0479369, rel=1e-5)
    true_rate = 0.1  # rad/s: 2.09 counts per ms, so the output flips between 2 and 3 steps
    v.reset(quantise(0.0, DRIVE))
    out = np.array([v.update(quantise(true_rate * 1e-3 * k, DRIVE)) for k in range(1, 2001)])
    steps = out / v.gain
    assert np.array_equal(steps, np.round(steps))  # whole counts per sample, never the true rate
    assert set(np.round(steps).astype(int).tolist()) == {2, 3}
    assert not np.any(out == true_rate)
    assert float(np.mean(out)) == pytest.approx(true_rate, rel=1e-3)  # no drift: the counts telescope


def test_lowpass_is_the_exact_first_order_discretisation() -> None:
    t_s, tau = 1e-3, 2e-3
    v = DifferenceVelocity(ENCODER, t_s, tau)
    v.reset(0.0)
    a = math.exp(-t_s / tau)
    raw = 5 * 2 * math.pi / (ENCODER * t_s)  # 5 counts per sample
    for k in range(1, 20):
        y = v.update(5.0 * k)
        assert y == pytest.approx(raw * (1.0 - a**k), rel=1e-12)


def test_reset_sets_the_start_and_copies_the_array() -> None:
    v = DifferenceVelocity(DRIVE, 1e-3, 0.0, np)
    c = np.array([10.0, -4.0])
    v.reset(c)
    c += 100.0  # the caller reuses its buffer
    assert np.array_equal(v.update(np.array([11.0, -4.0])), np.array([v.gain, 0.0]))


def test_bad_filter_settings_are_refused() -> None:
    with pytest.raises(ValueError, match="sample time"):
        DifferenceVelocity(DRIVE, 0.0, 0.0)
    with pytest.raises(ValueError, match="time constant"):
        DifferenceVelocity(DRIVE, 1e-3, math.nan)
    with pytest.raises(ValueError, match="counts"):
        DifferenceVelocity(0, 1e-3, 0.0)


@pytest.mark.parametrize("tau", [0.0, 1e-3])
def test_scalar_and_batch_paths_agree_bit_for_bit(tau: float) -> None:
    rng = np.random.default_rng(5)
    n, steps = 7, 300
    # Seeded angle trajectories with different rates, including negative and multi-turn ones.
    t = np.arange(steps)[:, None] * 1e-3
    angles = rng.uniform(-3, 3, n) + rng.uniform(-30, 30, n) * t + 0.01 * np.sin(50 * t)
    batch = DifferenceVelocity(DRIVE, 1e-3, tau, np)
    batch.reset(quantise(angles[0], DRIVE, np))
    got = np.array([batch.update(quantise(angles[k], DRIVE, np)) for k in range(1, steps)])
    for i in range(n):
        one = DifferenceVelocity(DRIVE, 1e-3, tau)
        one.reset(quantise(float(angles[0, i]), DRIVE))
        ref = [one.update(quantise(float(angles[k, i]), DRIVE)) for k in range(1, steps)]
        assert got[:, i].tolist() == ref  # == on floats: bit for bit
        assert [counts_to_angle(quantise(float(a), DRIVE), DRIVE) for a in angles[:, i]] == counts_to_angle(
            quantise(angles[:, i], DRIVE, np), DRIVE
        ).tolist()


def test_noise_scalar_equals_a_batch_of_one_and_is_seeded() -> None:
    a = [add_noise(1.0, 0.05, r) for r in [np.random.default_rng(3)] for _ in range(5)]
    rb = np.random.default_rng(3)
    b = [float(add_noise(np.array([1.0]), 0.05, rb, np)[0]) for _ in range(5)]
    assert a == b
    assert a != [add_noise(1.0, 0.05, r) for r in [np.random.default_rng(4)] for _ in range(5)]
    assert len(set(a)) == 5


def test_noise_off_draws_nothing_unless_asked() -> None:
    r1, r2 = np.random.default_rng(0), np.random.default_rng(0)
    assert add_noise(1.0, 0.0, r1) == 1.0
    assert add_noise(np.ones(3), np.zeros(3), r1, np, always=True).tolist() == [1.0, 1.0, 1.0]
    # r1 consumed three draws (always), r2 none: their next values differ.
    assert add_noise(0.0, 1.0, r1) != add_noise(0.0, 1.0, r2)


def test_delay_line_scalar_and_per_case() -> None:
    d = DelayLine(3, -1.0)
    assert [d.push(float(k)) for k in range(6)] == [-1.0, -1.0, -1.0, 0.0, 1.0, 2.0]
    assert [DelayLine(0, -1.0).push(float(k)) for k in range(3)] == [0.0, 1.0, 2.0]
    per = DelayLine(np.array([0, 2, 1]), np.full((2, 3), -1.0))
    out = [per.push(np.full((2, 3), float(k))) for k in range(4)]
    assert [o[0].tolist() for o in out] == [[0, -1, -1], [1, -1, 0], [2, 0, 1], [3, 1, 2]]
    assert all(np.array_equal(o[0], o[1]) for o in out)
    with pytest.raises(ValueError, match="negative"):
        DelayLine(-1, 0.0)
