"""Decoding one chunk's payloads into columns, fast: the numeric topics' JSON parsed in bulk (one regex pass
over the concatenated payloads, ``_NumericLayout``), anything unusual through the general JSON path."""

from __future__ import annotations

import itertools
import json
import math
import operator
import re
from collections.abc import Iterator, Mapping, Sequence
from typing import Any

import numpy as np

from acrobot_hil.recorder.mcaprecords import ChunkBatch, locate_messages
from acrobot_hil.recorder.reader import LogReader, decode_one
from acrobot_hil.recorder.topics import SPECS

__all__ = ["NumericLayouts", "batch_columns"]

NumericLayouts = dict[Any, "_NumericLayout | None"]  # per topic (and per key set): the bulk decoder, if any


def _gather(buf: bytes, start: np.ndarray, end: np.ndarray) -> bytes:
    """The payloads ``buf[start[i]:end[i]]`` concatenated, without a Python-level loop."""
    lens = end - start
    total = int(lens.sum())
    if total == 0:
        return b""
    b = np.frombuffer(buf, dtype=np.uint8)
    rel = np.arange(total, dtype=np.int64) - np.repeat(np.cumsum(lens) - lens, lens)
    return bytes(b[np.repeat(start, lens) + rel].tobytes())


def _bulk_json(joined: bytes, n: int) -> list[Any] | None:
    """Decode n concatenated JSON objects as one array literal (much faster than n json.loads).

    None if the payloads are not n plain objects (the caller then decodes one by one).
    """
    if n == 0:
        return []
    # Each boundary between two objects is exactly one "}{"; any other occurrence
    # sits inside a string value, which the replace below would corrupt.
    if joined.count(b"}{") != n - 1:
        return None
    try:
        items = json.loads(b"[" + joined.replace(b"}{", b"},{") + b"]")
    except ValueError:
        return None
    if not isinstance(items, list) or len(items) != n:
        return None
    return items


_NUMERIC_TYPES = {"number", "integer", "boolean", "null"}


_JSON_WORDS = {b"null": math.nan, b"true": 1.0, b"false": 0.0}


def _json_scalar(token: bytes) -> float:
    word = _JSON_WORDS.get(token)
    return float(token) if word is None else word


class _NumericLayout:
    """Fast decoding of a topic's numeric fields, for payloads written in schema order.

    One regular expression, ``{"k1":(v1),...,"kn":(vn)}`` with the schema's keys
    in order (numbers/booleans/null where the schema has them, plain strings
    without quotes, escapes, commas, colons or braces where it has strings),
    is run over the whole decompressed chunk: it finds every payload of the
    topic without a Python loop, and numpy parses all captured numbers at once.
    The result is used only if it found exactly the indexed number of messages
    and the matches cover exactly the payloads' bytes; otherwise the batch takes
    the general JSON path, so the fast path cannot misattribute values.
    """

    def __init__(self, keys: Sequence[str], is_string: Sequence[bool]) -> None:
        self.keys = list(keys)
        self.numeric = [i for i, st in enumerate(is_string) if not st]
        parts = [
            f'"{re.escape(k)}":' + ('"([^"\\\\,:{}]*)"' if st else '([^,{}"]*)')
            for k, st in zip(self.keys, is_string, strict=True)
        ]
        self.pattern = re.compile(("\\{" + ",".join(parts) + "\\}").encode())
        # Bytes of one payload outside the captured values: braces, keys, commas, string quotes.
        self.template_len = 2 + sum(len(f'"{k}":') for k in self.keys) + len(self.keys) - 1 + 2 * sum(is_string)
        self.pick = operator.itemgetter(*self.numeric) if len(self.numeric) > 1 else None

    def decode(self, buf: bytes, n: int, payload_bytes: int) -> np.ndarray | None:
        """(n, number of numeric fields) values, or None if the chunk does not fit the layout."""
        k = len(self.numeric)
        if n == 0:
            return np.zeros((0, k))
        rows = self.pattern.findall(buf)
        if len(rows) != n:
            return None
        if len(self.keys) == 1:
            rows = [(r,) for r in rows]
        captured = sum(map(len, itertools.chain.from_iterable(rows)))
        if captured + n * self.template_len != payload_bytes:
            return None
        values: Iterator[bytes]
        if self.pick is not None and k < len(self.keys):
            values = itertools.chain.from_iterable(map(self.pick, rows))
        elif k == 1 and len(self.keys) > 1:
            idx = self.numeric[0]
            values = (r[idx] for r in rows)
        else:
            values = itertools.chain.from_iterable(rows)
        tokens = list(values)
        try:
            parsed = np.fromiter(map(float, tokens), np.float64, n * k)  # float() parses bytes in C
        except ValueError:
            try:
                parsed = np.fromiter(map(_json_scalar, tokens), np.float64, n * k)
            except ValueError:
                return None
        return parsed.reshape(n, k)


