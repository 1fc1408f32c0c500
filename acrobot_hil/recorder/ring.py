"""Shared-memory ring of length-prefixed records between the control process and the writer process.

One producer side (all producing threads of the control process, serialised by a
``threading.Lock`` there) and one consumer (the writer process), so the ring needs
no cross-process lock: the producer copies a record in and only then publishes the
new ``head``; the consumer reads up to ``head`` and only then publishes ``tail``.
Each index is an aligned 8-byte word written with one ``struct.pack_into``, which
on the platforms we run on (x86-64, aarch64) is a single store, so a reader never
sees half an index. Why no cross-process lock: a writer process preempted while
holding it would stall the real-time loop.

Layout: a 256-byte header of u64 counters, then ``capacity`` bytes of records,
each 8-byte aligned: ``<I length, B kind, B channel, 2x pad, d t>`` then the
payload. ``kind`` says how the payload was serialised: fixed numeric fields packed
with the topic's struct (cheap, no allocation of a dict on the consumer side
until it encodes JSON; a None number travels as NaN), or a pickle of
the message for topics with strings or for any message that does not match its
topic's fixed layout.
"""

from __future__ import annotations

import operator
import pickle
import struct
from collections.abc import Mapping
from typing import Any

from acrobot_hil.recorder import topics

# Header word offsets (bytes). Producer and consumer words sit on separate cache lines so that neither
# side's stores invalidate the line the other side keeps reading. HEAD and QUEUED are adjacent so the
# producer publishes both in one store.
HEAD = 0  # producer: bytes ever written (monotonic, includes wrap padding)
QUEUED = 8  # producer: records ever accepted
DROPPED = 16  # producer: records dropped (ring full or closed)
TAIL = 128  # consumer: bytes ever consumed
CONSUMED = 136  # consumer: records ever taken out
WRITTEN = 144  # consumer: records written to the MCAP file
ENCODE_ERRORS = 152  # consumer: records that could not be encoded
HEADER = 256

REC = struct.Struct("<IBBxxd")  # length (incl. this header, unpadded), kind, channel index, t
WRAP = 0  # a length of 0 means "the rest of the ring is padding, continue at offset 0"
KIND_STRUCT = 1
KIND_PICKLE = 2

_U64 = struct.Struct("<Q")
_U64X2 = struct.Struct("<QQ")


def align8(n: int) -> int:
    return (n + 7) & ~7


class TopicCodec:
    """Fixed layout of one topic's fields when every field is numeric or boolean."""

    __slots__ = ("bools", "count", "getter", "keys", "length", "packer", "record", "size")

    def __init__(self, keys: tuple[str, ...], fmt: str, bools: tuple[int, ...]) -> None:
        self.keys = keys
        self.getter = operator.itemgetter(*keys)  # every fixed topic has >= 2 fields: returns a tuple
        self.packer = struct.Struct("<" + fmt)
        self.record = struct.Struct(REC.format + fmt)  # header and fields in one pack_into
        self.length = self.record.size
        self.size = align8(self.record.size)
        self.bools = bools
        self.count = len(keys)


def _codec(spec: topics.TopicSpec) -> TopicCodec | None:
    fmt, bools = "", []
    for i, f in enumerate(spec.fields.values()):
        if f.json_type == "number":
            fmt += "d"  # a None number travels as NaN; the JSON side omits the key for both
        elif f.json_type == "integer" and f.required:
            fmt += "q"
        elif f.json_type == "boolean" and f.required:
            fmt += "b"
            bools.append(i)
        else:
            return None  # strings, integers or booleans that may be absent: pickle
    return TopicCodec(tuple(spec.fields), fmt, tuple(bools))


# Channel index i is the position of the topic in topics.ALL_TOPICS on both sides of the ring.
CODECS: tuple[TopicCodec | None, ...] = tuple(_codec(topics.SPECS[name]) for name in topics.ALL_TOPICS)


def fixed_values(codec: TopicCodec, msg: Mapping[str, Any]) -> tuple[Any, ...] | None:
    """The message's fields in layout order if it has exactly the topic's fields, else None."""
    if len(msg) != codec.count:
        return None
    try:
        values: tuple[Any, ...] = codec.getter(msg)
    except KeyError:
        return None
    return values


def pickled(msg: Mapping[str, Any]) -> bytes:
    # A plain dict as is (the common case, no copy); any other mapping as a plain dict.
    return pickle.dumps(msg if type(msg) is dict else dict(msg), protocol=pickle.HIGHEST_PROTOCOL)


def deserialise(index: int, kind: int, payload: bytes) -> Any:
    """Consumer side: the message as a dict (raises on a damaged payload)."""
    if kind == KIND_STRUCT:
        codec = CODECS[index]
        assert codec is not None
        values: list[Any] = list(codec.packer.unpack_from(payload, REC.size))
        for i in codec.bools:
            values[i] = bool(values[i])
        return dict(zip(codec.keys, values, strict=True))
    return pickle.loads(payload)


