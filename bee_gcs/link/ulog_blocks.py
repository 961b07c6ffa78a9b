"""A ULog's topics as numpy columns, read in chunks: only the topics and fields replay uses.

pyulog keeps the whole file and every field of the topics it is asked for, and
builds a Python object per message on the way (a quarter of a second per 100,000
messages). Here a chunk at a time: each message's header is read by
`struct.unpack_from`, the data messages of the wanted topics are gathered as bytes,
and each topic's block of same-size records becomes its wanted columns at once
(a numpy dtype of just those fields at their offsets), so what is kept is those
columns, not the file. A log this reader does not vouch for reading as pyulog does
(damage, appended data, a record of another size, a topic subscribed twice) gives
None: link.ulog then reads it with pyulog, which resynchronises past damage.
"""

from __future__ import annotations

import struct
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

_HEADER = struct.Struct("<7sBQ")  # magic, version, start timestamp
_MAGIC = b"ULog\x01\x12\x35"
_DATA = struct.Struct("<HBH")  # size, type, and a data message's msg_id
_ADD_LOGGED = struct.Struct("<BH")  # multi_id, msg_id
_CHUNK_BYTES = 1 << 20
# ULog's definitions section ends at the first subscription or logged string.
_DATA_SECTION_STARTS = frozenset(b"ALC")
# What pyulog reads in each section without counting it as damage.
_DEFINITIONS_KINDS = frozenset(b"BFIMPQ")
_DATA_KINDS = frozenset(b"IMPQALCDOS")
_PARAMETER_TYPES = {"int32_t": "<i", "float": "<f"}
_TYPES = {
    "int8_t": ("i1", 1), "uint8_t": ("u1", 1), "int16_t": ("<i2", 2), "uint16_t": ("<u2", 2),
    "int32_t": ("<i4", 4), "uint32_t": ("<u4", 4), "int64_t": ("<i8", 8), "uint64_t": ("<u8", 8),
    "float": ("<f4", 4), "double": ("<f8", 8), "bool": ("u1", 1), "char": ("S1", 1),
}  # fmt: skip


@dataclass(frozen=True)
class UlogColumns:
    """The wanted topics of one ULog (multi_id 0): name -> field -> column."""

    topics: Mapping[str, Mapping[str, np.ndarray]]
    parameters: Mapping[str, float]  # the initial ones, from the definitions section
    last_timestamp_us: int  # pyulog's last_timestamp: the latest of the wanted topics'


class _Unvouched(Exception):
    """Something this reader leaves to pyulog."""


class _Topic:
    """One subscription's records: the wanted fields' columns, block by block."""

    def __init__(self, spec: dict[str, Any], full_size: int) -> None:
        self.spec = spec  # np.dtype's names, formats, offsets and the smallest itemsize
        self.full_size = full_size
        self.record: np.dtype | None = None  # the spec at the size this log's records have
        self.pending = bytearray()
        self.blocks: list[dict[str, np.ndarray]] = []  # a chunk's: field: values

    def add(self, record: memoryview) -> None:
        n = len(record)
        if self.record is None or n != self.record.itemsize:
            if self.record is not None or n < self.spec["itemsize"] or n > self.full_size:
                raise _Unvouched("a record of another size")
            self.record = np.dtype({**self.spec, "itemsize": n})  # type: ignore[call-overload]
        self.pending += record

    def flush(self) -> None:
        if self.pending and self.record is not None:
            records = np.frombuffer(self.pending, dtype=self.record)
            self.blocks.append({n: records[n].copy() for n in self.spec["names"]})
            self.pending = bytearray()

    def columns(self) -> dict[str, np.ndarray]:
        self.flush()
        names, formats = self.spec["names"], self.spec["formats"]
        if not self.blocks:
            return {n: np.zeros(0, f) for n, f in zip(names, formats, strict=True)}
        # A field at a time, its blocks let go as it is joined: not every column twice.
        return {n: np.concatenate([b.pop(n) for b in self.blocks]) for n in names}


def read_columns(path: Path, topics: Mapping[str, Sequence[str]]) -> UlogColumns | None:
    """The `topics` (name -> fields, each a top-level field of its format) of a ULog, or
    None when pyulog should read it."""
    with path.open("rb") as file:
        try:
            return _read(file, topics)
        except (_Unvouched, struct.error, ValueError, KeyError, UnicodeDecodeError):
            return None


