"""`acrobot-hil sim` end to end: a real MCAP that any reader decodes from the file alone."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader

from acrobot_hil.config import parse_config
from acrobot_hil.control import make_controller
from acrobot_hil.sim.offline import simulate
from acrobot_hil.sim.paper import CASES, case_config, plot_case

REPO = Path(__file__).resolve().parents[2]
FOUNDATION_TOPICS = {
    "/acrobot/state": {"theta_p", "theta_a", "omega_p", "omega_a"},
    "/acrobot/command": {"tau_a"},
    "/acrobot/com": {"theta_s", "r_s", "omega_s", "r_dot", "T_s", "R_s"},
    "/acrobot/disturbance": {"fx", "fy"},
}


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "acrobot_hil.cli", *args], capture_output=True, text=True, timeout=120, cwd=REPO
    )


def test_sim_writes_one_self_describing_mcap(tmp_path: Path) -> None:
    out = tmp_path / "run.mcap"
    res = _cli(
        "sim",
        "--theta-p-deg",
        "10",
        "--theta-a-deg",
        "-35",
        "--controller",
        "lqr",
        "--duration",
        "1.5",
        "--out",
        str(out),
    )
    assert res.returncode == 0, res.stderr
    assert "controller: lqr" in res.stdout
    assert "true plant: realistic twin" in res.stdout  # the default: the plant `run`'s emulator simulates
    assert "peak |tau_a|" in res.stdout
    with out.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        schemas = {s.id: s for s in summary.schemas.values()}
        by_topic = {c.topic: c for c in summary.channels.values()}
        for topic, fields in FOUNDATION_TOPICS.items():
            ch = by_topic[topic]
            assert ch.message_encoding == "json"
            schema = schemas[ch.schema_id]
            assert schema.encoding == "jsonschema"
            assert fields <= set(json.loads(schema.data)["properties"])
            assert summary.statistics.channel_message_counts[ch.id] == 1500  # 1 kHz log rate for 1.5 s
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        attachments = {a.name: a.data for a in reader.iter_attachments()}
        first_state = None
        t0 = None
        for _, _ch, msg in reader.iter_messages(topics=["/acrobot/state"]):
            first_state = json.loads(msg.data)
            t0 = msg.log_time
            break
    recorded = parse_config(yaml.safe_load(attachments["config.yaml"]))
    assert recorded.controller.kind == "lqr"
    assert recorded.sim.duration == 1.5
    assert meta["run"]["command"] == "sim"
    # The log holds what the controller saw: with the default (realistic) twin, θ_p as the 65536-count encoder
    # reads it, within half a count of the start and not the exact start.
    assert first_state is not None
    assert abs(first_state["theta_p"] - math.radians(10)) <= math.pi / recorded.bus.encoder_counts_per_rev
    assert first_state["theta_p"] != math.radians(10)
    assert t0 == int(meta["run"]["start_ns"])


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["--controller", "bogus"], "unknown controller 'bogus'"),
        (["--duration", "-1"], "sim.duration: Input should be greater than 0"),
        (["--config", "does/not/exist.yaml"], "does/not/exist.yaml: no such file"),
    ],
)
def test_sim_bad_arguments_are_one_line_errors(args: list[str], expected: str) -> None:
    res = _cli("sim", *args)
    assert res.returncode == 2
    assert expected in res.stderr
    assert "Traceback" not in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def test_paper_case_plot_is_written(tmp_path: Path) -> None:
    base = parse_config({"sim": {"duration": 0.5}})
    cfg = case_config(base, CASES[1], "lqr")
    assert cfg.sim.disturbances[0].fx == 5.0 and cfg.sim.initial.theta_p == 0.0
    result = simulate(cfg, make_controller("lqr", cfg))
    png = tmp_path / "fig4.png"
    plot_case(cfg, result, CASES[1].title, png)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
