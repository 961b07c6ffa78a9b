"""A ULog (PX4's onboard log format) written incrementally: header, definitions, data.

The format (docs.px4.io, "ULog File Format"): a 16-byte header (magic, version,
start timestamp), then messages of a uint16 size and a uint8 type: 'B' flag bits,
'F' formats and 'P' parameters (the definitions), then 'A' add_logged
subscriptions and 'D' data, each a topic's fields packed in its format's order.
"""

from __future__ import annotations

import struct
from pathlib import Path

_MAGIC = b"ULog\x01\x12\x35"
_VERSION = 1
_TYPES = {"uint64_t": "Q", "int32_t": "i", "uint8_t": "B", "double": "d", "float": "f"}
TOPICS = {  # the topics the stub logs, fields in order (timestamp first, as PX4's)
    "vehicle_status": "uint64_t timestamp;uint8_t nav_state;uint8_t arming_state;",
    "vehicle_gps_position": (
        "uint64_t timestamp;uint64_t time_utc_usec;int32_t lat;int32_t lon;int32_t alt;"
        "uint8_t fix_type;"
    ),
    "vehicle_global_position": "uint64_t timestamp;double lat;double lon;float alt;",
    "home_position": "uint64_t timestamp;double lat;double lon;float alt;",
    "battery_status": "uint64_t timestamp;float voltage_v;float remaining;",
}


class UlogWriter:
    """The definitions of `TOPICS` up front, then parameters, then data as it comes."""

    def __init__(self, path: Path) -> None:
        self._file = path.open("wb")
        self._file.write(_MAGIC + bytes([_VERSION]) + struct.pack("<Q", 0))
        self._message(b"B", bytes(16) + bytes(24))
        self._structs: dict[str, struct.Struct] = {}
        for name, fields in TOPICS.items():
            self._message(b"F", f"{name}:{fields}".encode())
            types = [f.split(" ")[0] for f in fields.split(";") if f]
            self._structs[name] = struct.Struct("<" + "".join(_TYPES[t] for t in types))
        self._ids: dict[str, int] = {}
        self._params: list[bytes] = []

    def _message(self, kind: bytes, body: bytes) -> None:
        self._file.write(struct.pack("<H", len(body)) + kind + body)

    def parameter_int32(self, name: str, value: int) -> None:
        """A parameter's initial value: only before the first data (in the definitions)."""
        key = f"int32_t {name}".encode()
        self._message(b"P", bytes([len(key)]) + key + struct.pack("<i", value))

    def logged(self, name: str) -> bool:
        return name in self._ids

    def data(self, name: str, *fields: object) -> None:
        msg_id = self._ids.get(name)
        if msg_id is None:
            msg_id = self._ids[name] = len(self._ids)
            self._message(b"A", struct.pack("<BH", 0, msg_id) + name.encode())
        self._message(b"D", struct.pack("<H", msg_id) + self._structs[name].pack(*fields))

    def flush(self) -> None:
        self._file.flush()

    def close(self) -> None:
        self._file.close()
