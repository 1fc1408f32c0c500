"""The envelope measured from the hanging equilibrium (sysid runs) as from the upright (balance)."""

from __future__ import annotations

import math

import numpy as np

from acrobot_hil.config.models import Limits, PlantParams
from acrobot_hil.dynamics import AcrobotModel, JointState
from acrobot_hil.dynamics.com import com_state
from acrobot_hil.safety import Envelope, SafetyLog
from acrobot_hil.safety.envelope import from_equilibrium

MODEL = AcrobotModel.from_params(PlantParams())


def check(limits: Limits, s: JointState) -> tuple[bool, list[str]]:
    log = SafetyLog()
    ok = Envelope(limits, MODEL).check(s, 0, log)
    return ok, [e.kind for e in log.events]


def test_hanging_at_rest_is_inside_only_for_the_hanging_posture() -> None:
    hanging = JointState(math.pi, 0.0, 0.0, 0.0)
    assert check(Limits(), hanging) == (False, ["angle_limit"])
    assert check(Limits(posture="hanging"), hanging) == (True, [])


def test_a_swing_through_minus_pi_is_a_small_deviation() -> None:
    lim = Limits(posture="hanging", theta_p_max=math.radians(30.0), com_angle_max=math.radians(30.0))
    assert check(lim, JointState(-math.pi + 0.2, 0.1, 0.0, 0.0)) == (True, [])
    assert check(lim, JointState(math.pi - 0.2, -0.1, 0.0, 0.0)) == (True, [])
    ok, kinds = check(lim, JointState(math.pi - 0.7, 0.0, 0.0, 0.0))  # 40° from hanging
    assert not ok and kinds == ["angle_limit"]
    ok, kinds = check(lim, JointState(math.pi - 0.45, -1.4, 0.0, 0.0))  # the CoM swung far out, θ_p within
    assert not ok and kinds == ["com_limit"]


def test_from_equilibrium() -> None:
    assert from_equilibrium(0.3, "upright") == 0.3
    assert math.isclose(from_equilibrium(math.pi + 0.3, "hanging"), 0.3)
    assert math.isclose(from_equilibrium(-math.pi - 0.3, "hanging"), -0.3)


def test_the_com_limit_sits_exactly_where_com_state_puts_theta_s() -> None:
    """The envelope's own θ_s (no velocities) against ``dynamics.com.com_state``: a CoM limit set to a seeded
    state's θ_s, from the model with its CoMs off the link ends, is inside at that state and outside just past it."""
    model = AcrobotModel.from_params(PlantParams(com_p=0.41, com_a=0.23, m_a=5.0))
    rng = np.random.default_rng(3)
    for tp, ta in rng.uniform(-0.6, 0.6, size=(200, 2)):
        theta_s = abs(com_state(model, tp, ta, 0.0, 0.0).theta_s)
        s = JointState(float(tp), float(ta), 0.0, 0.0)
        wide = Limits(theta_p_max=3.0, theta_a_max=3.0)
        assert Envelope(wide.model_copy(update={"com_angle_max": theta_s}), model).check(s, 0, SafetyLog())
        past = wide.model_copy(update={"com_angle_max": math.nextafter(theta_s, 0.0)})
        assert not Envelope(past, model).check(s, 0, SafetyLog())
