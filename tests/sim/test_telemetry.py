"""Telemetry is part of the controller interface: ``Controller.telemetry()`` is None unless the law has
virtual inputs (the CoM-pendulum laws), and the simulator's /acrobot/com record carries them from there."""

from __future__ import annotations

from typing import Any

import pytest

from acrobot_hil.cli.common import with_overrides
from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.control import make_controller
from acrobot_hil.dynamics import JointState
from acrobot_hil.recorder import topics
from acrobot_hil.sim.offline import simulate
from acrobot_hil.sim.record import SimRecorderTap

CFG = with_overrides(
    AcrobotConfig(),
    {"sim": {"duration": 0.05, "initial": {"theta_p": 0.05, "theta_a": -0.1}}, "estimator": {"kind": "none"}},
)


class _Rec:
    """Collects what the tap logs (the Recorder's ``log`` signature)."""

    def __init__(self) -> None:
        self.got: list[tuple[str, float, dict[str, Any]]] = []

    def log(self, topic: str, t: float, msg: dict[str, Any]) -> None:
        self.got.append((topic, t, msg))


def _com(kind: str, cfg: AcrobotConfig = CFG) -> list[dict[str, Any]]:
    rec = _Rec()
    simulate(cfg, make_controller(kind, cfg), sink=SimRecorderTap(rec, cfg))  # type: ignore[arg-type]
    return [m for topic, _, m in rec.got if topic == topics.COM]


@pytest.mark.parametrize("kind", ["lqr", "pfl", "none", "lqr-integral"])
def test_laws_without_virtual_inputs_report_none(kind: str) -> None:
    c = make_controller(kind, CFG)
    c.torque(JointState(0.01, -0.02, 0.0, 0.0), 0.0)
    assert c.telemetry() is None
    com = _com(kind)
    assert com and all(m["T_s"] is None and m["R_s"] is None for m in com)


@pytest.mark.parametrize("kind", ["com-pendulum", "kapitza-literal"])
def test_the_com_pendulum_laws_report_the_last_evaluation(kind: str) -> None:
    c = make_controller(kind, CFG)
    s = JointState(0.01, -0.02, 0.1, 0.0)
    assert c.telemetry() is None  # nothing evaluated yet
    c.torque(s, 0.0)
    v = c.telemetry()
    assert v is not None and v == c.virtual_inputs(s)
    c.reset()
    assert c.telemetry() is None
    com = _com(kind)
    assert com and all(isinstance(m["T_s"], float) and isinstance(m["R_s"], float) for m in com)
    # The first record is the first evaluation: the law's own virtual inputs at the start state it measured.
    fresh = make_controller(kind, CFG)
    first = fresh.virtual_inputs(JointState(*simulate(CFG, fresh).samples[0].measured))
    assert first is not None and (com[0]["T_s"], com[0]["R_s"]) == (first.T_s, first.R_s)
    assert len({m["T_s"] for m in com}) > 1  # it follows the run, not a constant


def test_a_wrapper_answers_for_itself() -> None:
    # The estimator stage has no virtual inputs of its own: the simulator's record keeps T_s, R_s empty
    # behind it, as before telemetry was an interface (the bus reporter reads the wrapped law instead).
    cfg = with_overrides(CFG, {"estimator": {"kind": "kalman"}})
    c = make_controller("kapitza", cfg)
    c.torque(JointState(0.01, -0.02, 0.0, 0.0), 0.0)
    assert c.telemetry() is None and c.inner.telemetry() is not None  # type: ignore[attr-defined]
    assert all(m["T_s"] is None for m in _com("kapitza", cfg))
