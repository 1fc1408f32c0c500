"""Columnar reading of logs: chosen fields of chosen topics as numpy arrays, fast.

Used by `analyze` and `audit`, where a one-hour 1 kHz log holds ~15 M messages.
Chunks are decoded one at a time (bounded memory), the message index locates
each topic's payloads without a Python loop, and the payloads of our numeric
topics are parsed in bulk (``recorder.payloads``); anything unusual takes the
general JSON path. Large files are split across processes by chunk.
"""

from __future__ import annotations

import multiprocessing
import os
import threading
from collections.abc import Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from acrobot_hil.recorder.loginfo import LogInfo, TopicInfo
from acrobot_hil.recorder.mcaprecords import RECORD_SIZE_LIMIT
from acrobot_hil.recorder.payloads import NumericLayouts, batch_columns
from acrobot_hil.recorder.reader import LogReader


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
    layouts: NumericLayouts = {}
    pieces: list[_Piece] = []
    for batch in reader.batches(part, nparts):
        try:
            per_topic = batch_columns(reader, batch, wanted, objs, layouts)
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
