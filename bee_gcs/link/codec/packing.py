"""Whole MAVLink 2 frames packed here, not by pymavlink: an onboard log replays as a frame
per record, and pymavlink's pack (a message object per frame) took 20 us of each.

The bytes are pymavlink's own (tests/replay/test_packing.py): the payload in wire
order, its trailing zero bytes trimmed down to one (MAVLink 2), sequence number 0
(what pymavlink's pack() gives without send()), the CRC-16/MCRF4XX with the
message's CRC_EXTRA. `frames_bytes` packs a whole block of one message at once
with numpy, the CRC included.
"""

from __future__ import annotations

import struct
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from pymavlink.generator.mavcrc import mcrf4xx, x25crc  # mcrf4xx: fastcrc's, if installed

from bee_gcs.link.codec.frames import V2_HEADER, V2_MAGIC, message_id

_CRC = struct.Struct("<H")
_NUMPY_OF = {"b": "i1", "B": "u1", "h": "<i2", "H": "<u2", "i": "<i4", "I": "<u4",
             "q": "<i8", "Q": "<u8", "f": "<f4", "d": "<f8", "s": "S", "c": "S1"}  # fmt: skip


def frame_bytes(sysid: int, compid: int, name: str, **fields: Any) -> bytes:
    """A whole unsigned MAVLink 2 frame of message `name` from (sysid, compid).

    For facts that did not come over a link (an onboard log's records, as replay
    reads them) but must travel the same way as logged frames. Unnamed fields are 0.
    """
    return _packer(name).pack(sysid, compid, fields)


def frames_bytes(
    sysid: int, compid: int, name: str, columns: Mapping[str, Sequence[Any] | np.ndarray]
) -> list[bytes]:
    """`frame_bytes` of each row of `columns` (field: one value per frame), packed at once."""
    return _packer(name).pack_block(sysid, compid, columns)


def _packer(name: str) -> _Packer:
    packer = _PACKERS.get(name)
    if packer is None:
        packer = _PACKERS[name] = _Packer(mavlink.mavlink_map[message_id(name)])
    return packer


class _Packer:
    """One message's layout on the wire: struct's for one frame, numpy's for a block."""

    def __init__(self, cls: Any) -> None:
        self._body = struct.Struct(cls.unpacker.format)
        types = dict(zip(cls.fieldnames, cls.fieldtypes, strict=True))
        self._defaults: list[Any] = []  # every value struct.pack takes, in wire order
        self._at: dict[str, tuple[int, int]] = {}  # field: where its values start, array length
        for f, n in zip(cls.ordered_fieldnames, cls.array_lengths, strict=True):
            self._at[f] = (len(self._defaults), n if types[f] != "char" else 0)
            self._defaults.extend([0] * n if n and types[f] != "char" else [b"" if n else 0])
        self._dtype = _wire_dtype(cls.unpacker.format, cls.ordered_fieldnames)
        self._msgid = cls.id
        self._crc_extra = cls.crc_extra

    def pack(self, sysid: int, compid: int, fields: Mapping[str, Any]) -> bytes:
        values = self._defaults.copy()
        for f, value in fields.items():
            at, n = self._at[f]
            if n:
                values[at : at + n] = value
            else:
                values[at] = value
        payload = self._body.pack(*values).rstrip(b"\0") or b"\0"
        msgid = self._msgid
        head = V2_HEADER.pack(
            V2_MAGIC, len(payload), 0, 0, 0, sysid, compid, msgid & 0xFFFF, msgid >> 16
        )
        crc = _crc(head[1:] + payload + bytes([self._crc_extra]))
        return head + payload + _CRC.pack(crc)

    def pack_block(
        self, sysid: int, compid: int, columns: Mapping[str, Sequence[Any] | np.ndarray]
    ) -> list[bytes]:
        n = len(next(iter(columns.values()), ()))
        rows = np.zeros(n, self._dtype)
        for f, values in columns.items():
            rows[f] = values
        size = self._dtype.itemsize
        payload = rows.view(np.uint8).reshape(n, size)
        nonzero = payload != 0
        last = size - np.argmax(nonzero[:, ::-1], axis=1)
        lengths = np.where(nonzero.any(axis=1), last, 1)
        head = V2_HEADER.size
        width = head + size + _CRC.size
        out = np.zeros((n, width), np.uint8)
        out[:, 0] = V2_MAGIC
        out[:, 1] = lengths
        out[:, 5], out[:, 6] = sysid, compid
        out[:, 7:10] = np.frombuffer(self._msgid.to_bytes(3, "little"), np.uint8)
        out[:, head : head + size] = payload
        crc = np.full(n, 0xFFFF, np.uint32)
        for j in range(1, head + size):
            crc = np.where(j < head + lengths, _accumulate(crc, out[:, j]), crc)
        crc = _accumulate(crc, np.full(n, self._crc_extra, np.uint8))
        row = np.arange(n)
        out[row, head + lengths] = crc & 0xFF
        out[row, head + lengths + 1] = crc >> 8
        blob = out.tobytes()
        starts = (row * width).tolist()
        return [
            blob[a : a + b] for a, b in zip(starts, (lengths + width - size).tolist(), strict=True)
        ]


def _accumulate(crc: np.ndarray, byte: np.ndarray) -> np.ndarray:
    """CRC-16/MCRF4XX of one more byte, for every row at once (mavcrc's step)."""
    tmp = byte.astype(np.uint32) ^ (crc & 0xFF)
    tmp = (tmp ^ (tmp << 4)) & 0xFF
    out: np.ndarray = (crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)
    return out


def _crc(data: bytes) -> int:
    return int(x25crc(data).crc) if mcrf4xx is None else int(mcrf4xx(data, 0xFFFF))


def _wire_dtype(fmt: str, names: Sequence[str]) -> np.dtype:
    """The numpy dtype of a payload in pymavlink's struct format (packed, little-endian)."""
    fields: list[tuple[str, str] | tuple[str, str, int]] = []
    count = ""
    for ch in fmt.lstrip("<"):
        if ch.isdigit():
            count += ch
            continue
        name = names[len(fields)]
        if ch == "s":
            fields.append((name, f"S{count or 1}"))
        elif count:
            fields.append((name, _NUMPY_OF[ch], int(count)))
        else:
            fields.append((name, _NUMPY_OF[ch]))
        count = ""
    return np.dtype(fields)


_PACKERS: dict[str, _Packer] = {}
