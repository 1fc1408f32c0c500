"""Typed, validated configuration (pydantic v2)."""

from acrobot_hil.config.loader import ConfigError, dump_config, load_config, parse_config
from acrobot_hil.config.models import AcrobotConfig, PlantParams

__all__ = ["AcrobotConfig", "ConfigError", "PlantParams", "dump_config", "load_config", "parse_config"]
