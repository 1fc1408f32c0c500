"""Helpers shared by the commands: config resolution, overrides, default log paths.

pydantic and the config models are imported inside the helpers: every command module imports
this one at start-up, and `acrobot-hil --help` should not pay for them.
"""

from __future__ import annotations

import datetime as _dt
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from acrobot_hil.cli.errors import fail

if TYPE_CHECKING:
    from acrobot_hil.config import AcrobotConfig
    from acrobot_hil.config.defaults import ConfigSource

LOG_DIR = Path("logs")


def resolve_config(path: Path | None) -> tuple[AcrobotConfig, ConfigSource]:
    """The given config, else configs/paper.yaml in this folder, else the packaged paper.yaml.

    The command names the file with ``announce`` once its options are checked too: a bad option
    stays a one-line error, and a run never silently uses a config nobody named."""
    from acrobot_hil.config import ConfigError, load_config
    from acrobot_hil.config.defaults import default_config_source

    source = default_config_source(path)
    try:
        return load_config(source.path), source
    except ConfigError as err:
        fail(str(err))


def announce(source: ConfigSource) -> None:
    """One stderr line: which config file this command uses (stdout stays the command's output)."""
    print(source.line(), file=sys.stderr, flush=True)


def _merge(base: dict[str, Any], update: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in update.items():
        out[key] = _merge(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


def with_overrides(cfg: AcrobotConfig, overrides: dict[str, Any], source: str = "command line") -> AcrobotConfig:
    """Re-validate ``cfg`` with nested ``overrides`` so CLI values get the same checks as files."""
    if not overrides:
        return cfg
    from pydantic import ValidationError

    from acrobot_hil.config import AcrobotConfig
    from acrobot_hil.config.loader import format_validation_error

    try:
        return AcrobotConfig.model_validate(_merge(cfg.model_dump(), overrides))
    except ValidationError as err:
        fail(format_validation_error(source, err))


def default_log_path(prefix: str) -> Path:
    stamp = _dt.datetime.now(_dt.UTC).strftime("%Y%m%dT%H%M%SZ")
    return LOG_DIR / f"{prefix}-{stamp}.mcap"