def _numeric_layout(topic: str, keys: Sequence[str] | None = None) -> _NumericLayout | None:
    """The layout of payloads with exactly ``keys`` (default: every schema field), in that order."""
    spec = SPECS.get(topic)
    if spec is None:
        return None
    names = list(spec.fields) if keys is None else list(keys)
    is_string = []
    for name in names:
        f = spec.fields.get(name)
        if f is None:
            return None
        if f.json_type in _NUMERIC_TYPES:
            is_string.append(False)
        elif f.json_type == "string":
            is_string.append(True)
        else:
            return None
    return _NumericLayout(names, is_string) if names else None


def _payload_keys(buf: bytes, start: int, end: int) -> tuple[str, ...] | None:
    try:
        obj = json.loads(buf[start:end])
    except ValueError:
        return None
    return tuple(obj) if isinstance(obj, dict) else None


def batch_columns(
    reader: LogReader,
    batch: ChunkBatch,
    wanted: Mapping[str, Sequence[str]],
    objs: set[str],
    layouts: NumericLayouts,
) -> dict[str, tuple[np.ndarray, dict[str, np.ndarray]]]:
    buf = batch.buf
    info = reader.info
    out: dict[str, tuple[np.ndarray, dict[str, np.ndarray]]] = {}
    for cid, (lt, s, e) in locate_messages(batch).items():
        topic = info.channels.get(cid)
        if topic is None or topic not in wanted:
            continue
        if reader.channel_encoding.get(cid) != "json":
            info.skipped_encodings.add(reader.channel_encoding.get(cid, "?"))
            continue
        n = len(lt)
        cols: dict[str, np.ndarray] = {}
        if topic not in layouts:
            layouts[topic] = _numeric_layout(topic)
        layout = layouts[topic]
        table = None
        if not (objs & set(wanted[topic])):
            payload_bytes = int((e - s).sum())
            if layout is not None:
                table = layout.decode(buf, n, payload_bytes)
            if table is None and n:
                # Absent values are omitted, so a topic may be written with fewer keys than its schema has
                # (e.g. /acrobot/com without T_s, R_s outside the kapitza law): try the first payload's keys.
                keys = _payload_keys(buf, int(s[0]), int(e[0]))
                if keys is not None:
                    if (topic, keys) not in layouts:
                        layouts[topic, keys] = _numeric_layout(topic, keys)
                    layout = layouts[topic, keys]
                    if layout is not None:
                        table = layout.decode(buf, n, payload_bytes)
        if table is not None and layout is not None:
            for name in wanted[topic]:
                if name in layout.keys and layout.keys.index(name) in layout.numeric:
                    cols[name] = table[:, layout.numeric.index(layout.keys.index(name))].copy()
                else:
                    cols[name] = np.full(n, np.nan)
            out[topic] = (lt, cols)
            continue
        items = _bulk_json(_gather(buf, s, e), n)
        if items is None:
            items = [decode_one(buf[a:b]) for a, b in zip(s.tolist(), e.tolist(), strict=True)]
        for name in wanted[topic]:
            values = [d.get(name) if isinstance(d, dict) else None for d in items]
            if name in objs:
                cols[name] = np.array(values, dtype=object)
            else:
                try:
                    cols[name] = np.array(values, dtype=np.float64)
                except (TypeError, ValueError):
                    cols[name] = np.array([_as_float(v) for v in values], dtype=np.float64)
        out[topic] = (lt, cols)
    return out


def _as_float(v: Any) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return float("nan")