def _read(file: BinaryIO, wanted: Mapping[str, Sequence[str]]) -> UlogColumns:
    magic, _, start_us = _HEADER.unpack(file.read(_HEADER.size))
    if magic != _MAGIC:
        raise _Unvouched("not a ULog header")
    formats: dict[str, str] = {}
    parameters: dict[str, float] = {}
    subscribed: dict[int, tuple[str, int, _Topic | None]] = {}  # msg_id: name, multi_id, records
    sinks: dict[int, _Topic] = {}  # the wanted ones'
    data_section = False
    buf = b""
    while True:
        chunk = file.read(_CHUNK_BYTES)
        buf += chunk
        view = memoryview(buf)
        at, end = 0, len(buf)
        while at + 5 <= end:
            size, kind, msg_id = _DATA.unpack_from(buf, at)  # msg_id: a 'D' message's
            body_at, next_at = at + 3, at + 3 + size
            if next_at > end:
                break
            if kind == 0x44:  # 'D', the bulk: first, and kept short
                sink = sinks.get(msg_id)
                if sink is not None:
                    sink.add(view[body_at + 2 : next_at])
                elif msg_id not in subscribed:
                    raise _Unvouched("data of no subscription")
            else:
                if not data_section and kind in _DATA_SECTION_STARTS:
                    data_section = True
                if kind not in (_DATA_KINDS if data_section else _DEFINITIONS_KINDS):
                    raise _Unvouched(f"message type {kind}")
                body = bytes(view[body_at:next_at])
                if kind == 0x42 and body[8] & 1:  # 'B': incompat flag DATA_APPENDED
                    raise _Unvouched("data appended")
                if kind == 0x46:  # 'F'
                    name, _, fields = body.decode().partition(":")
                    formats[name] = fields
                elif kind == 0x50 and not data_section:  # 'P': an initial parameter
                    _parameter(body, parameters)
                elif kind == 0x41:  # 'A'
                    _subscribe(body, formats, wanted, subscribed, sinks)
            at = next_at
        view.release()
        buf = buf[at:]
        for topic in sinks.values():
            topic.flush()  # the chunk's records as columns: the chunk's bytes can go
        if not chunk:
            break
    if buf:
        raise _Unvouched("a message cut short")
    return _columns(subscribed, parameters, start_us)


def _columns(
    subscribed: Mapping[int, tuple[str, int, _Topic | None]],
    parameters: dict[str, float],
    start_us: int,
) -> UlogColumns:
    topics: dict[str, dict[str, np.ndarray]] = {}
    last_us = start_us
    for name, multi_id, topic in subscribed.values():
        if topic is None:
            continue
        columns = topic.columns()
        if len(columns["timestamp"]):
            last_us = max(last_us, int(columns["timestamp"].max()))
            if multi_id == 0:
                if name in topics:
                    raise _Unvouched("a topic subscribed twice")
                topics[name] = columns
    return UlogColumns(topics, parameters, last_us)


def _parameter(body: bytes, parameters: dict[str, float]) -> None:
    key = body[1 : 1 + body[0]].decode()
    kind, _, name = key.partition(" ")
    unpack = _PARAMETER_TYPES.get(kind)
    if unpack is not None:
        (parameters[name],) = struct.unpack(unpack, body[1 + body[0] :])


def _subscribe(
    body: bytes,
    formats: Mapping[str, str],
    wanted: Mapping[str, Sequence[str]],
    subscribed: dict[int, tuple[str, int, _Topic | None]],
    sinks: dict[int, _Topic],
) -> None:
    multi_id, msg_id = _ADD_LOGGED.unpack_from(body)
    name = body[_ADD_LOGGED.size :].decode()
    if msg_id in subscribed:
        raise _Unvouched("a message id subscribed twice")
    if name in wanted:
        spec, full_size = _spec(formats, name, ("timestamp", *wanted[name]))
        sinks[msg_id] = _Topic(spec, full_size)
    subscribed[msg_id] = (name, multi_id, sinks.get(msg_id))


def _spec(
    formats: Mapping[str, str], name: str, fields: Sequence[str]
) -> tuple[dict[str, Any], int]:
    """The numpy dtype spec of the fields of `name` present in its format, at their offsets,
    its itemsize pyulog's smallest record (without trailing padding); and the format's whole
    size."""
    offsets: dict[str, tuple[str, int]] = {}
    at = unpadded = 0
    for field in formats[name].split(";"):
        if not field:
            continue
        kind, field_name = field.split(" ")
        base, _, count = kind.partition("[")
        n = int(count[:-1]) if count else 1
        if base in _TYPES:
            code, size = _TYPES[base]
        else:  # a nested format
            code, size = "", _size(formats, base)
        if field_name in fields and code and n == 1:
            offsets[field_name] = (code, at)
        at += size * n
        if not field_name.startswith("_padding"):
            unpadded = at
    names = [f for f in fields if f in offsets]
    spec = {
        "names": names,
        "formats": [offsets[f][0] for f in names],
        "offsets": [offsets[f][1] for f in names],
        "itemsize": unpadded,
    }
    return spec, at


def _size(formats: Mapping[str, str], name: str) -> int:
    total = 0
    for field in formats[name].split(";"):
        if field:
            kind = field.split(" ")[0]
            base, _, count = kind.partition("[")
            size = _TYPES[base][1] if base in _TYPES else _size(formats, base)
            total += size * (int(count[:-1]) if count else 1)
    return total
