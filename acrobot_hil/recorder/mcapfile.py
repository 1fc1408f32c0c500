"""What every recorder backend writes: JSON message bodies, schemas, channels, metadata, attachment.

Kept free of the config models (pydantic) so the writer process starts quickly.
"""

from __future__ import annotations

import json
import math
import time
import zlib
from collections.abc import Mapping
from typing import IO, Any

from mcap.writer import CompressionType, Writer

from acrobot_hil.recorder import topics
from acrobot_hil.recorder.metadata import (
    CONFIG_ATTACHMENT_NAME,
    CONFIG_METADATA_NAME,
    RECORDER_METADATA_NAME,
    RUN_METADATA_NAME,
)

PROFILE = ""  # no ROS profile: plain json + jsonschema


def start_mcap(
    file: IO[bytes],
    run_metadata: Mapping[str, str],
    config_yaml: str | None,
    start_ns: int,
    chunk_size: int,
    compression: CompressionType,
    channels: topics.ChannelTable | None = None,
) -> tuple[Writer, dict[str, int]]:
    """Open an MCAP writer on ``file`` with a schema and channel per declared topic; returns it and topic → channel id.

    ``channels``: ``topics.channel_table(...)`` (the writer process gets it from its parent); None = every topic.
    """
    writer = Writer(file, chunk_size=chunk_size, compression=compression)
    writer.start(profile=PROFILE, library="acrobot-hil recorder")
    channel_of: dict[str, int] = {}
    for name, schema_name, schema in topics.channel_table() if channels is None else channels:
        schema_id = writer.register_schema(schema_name, "jsonschema", schema)
        channel_of[name] = writer.register_channel(name, "json", schema_id)
    writer.add_metadata(RUN_METADATA_NAME, dict(run_metadata))
    if config_yaml is not None:
        crc = f"{zlib.crc32(config_yaml.encode()):08x}"
        writer.add_metadata(CONFIG_METADATA_NAME, {"format": "yaml", "yaml": config_yaml, "crc32": crc})
        writer.add_attachment(
            create_time=time.time_ns(),
            log_time=start_ns,
            name=CONFIG_ATTACHMENT_NAME,
            media_type="application/yaml",
            data=config_yaml.encode(),
        )
    return writer, channel_of


def add_recorder_metadata(
    writer: Writer, queued: int, written: int, dropped: int, encode_errors: int, dropped_by_topic: Mapping[str, int]
) -> None:
    writer.add_metadata(
        RECORDER_METADATA_NAME,
        {
            "queued": str(queued),
            "written": str(written),
            "dropped": str(dropped),
            "encode_errors": str(encode_errors),
            "dropped_by_topic": json.dumps(dict(dropped_by_topic), sort_keys=True),
        },
    )


def _json_default(obj: Any) -> Any:
    # numpy scalars and arrays, without importing numpy here.
    item = getattr(obj, "item", None)
    if callable(item):
        tolist = getattr(obj, "tolist", None)
        return tolist() if callable(tolist) and getattr(obj, "ndim", False) else item()
    raise TypeError(f"{type(obj).__name__} is not JSON serialisable")


def _present(obj: Any) -> Any:
    """``obj`` without None or non-finite values: such keys are omitted (absent = not available); in a list
    they stay, as null, to keep positions."""
    if isinstance(obj, dict):
        return {k: _present(v) for k, v in obj.items() if v is not None and not _non_finite(v)}
    if isinstance(obj, list | tuple):
        return [None if _non_finite(v) else _present(v) for v in obj]
    return obj


def _non_finite(v: Any) -> bool:
    return isinstance(v, float) and not math.isfinite(v)


# One encoder for the process: json.dumps() with options builds a new one per call.
_ENCODER = json.JSONEncoder(separators=(",", ":"), allow_nan=False, default=_json_default)
_LAX_ENCODER = json.JSONEncoder(default=_json_default)


def encode(msg: Mapping[str, Any]) -> bytes:
    """Compact JSON in which a None or non-finite value's key is omitted (JSON has no NaN; schemas have no null)."""
    try:
        text = _ENCODER.encode(msg)
    except ValueError:  # a non-finite float (numpy ones included, via the lax encoder's round trip)
        return _ENCODER.encode(_present(json.loads(_LAX_ENCODER.encode(msg)))).encode()
    if ":null" in text:  # a None value (or a string that contains ':null': the slow path is right for it too)
        return _ENCODER.encode(_present(json.loads(text))).encode()
    return text.encode()