class FixedJson:
    """Compact JSON straight from a fixed-layout record, without building a dict (the writer's hot path).

    Same text as ``mcapfile.encode`` of the equivalent dict: floats by ``repr`` (as the json module
    does), a non-finite float's key omitted, booleans as true/false.
    """

    __slots__ = ("kinds", "prefixes", "unpack")

    def __init__(self, codec: TopicCodec) -> None:
        self.prefixes = tuple(f'"{k}":' for k in codec.keys)
        self.kinds = codec.packer.format.lstrip("<")
        self.unpack = codec.record.unpack_from

    def __call__(self, record: bytes) -> bytes:
        out: list[str] = []
        for prefix, kind, v in zip(self.prefixes, self.kinds, self.unpack(record)[4:], strict=True):
            if kind == "d":
                text = repr(v)
                if text[-1] in "nf":  # nan, inf, -inf (finite reprs end in a digit): absent
                    continue
                out.append(prefix + text)
            elif kind == "b":
                out.append(prefix + ("true" if v else "false"))
            else:
                out.append(prefix + repr(v))
        return ("{" + ",".join(out) + "}").encode()


FIXED_JSON: tuple[FixedJson | None, ...] = tuple(None if c is None else FixedJson(c) for c in CODECS)


class RingProducer:
    """Writes records into the ring; the caller holds the producer lock."""

    __slots__ = ("buf", "cap", "head", "queued", "tail_seen")

    def __init__(self, buf: memoryview, capacity: int) -> None:
        self.buf = buf
        self.cap = capacity
        self.head = 0
        self.queued = 0
        self.tail_seen = 0

    def _reserve(self, size: int) -> int:
        """Offset in ``buf`` of ``size`` free contiguous bytes (writing a wrap marker if needed), or -1."""
        cap, head = self.cap, self.head
        pos = head % cap
        room = cap - pos
        need = size if size <= room else room + size
        if head + need - self.tail_seen > cap:
            self.tail_seen = _U64.unpack_from(self.buf, TAIL)[0]  # read the consumer's word only when short
            if head + need - self.tail_seen > cap:
                return -1
        if size > room:
            if room >= REC.size:
                REC.pack_into(self.buf, HEADER + pos, WRAP, 0, 0, 0.0)
            self.head = head + room
            return HEADER
        return HEADER + pos

    def _publish(self, size: int) -> None:
        self.head += size
        self.queued += 1
        _U64X2.pack_into(self.buf, HEAD, self.head, self.queued)  # only after the bytes are in place

    def put_fixed(self, index: int, t: float, codec: TopicCodec, values: tuple[Any, ...]) -> bool:
        """Pack header and fields straight into the ring; False if full. Raises struct.error on a bad value."""
        head, cap, size = self.head, self.cap, codec.size
        pos = head % cap
        if pos + size <= cap and head + size - self.tail_seen <= cap:  # the common case, kept short
            codec.record.pack_into(self.buf, HEADER + pos, codec.length, KIND_STRUCT, index, t, *values)
            self.head = head = head + size
            self.queued = queued = self.queued + 1
            _U64X2.pack_into(self.buf, HEAD, head, queued)  # only after the bytes are in place
            return True
        off = self._reserve(size)
        if off < 0:
            return False
        try:
            codec.record.pack_into(self.buf, off, codec.length, KIND_STRUCT, index, t, *values)
        except BaseException:
            self.head = head  # an unpublished wrap marker may stay behind; the consumer skips it either way
            raise
        self._publish(size)
        return True

    def put_bytes(self, index: int, t: float, payload: bytes) -> bool:
        """Copy a pickled record in; False if full."""
        n = REC.size + len(payload)
        size = align8(n)
        off = self._reserve(size)
        if off < 0:
            return False
        REC.pack_into(self.buf, off, n, KIND_PICKLE, index, t)
        self.buf[off + REC.size : off + n] = payload
        self._publish(size)
        return True

    def publish_dropped(self, dropped: int) -> None:
        _U64.pack_into(self.buf, DROPPED, dropped)


def read_u64(buf: memoryview, offset: int) -> int:
    value: int = _U64.unpack_from(buf, offset)[0]
    return value


def write_u64(buf: memoryview, offset: int, value: int) -> None:
    _U64.pack_into(buf, offset, value)


def ring_records(buf: memoryview, capacity: int, tail: int, head: int, limit: int) -> tuple[list[Any], int]:
    """Consumer side: up to ``limit`` records between ``tail`` and ``head`` as (index, kind, t, payload copy).

    Returns the records and the new tail. Payloads are copied out so the producer may reuse the space.
    """
    out: list[Any] = []
    while tail < head and len(out) < limit:
        pos = tail % capacity
        room = capacity - pos
        if room < REC.size:
            tail += room
            continue
        n, kind, index, t = REC.unpack_from(buf, HEADER + pos)
        if n == WRAP:
            tail += room
            continue
        if n < REC.size or align8(n) > room:  # only a bug could do this; stop rather than decode garbage
            raise RuntimeError(f"recorder ring damaged at offset {pos} (record length {n})")
        start = HEADER + pos + REC.size
        # Struct payloads keep their record header (unpacked from offset REC.size); pickles do not.
        first = HEADER + pos if kind == KIND_STRUCT else start
        out.append((index, kind, t, bytes(buf[first : HEADER + pos + n])))
        tail += align8(n)
    return out, tail
