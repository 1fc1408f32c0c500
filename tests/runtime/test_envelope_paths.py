"""``Envelope.check``'s fast path (upright, every limit read once) against the check as committed before it
(``reference``: ``from_equilibrium`` on every angle, θ_s from ``com_state``), on seeded states around every
limit in both postures: the same verdict and the same event, state by state. Lives beside the loop's tests
because it is the loop's cut; the envelope's own tests are in tests/safety."""

from __future__ import annotations

import math
import random

import pytest

from acrobot_hil.config.models import Limits, PlantParams
from acrobot_hil.dynamics import AcrobotModel, JointState, com_state
from acrobot_hil.safety import Envelope, SafetyLog
from acrobot_hil.safety.envelope import from_equilibrium

MODEL = AcrobotModel.from_params(PlantParams())


def reference(lim: Limits, s: JointState) -> str | None:
    """The committed check's verdict: None inside, else the kind of the first limit left."""
    if not all(math.isfinite(v) for v in s):
        return "nan_guard"
    if abs(s.omega_p) > lim.joint_velocity or abs(s.omega_a) > lim.joint_velocity:
        return "velocity_limit"
    if abs(from_equilibrium(s.theta_p, lim.posture)) > lim.theta_p_max or abs(s.theta_a) > lim.theta_a_max:
        return "angle_limit"
    theta_s = from_equilibrium(com_state(MODEL, *s).theta_s, lim.posture)
    return "com_limit" if abs(theta_s) > lim.com_angle_max else None


@pytest.mark.parametrize("posture", ["upright", "hanging"])
def test_the_fast_check_gives_the_committed_verdict(posture: str) -> None:
    lim = Limits(
        posture=posture,
        theta_p_max=math.radians(40.0),
        theta_a_max=math.radians(90.0),
        com_angle_max=math.radians(30.0),
    )
    env = Envelope(lim, MODEL)
    rng = random.Random(1515)
    centre = 0.0 if posture == "upright" else math.pi
    kinds: dict[str | None, int] = {}
    only_p = 0  # θ_p beyond its limit, θ_a and θ_s inside theirs: only the θ_p test can refuse it
    for k in range(20000):
        s = JointState(
            centre + rng.uniform(-1.4, 1.4) * lim.theta_p_max,
            rng.uniform(-1.4, 1.4) * lim.theta_a_max,
            rng.uniform(-1.2, 1.2) * lim.joint_velocity,
            rng.uniform(-1.2, 1.2) * lim.joint_velocity,
        )
        log = SafetyLog()
        inside = env.check(s, k, log)
        want = reference(lim, s)
        assert inside == (want is None), (s, want)
        assert [e.kind for e in log.events] == ([] if want is None else [want]), s
        kinds[want] = kinds.get(want, 0) + 1
        theta_s = from_equilibrium(com_state(MODEL, *s).theta_s, posture)
        p_out = abs(from_equilibrium(s.theta_p, posture)) > lim.theta_p_max
        only_p += p_out and abs(s.theta_a) <= lim.theta_a_max and abs(theta_s) <= lim.com_angle_max
    # Every branch was taken, each many times, and θ_p beyond its limit with the others inside too.
    assert all(kinds.get(kind, 0) > 200 for kind in (None, "velocity_limit", "angle_limit", "com_limit")), kinds
    assert only_p > 200, only_p
