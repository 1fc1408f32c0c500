"""Load configs from YAML/JSON files with one-line, file-and-field-naming errors."""

from __future__ import annotations

import errno
import os
import stat
from collections.abc import Hashable
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError
from yaml.constructor import ConstructorError
from yaml.nodes import MappingNode

from acrobot_hil.config.models import AcrobotConfig

MAX_CONFIG_BYTES = 1 << 20
"""Largest config file read (1 MiB): shipped configs are ~2 kB; anything near this is not a config."""


class ConfigError(Exception):
    """A config could not be loaded. ``str()`` is one line per problem, never a traceback."""


class DuplicateKeyError(ConstructorError):
    """A mapping names the same key twice (YAML says keys are unique; PyYAML keeps the last silently)."""


class _StrictLoader(yaml.SafeLoader):
    """SafeLoader that refuses duplicate keys, so a repeated ``torque:`` cannot quietly win over the first."""

    def construct_mapping(self, node: MappingNode, deep: bool = False) -> dict[Hashable, Any]:
        seen: set[Any] = set()
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue  # `<<: *base` is explicitly an override of the merged keys, not a repeat
            key = self.construct_object(key_node, deep=True)
            try:
                repeated = key in seen
            except TypeError:
                continue  # unhashable key: the base constructor reports it with its own message
            if repeated:
                raise DuplicateKeyError(None, None, f"duplicate key {key!r}", key_node.start_mark)
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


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


def read_config_text(path: Path, limit: int = MAX_CONFIG_BYTES) -> str:
    """The file's text, read from a regular file only and at most ``limit`` bytes.

    O_NONBLOCK makes opening a FIFO return at once instead of waiting for a writer, and the
    type is checked with fstat on the opened descriptor (no stat-then-open race). A FIFO,
    a device such as /dev/zero or a directory is refused before a single byte is read.
    """
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file") from None
    except OSError as err:
        raise ConfigError(f"{path}: cannot read: {err.strerror or err}") from None
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            kind = "a directory" if stat.S_ISDIR(mode) else "not a regular file"
            raise ConfigError(f"{path}: cannot read: {kind}")
        chunks: list[bytes] = []
        total = 0
        while total <= limit:
            try:
                chunk = os.read(fd, limit + 1 - total)
            except OSError as err:
                if err.errno == errno.EAGAIN:  # cannot happen on a regular file; never spin on it
                    raise ConfigError(f"{path}: cannot read: would block") from None
                raise ConfigError(f"{path}: cannot read: {err.strerror or err}") from None
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
        if total > limit:
            raise ConfigError(f"{path}: cannot read: larger than {limit} bytes, not a config")
    finally:
        os.close(fd)
    try:
        return b"".join(chunks).decode("utf-8")
    except UnicodeDecodeError as err:
        raise ConfigError(f"{path}: cannot read: not UTF-8 text (byte {err.start})") from None


def parse_config_text(text: str, source: str) -> AcrobotConfig:
    """YAML (or JSON) text → validated config; duplicate keys and malformed YAML are one-line errors."""
    try:
        data = yaml.load(text, Loader=_StrictLoader)  # a SafeLoader subclass: no arbitrary objects
    except DuplicateKeyError as err:
        mark = err.problem_mark
        where = f"line {mark.line + 1}" if mark is not None else "<parse>"
        raise ConfigError(f"{source}: {where}: {err.problem}") from None
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark is not None else "<parse>"
        problem = getattr(err, "problem", None) or str(err).splitlines()[0]
        raise ConfigError(f"{source}: {where}: invalid YAML: {problem}") from None
    except RecursionError:
        # PyYAML composes nested collections recursively; thousands of levels exhaust the stack.
        raise ConfigError(f"{source}: <parse>: invalid YAML: nested too deeply") from None
    return parse_config(data, source)


def load_config(path: str | Path) -> AcrobotConfig:
    path = Path(path)
    return parse_config_text(read_config_text(path), str(path))


def dump_config(config: AcrobotConfig) -> str:
    """The resolved config as YAML (radians, every default filled in)."""
    return yaml.safe_dump(config.model_dump(mode="json"), sort_keys=False)
