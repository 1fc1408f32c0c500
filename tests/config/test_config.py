"""Config loading: strict keys, one-line errors naming file and field, degree fields, CLI."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest

from acrobot_hil.config import AcrobotConfig, ConfigError, dump_config, load_config, parse_config
from acrobot_hil.config.emulator import EmulatorConfig

REPO = Path(__file__).resolve().parents[2]


def test_paper_config_reproduces_section_iv() -> None:
    cfg = load_config(REPO / "configs" / "paper.yaml")
    p = cfg.plant
    assert (p.l_p, p.l_a, p.m_p, p.m_a, p.g) == (0.75, 0.5, 7.0, 8.0, 9.81)
    k = cfg.controller.kapitza
    assert (k.k_p_theta, k.k_d_theta, k.k_p_r, k.k_d_r) == (900.0, 900.0, 350.0, -900.0)
    assert cfg.sim.initial.theta_p == pytest.approx(math.radians(10.0))
    assert cfg.sim.initial.theta_a == pytest.approx(math.radians(-35.0))


@pytest.mark.parametrize(
    ("yaml_text", "expected"),
    [
        ("plant:\n  l_p: 0.75\n  bogus: 1\n", "plant.bogus: unknown key"),
        ("plant:\n  m_a: -3\n", "plant.m_a: Input should be greater than 0"),
        ("sim:\n  initial:\n    theta_p: ten\n", "sim.initial.theta_p: Input should be a valid number"),
        ("limits:\n  torque_deg: 3\n", "limits.torque_deg: unknown key"),
        ("sim:\n  step: 0.0003\n  control_rate: 1000\n", "whole number of plant steps"),
        ("sim:\n  disturbances:\n    - {t_start: 2, t_end: 1}\n", "sim.disturbances.0"),
        ("- just\n- a list\n", "<root>: expected a mapping"),
        ("plant: [unclosed\n", "invalid YAML"),
    ],
)
def test_bad_configs_give_one_line_per_problem_naming_file_and_field(
    tmp_path: Path, yaml_text: str, expected: str
) -> None:
    f = tmp_path / "bad.yaml"
    f.write_text(yaml_text)
    with pytest.raises(ConfigError) as info:
        load_config(f)
    msg = str(info.value)
    assert expected in msg
    for line in msg.splitlines():
        assert line.startswith(str(f) + ": ")
    assert "Traceback" not in msg


def test_missing_file_is_one_line(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"nope\.yaml: no such file"):
        load_config(tmp_path / "nope.yaml")


def test_degree_fields_resolve_to_radians_and_dump_roundtrips() -> None:
    cfg = parse_config({"sim": {"initial": {"theta_p_deg": 90.0, "theta_a_deg": -45.0}}})
    assert cfg.sim.initial.theta_p == pytest.approx(math.pi / 2)
    assert cfg.sim.initial.theta_a == pytest.approx(-math.pi / 4)
    again = parse_config(__import__("yaml").safe_load(dump_config(cfg)))
    assert again == cfg


def test_empty_file_gives_defaults(tmp_path: Path) -> None:
    f = tmp_path / "empty.yaml"
    f.write_text("")
    assert load_config(f) == AcrobotConfig()


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "acrobot_hil.cli", *args], capture_output=True, text=True, timeout=60, cwd=REPO
    )


def test_cli_validate_prints_resolved_config_and_rejects_bad_file(tmp_path: Path) -> None:
    ok = _cli("config", "validate", "configs/paper.yaml")
    assert ok.returncode == 0, ok.stderr
    assert "k_d_r: -900.0" in ok.stdout
    bad = tmp_path / "bad.yaml"
    bad.write_text("plant:\n  l_p: -1\n")
    res = _cli("config", "show", str(bad))
    assert res.returncode == 2
    assert res.stderr.strip() == f"error: {bad}: plant.l_p: Input should be greater than 0"


@pytest.mark.parametrize("path", sorted((REPO / "configs").glob("*.yaml")), ids=lambda p: p.name)
def test_every_shipped_config_validates(path: Path) -> None:
    cfg = load_config(path)
    assert parse_config(__import__("yaml").safe_load(dump_config(cfg))) == cfg


def test_evidence_config_is_the_paper_config_under_150_nm() -> None:
    # bench/evidence/EVIDENCE.md's runs: configs/paper.yaml with limits.torque 150, nothing else changed,
    # so the MPC plans (and LQR-I stops integrating) at 150 N·m as when those runs were made.
    paper = load_config(REPO / "configs" / "paper.yaml").model_dump()
    evidence = load_config(REPO / "configs" / "evidence-150.yaml")
    assert evidence.limits.torque == 150.0
    assert evidence.controller.mpc.torque_limit is None and evidence.controller.lqr_integral.torque_limit is None
    paper["limits"]["torque"] = 150.0
    # ... and on the perfect twin those runs had (the true plant = the model): docs/twin.md.
    assert evidence.emulator == EmulatorConfig.model_validate({"twin": {"kind": "perfect"}})
    paper["emulator"] = evidence.emulator.model_dump()
    # ... and without the Kalman stage paper.yaml now runs its controller behind (docs/controllers.md).
    assert evidence.estimator.kind == "none"
    paper["estimator"] = evidence.estimator.model_dump()
    assert evidence.model_dump() == paper
