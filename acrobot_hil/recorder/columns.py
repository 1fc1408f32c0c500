"""Columnar reading of logs: chosen fields of chosen topics as numpy arrays, fast.

Used by `analyze` and `audit`, where a one-hour 1 kHz log holds ~15 M messages.
Chunks are decoded one at a time (bounded memory), the message index locates
each topic's payloads without a Python loop, and the payloads of our numeric
topics are parsed in bulk (see ``_NumericLayout``); anything unusual takes the
general JSON path. Large files are split across processes by chunk.
"""

from __future__ import annotations

import itertools
import json
import math
import multiprocessing
import operator
import os
import re
import threading
from collections.abc import Iterator, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from acrobot_hil.recorder.reader import (
    RECORD_SIZE_LIMIT,
    LogInfo,
    LogReader,
    TopicInfo,
    _ChunkBatch,
    _decode_one,
    locate_messages,
)
from acrobot_hil.recorder.topics import SPECS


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


@dataclass
class Columns:
    """One topic's messages as arrays: ``t`` (s since run start), ``log_time`` (ns), and the fields."""

    topic: str
    t: np.ndarray
    log_time: np.ndarray
    fields: dict[str, np.ndarray]

    def __len__(self) -> int:
        return len(self.t)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.fields[name]


_Piece = tuple[int, str, np.ndarray, dict[str, np.ndarray]]  # chunk offset, topic, log_time, columns
PARALLEL_MIN_BYTES = 32 << 20


def _read_part(
    path: Path,
    wanted: Mapping[str, Sequence[str]],
    record_size_limit: int,
    object_fields: Sequence[str],
    part: int,
    nparts: int,
) -> tuple[list[_Piece], LogInfo]:
    reader = LogReader(path, record_size_limit)
    info = reader.info
    objs = set(object_fields)
    layouts: dict[Any, _NumericLayout | None] = {}
    pieces: list[_Piece] = []
    for batch in reader.batches(part, nparts):
        try:
            per_topic = _batch_columns(reader, batch, wanted, objs, layouts)
        except ValueError as err:
            info.truncated_at = batch.offset
            info.problem = f"undecodable message in chunk at byte {batch.offset}: {err}"
            break
        pieces.extend((batch.offset, topic, lt, cols) for topic, (lt, cols) in per_topic.items())
    return pieces, info


def read_columns(
    path: str | Path,
    wanted: Mapping[str, Sequence[str]],
    record_size_limit: int = RECORD_SIZE_LIMIT,
    object_fields: Sequence[str] = (),
    workers: int | None = None,
) -> tuple[dict[str, Columns], LogInfo]:
    """Read the named fields of the named topics into numpy arrays, chunk by chunk.

    Numeric fields become float64 (absent, or null in older logs → NaN; bool → 0/1); names in
    ``object_fields`` are kept as Python objects (strings). Topics absent from
    the log are absent from the result. Memory is the size of the requested
    columns plus one chunk per worker. Files over 32 MiB are decoded by
    ``workers`` processes (default: up to 4, one per CPU), each taking every
    n-th chunk; a damaged chunk stops the result at that chunk whichever
    worker found it.
    """
    path = Path(path)
    LogReader(path, record_size_limit)  # one-line LogError for a missing file, before any worker starts
    size = path.stat().st_size
    if workers is None:
        workers = min(4, os.cpu_count() or 1) if size >= PARALLEL_MIN_BYTES else 1
    workers = max(1, workers)
    if workers == 1:
        results = [_read_part(path, wanted, record_size_limit, object_fields, 0, 1)]
    else:
        ctx = multiprocessing.get_context("fork" if threading.active_count() == 1 else "spawn")
        args = [(path, dict(wanted), record_size_limit, tuple(object_fields), i, workers) for i in range(workers)]
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
            results = list(pool.map(_read_part_star, args))
    info = results[0][1]
    stops = [(r[1].truncated_at, r[1].problem) for r in results if r[1].truncated_at is not None]
    if stops:
        info.truncated_at, info.problem = min(stops, key=lambda x: x[0] or 0)
    info.complete = all(r[1].complete for r in results)
    limit = info.truncated_at if info.truncated_at is not None else size + 1
    times: dict[str, list[np.ndarray]] = {}
    parts: dict[str, dict[str, list[np.ndarray]]] = {}
    all_pieces = sorted((p for pieces, _ in results for p in pieces), key=lambda p: p[0])  # file order
    results = [([], r[1]) for r in results]
    for offset, topic, lt, cols in all_pieces:
        if offset >= limit:
            continue
        times.setdefault(topic, []).append(lt)
        dest = parts.setdefault(topic, {})
        for name, arr in cols.items():
            dest.setdefault(name, []).append(arr)
    del all_pieces
    _count_topics(info, times)
    start = info.start_ns
    result: dict[str, Columns] = {}
    for topic in list(times):
        lt = np.concatenate(times.pop(topic))
        # Workers return their chunks interleaved; pieces are concatenated once and sorted only if needed.
        order = None if np.all(np.diff(lt) >= 0) else np.argsort(lt, kind="stable")
        cols = {}
        for name, arrs in parts.pop(topic, {}).items():
            col = np.concatenate(arrs)
            arrs.clear()
            cols[name] = col if order is None else col[order]
        if order is not None:
            lt = lt[order]
        result[topic] = Columns(topic, (lt - start) / 1e9, lt, cols)
    return result, info


def _read_part_star(args: tuple[Any, ...]) -> tuple[list[_Piece], LogInfo]:
    return _read_part(*args)


def _count_topics(info: LogInfo, times: Mapping[str, list[np.ndarray]]) -> None:
    for topic, lts in times.items():
        ti = info.topics.setdefault(topic, TopicInfo())
        for lt in lts:
            if len(lt) == 0:
                continue
            ti.count += len(lt)
            lo, hi = int(lt.min()), int(lt.max())
            ti.first_ns = lo if ti.first_ns is None else min(ti.first_ns, lo)
            ti.last_ns = hi if ti.last_ns is None else max(ti.last_ns, hi)


def _batch_columns(
    reader: LogReader,
    batch: _ChunkBatch,
    wanted: Mapping[str, Sequence[str]],
    objs: set[str],
    layouts: dict[Any, _NumericLayout | None],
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
            items = [_decode_one(buf[a:b]) for a, b in zip(s.tolist(), e.tolist(), strict=True)]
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
