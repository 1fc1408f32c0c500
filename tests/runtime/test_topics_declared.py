"""Declare what you write, write what you declare: ``run`` (built-in emulator, lockstep) and ``sim``.

Read with the plain ``mcap`` reader: the declared channels are the file's summary, the written ones are the
topics of its messages. Also checks what the new topics hold: /acrobot/com for every law (the CoM of the logged
state), /acrobot/estimate with the Kalman stage (beside the measurement) and with the MPC's observer.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader
from rt_helpers import paper_config, read_all, run

from acrobot_hil.config import AcrobotConfig
from acrobot_hil.control import make_controller
from acrobot_hil.dynamics import AcrobotModel, com_state
from acrobot_hil.recorder import topics
from acrobot_hil.sim.run import run_logged_sim

pytestmark = pytest.mark.timeout(240)


def declared_and_written(path: Path) -> tuple[set[str], dict[str, int]]:
    with path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        declared = {c.topic for c in summary.channels.values()}
        written: dict[str, int] = {}
        for _schema, channel, _message in reader.iter_messages():
            written[channel.topic] = written.get(channel.topic, 0) + 1
    return declared, written


def _cfg(kind: str, estimator: str = "none", twin: str = "realistic", **runtime: Any) -> AcrobotConfig:
    sections: dict[str, Any] = {"controller": {"kind": kind}, "runtime": {"duration": 0.2, **runtime}}
    sections["emulator"] = {"twin": {"kind": twin}}
    sections["estimator"] = {"kind": estimator}  # explicit: paper.yaml's own default is kalman
    if kind == "mpc":
        sections["limits"] = {"torque": 150.0}
    return paper_config(**sections)


CASES = [
    ("kapitza", "none"),
    ("lqr", "none"),
    ("pfl", "none"),
    ("none", "none"),
    ("lqr", "kalman"),
    ("mpc", "none"),
    ("mpc", "kalman"),
]


@pytest.mark.parametrize(("kind", "estimator"), CASES)
def test_run_declares_exactly_what_it_writes(tmp_path: Path, kind: str, estimator: str) -> None:
    path = tmp_path / "run.mcap"
    out, _ = run(_cfg(kind, estimator), path)
    assert out.exit_code == 0, out.message
    declared, written = declared_and_written(path)
    assert set(written) == declared, (sorted(declared - set(written)), sorted(set(written) - declared))
    assert topics.COM in declared  # every law, not only the Kapitza ones
    assert topics.DISTURBANCE not in declared  # no stage of a run estimates the tip force
    assert (topics.ESTIMATE in declared) == (estimator == "kalman" or kind == "mpc")


def test_run_without_frames_does_not_declare_them(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    out, _ = run(_cfg("lqr", log_frames=False), path)
    assert out.exit_code == 0, out.message
    declared, written = declared_and_written(path)
    assert topics.CAN_FRAMES not in declared
    assert set(written) == declared


def test_com_is_the_logged_state_for_a_law_without_a_virtual_input(tmp_path: Path) -> None:
    cfg = _cfg("lqr")
    out, logs = run(cfg, tmp_path / "run.mcap")
    assert out.exit_code == 0, out.message
    model = AcrobotModel.from_params(cfg.controller_model)
    states, coms = logs[topics.STATE], logs[topics.COM]
    assert len(states) == len(coms) > 100
    for (t_s, s), (t_c, c) in zip(states, coms, strict=True):
        assert t_s == t_c
        assert "T_s" not in c and "R_s" not in c  # lqr has no virtual CoM inputs
        if "theta_p" not in s:
            continue
        ref = com_state(model, s["theta_p"], s["theta_a"], s["omega_p"], s["omega_a"])
        assert c["theta_s"] == pytest.approx(ref.theta_s, abs=1e-12)
        assert c["r_s"] == pytest.approx(ref.r_s, abs=1e-12)
        assert c["omega_s"] == pytest.approx(ref.omega_s, abs=1e-9)
        assert c["r_dot"] == pytest.approx(ref.r_dot, abs=1e-9)
    # The Fig. 3 start (10°, -35°) puts the CoM about 1° off upright, and it moves: not a default value.
    assert abs(coms[5][1]["theta_s"]) > 0.01
    assert len({c["theta_s"] for _, c in coms}) > 100


def test_kalman_estimate_is_logged_beside_the_measurement(tmp_path: Path) -> None:
    # Perfect twin: the few-milliradian bound below was set there. On the realistic twin (1 % model
    # error, friction) the filter's angles lag the encoder by up to 5.2 mrad in the Fig. 3 transient.
    out, logs = run(_cfg("lqr", "kalman", twin="perfect", duration=0.5), tmp_path / "run.mcap")
    assert out.exit_code == 0, out.message
    est = [(t, m) for t, m in logs[topics.ESTIMATE] if m["source"] == "kalman" and "theta_p" in m]
    state = dict(logs[topics.STATE])
    assert len(est) > 400
    keys = ("theta_p", "theta_a", "omega_p", "omega_a", "d_p", "d_a")
    for t, m in est:
        assert all(math.isfinite(m[k]) for k in keys), m
        s = state[t]
        # The filter follows the encoder: its angles within a few milliradians of the measurement.
        assert abs(m["theta_p"] - s["theta_p"]) < 5e-3 and abs(m["theta_a"] - s["theta_a"]) < 5e-3
    # Rates are estimated, not copied: not bit-identical to the measured ones.
    assert any(m["omega_p"] != state[t]["omega_p"] for t, m in est)


def test_mpc_observer_estimate_is_the_controllers(tmp_path: Path) -> None:
    cfg = _cfg("mpc", duration=0.3)
    out, logs = run(cfg, tmp_path / "run.mcap")
    assert out.exit_code == 0, out.message
    est = logs[topics.ESTIMATE]
    assert {m["source"] for _, m in est} == {"mpc_observer"}
    assert all(set(m) == {"source", "d_p", "d_a"} for _, m in est)
    # Off-model start (Fig. 3 pose, a fresh observer): the observer's d̂ moves off zero.
    assert max(abs(m["d_p"]) + abs(m["d_a"]) for _, m in est) > 1e-3


@pytest.mark.parametrize(
    ("kind", "estimator"), [("kapitza", "none"), ("lqr", "none"), ("mpc", "none"), ("lqr", "kalman")]
)
def test_sim_declares_exactly_what_it_writes(tmp_path: Path, kind: str, estimator: str) -> None:
    cfg = _cfg(kind, estimator)
    cfg = cfg.model_validate({**cfg.model_dump(), "sim": {**cfg.sim.model_dump(), "duration": 0.2}})
    path = tmp_path / "sim.mcap"
    run_logged_sim(cfg, make_controller(kind, cfg), path)
    declared, written = declared_and_written(path)
    assert set(written) == declared
    assert topics.COM in declared
    logs = read_all(path)
    assert len(logs[topics.STATE]) > 10
    if estimator == "kalman":  # the same /acrobot/estimate as `run` writes, from the same reporter
        est = [m for _, m in logs[topics.ESTIMATE]]
        assert len(est) == len(logs[topics.STATE]) and {m["source"] for m in est} == {"kalman"}
        assert all({"theta_p", "omega_p", "d_a"} <= set(m) for m in est[1:])
