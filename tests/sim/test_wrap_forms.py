"""The one angle wrap (``dynamics.angles``) in its three forms, and the laws' wraps are it, bit for bit.

The float form is IEEE remainder (exact), the array forms floor modulo; each is checked against the
expression the laws used before the copies were removed, so no law's torque moved by a bit."""

from __future__ import annotations

import math

import numpy as np

from acrobot_hil.control import batch
from acrobot_hil.dynamics.angles import wrap_angle, wrap_angle_array, wrap_angle_exact

TWO_PI = 2.0 * math.pi
RNG = np.random.default_rng(5)
ANGLES = np.concatenate(
    [
        RNG.uniform(-30.0, 30.0, 500),
        RNG.uniform(-1e-6, 1e-6, 100),  # small angles: floor modulo rounds them, remainder must not
        [0.0, -0.0, math.pi, -math.pi, TWO_PI, -TWO_PI, 3 * math.pi, 1e3, -1e3, 5e-324],
    ]
)


def test_the_array_form_is_the_old_floor_modulo_bit_for_bit() -> None:
    old = np.remainder(ANGLES + math.pi, TWO_PI) - math.pi  # control/batch.py's wrap_array, removed
    np.testing.assert_array_equal(wrap_angle_array(ANGLES), old)
    np.testing.assert_array_equal(wrap_angle(ANGLES), old)
    np.testing.assert_array_equal(wrap_angle_array(list(ANGLES)), old)  # array-like in, ndarray out
    assert [wrap_angle(float(a)) for a in ANGLES] == list(old)  # the float path of wrap_angle agrees


def test_the_float_form_is_exact_remainder() -> None:
    for a in ANGLES:
        w = wrap_angle_exact(float(a))
        assert w == math.remainder(float(a), TWO_PI)  # control/batch.py's wrap, removed
        assert -math.pi <= w <= math.pi
    small = 1e-10
    assert wrap_angle_exact(small) == small  # an angle in range comes back unchanged ...
    assert wrap_angle(small) != small  # ... which floor modulo does not do (the two forms are not one)
    out = wrap_angle_array(ANGLES)
    exact = np.array([wrap_angle_exact(float(a)) for a in ANGLES])
    inside = np.abs(np.abs(exact) - math.pi) > 1e-9  # ±π itself may land on either end
    # The same wrap to rounding: floor modulo rounds a + π (½ ulp) and the final − π (½ ulp of π).
    bound = np.spacing(np.abs(ANGLES) + math.pi) + np.spacing(math.pi)
    assert np.all((np.abs(out - exact) <= bound)[inside])


def test_the_laws_wraps_are_the_one_wrap() -> None:
    assert batch.wrap is wrap_angle_exact and batch.wrap_array is wrap_angle_array


def test_the_sysid_excitation_moved_only_in_the_last_bits() -> None:
    # It wrapped θ_a by atan2(sin, cos); now by the one wrap. Fed the old wrap's output (already in range,
    # which the new wrap returns unchanged), the law gives the old torque exactly, so the difference below
    # is what the change of wrap did, and nothing else.
    from acrobot_hil.config.sysid import ExcitationSettings
    from acrobot_hil.dynamics import JointState
    from acrobot_hil.sysid.excitation import MultisineExcitation

    ex = MultisineExcitation(ExcitationSettings())
    ta = np.concatenate([RNG.uniform(-0.6, 0.6, 200), RNG.uniform(-0.6, 0.6, 50) + 4 * math.pi])
    old_wrap = np.arctan2(np.sin(ta), np.cos(ta))
    diff = []
    for k, a in enumerate(ta):
        t = 0.01 * k
        new = ex.torque(JointState(0.0, float(a), 0.0, 0.3), t)
        old = ex.torque(JointState(0.0, math.atan2(math.sin(float(a)), math.cos(float(a))), 0.0, 0.3), t)
        diff.append(abs(new - old))
    assert max(diff) <= 1e-13  # N·m, torques of order 10
    z = np.zeros_like(ta)
    batch_new = ex.torque_batch(JointState(z, ta, z, z + 0.3), 1.5)
    batch_old = ex.torque_batch(JointState(z, old_wrap, z, z + 0.3), 1.5)
    assert np.max(np.abs(batch_new - batch_old)) <= 1e-13
    assert not np.array_equal(ta[200:], old_wrap[200:])  # the wrapped starts really were out of range
