"""``controller.adaptive`` (config/adaptive.py's ``AdaptiveSettings``): read from YAML, shown by ``config show``,
handed by the registry to the law; an unknown key or a non-finite number is a one-line error (exit 2)."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from acrobot_hil.cli.app import app
from acrobot_hil.config.loader import ConfigError, parse_config_text
from acrobot_hil.control import make_controller
from acrobot_hil.control.adaptive import AdaptiveLqrController

CONFIG = Path(__file__).resolve().parents[2] / "configs" / "evidence-150.yaml"


def _text(adaptive: str) -> str:
    # The evidence config with an adaptive-lqr controller section; ``adaptive`` is the indented body.
    base = CONFIG.read_text(encoding="utf-8")
    assert "controller:\n  kind: kapitza\n" in base
    return base.replace("controller:\n  kind: kapitza\n", f"controller:\n  kind: adaptive-lqr\n  adaptive:\n{adaptive}")


def test_the_law_is_built_from_the_config_section() -> None:
    cfg = parse_config_text(_text("    probe_amplitude: 2.5\n    learn_time: 0.02\n    seed: 7\n"), "test")
    law = make_controller("adaptive-lqr", cfg)
    law = getattr(law, "inner", law)
    assert isinstance(law, AdaptiveLqrController)
    assert law.settings.probe_amplitude == 2.5 and law.settings.learn_time == 0.02 and law.settings.seed == 7
    # The settings act: during learning the torque is the probe alone, 2.5 N·m per sine (not the default 5).
    default = AdaptiveLqrController(parse_config_text(_text("    seed: 7\n"), "test"))
    t = 0.013
    assert law.probe(t) == pytest.approx(0.5 * default.probe(t), rel=1e-12)
    assert abs(default.probe(t)) > 0.5


def test_config_show_prints_the_section(tmp_path: Path) -> None:
    path = tmp_path / "adaptive.yaml"
    path.write_text(_text("    probe_duration: 1.5\n"), encoding="utf-8")
    res = CliRunner().invoke(app, ["config", "show", str(path)])
    assert res.exit_code == 0, res.output
    shown = yaml.safe_load(res.output)["controller"]["adaptive"]
    assert shown["probe_duration"] == 1.5
    assert shown["filter_time"] == 0.003 and shown["probe_frequencies"] == [2.0, 5.0, 11.0, 17.0]


@pytest.mark.parametrize(
    ("body", "field", "says"),
    [
        ("    bogus: 1\n", "controller.adaptive.bogus", "unknown key"),
        ("    noise: .nan\n", "controller.adaptive.noise", "finite"),
        ("    blend_time: .inf\n", "controller.adaptive.blend_time", "finite"),
        ("    probe_frequencies: [2.0, .nan]\n", "controller.adaptive.probe_frequencies", "finite"),
    ],
)
def test_bad_section_is_a_one_line_error(tmp_path: Path, body: str, field: str, says: str) -> None:
    with pytest.raises(ConfigError) as err:
        parse_config_text(_text(body), "x.yaml")
    assert field in str(err.value) and says in str(err.value)
    path = tmp_path / "bad.yaml"
    path.write_text(_text(body), encoding="utf-8")
    res = CliRunner().invoke(app, ["config", "validate", str(path)])
    assert res.exit_code == 2
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and field in lines[0], res.output
