"""Load configs from YAML/JSON files with one-line, file-and-field-naming errors."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError

from acrobot_hil.config.models import AcrobotConfig


class ConfigError(Exception):
    """A config could not be loaded. ``str()`` is one line per problem, never a traceback."""


def _field_path(loc: tuple[int | str, ...]) -> str:
    return ".".join(str(part) for part in loc) or "<root>"


def format_validation_error(source: str, err: ValidationError) -> str:
    lines = []
    for item in err.errors():
        reason = item["msg"]
        if item["type"] == "extra_forbidden":
            reason = "unknown key"
        lines.append(f"{source}: {_field_path(item['loc'])}: {reason}")
    return "\n".join(lines)


def parse_config(data: Any, source: str = "<config>") -> AcrobotConfig:
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: <root>: expected a mapping of sections, got {type(data).__name__}")
    try:
        return AcrobotConfig.model_validate(data)
    except ValidationError as err:
        raise ConfigError(format_validation_error(source, err)) from None


def load_config(path: str | Path) -> AcrobotConfig:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError(f"{path}: cannot read: {err}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark is not None else "<parse>"
        problem = getattr(err, "problem", None) or str(err).splitlines()[0]
        raise ConfigError(f"{path}: {where}: invalid YAML: {problem}") from None
    return parse_config(data, str(path))


def dump_config(config: AcrobotConfig) -> str:
    """The resolved config as YAML (radians, every default filled in)."""
    return yaml.safe_dump(config.model_dump(mode="json"), sort_keys=False)
