"""Telemetry logs in the standard .tlog format (MAVProxy, QGroundControl, pymavlink).

Each record is an 8-byte big-endian count of microseconds since the Unix epoch
followed by one raw MAVLink frame.
"""

from __future__ import annotations

import struct
import time
from pathlib import Path
from types import TracebackType
from typing import BinaryIO

_TIMESTAMP = struct.Struct(">Q")


class TlogWriter:
    """Appends frames to a .tlog; flushes to the OS at least every `flush_interval_s`."""

    def __init__(self, path: Path, *, flush_interval_s: float = 1.0) -> None:
        self.path = path
        self._flush_interval_s = flush_interval_s
        path.parent.mkdir(parents=True, exist_ok=True)
        self._file: BinaryIO = path.open("ab")
        self._last_flush = time.monotonic()
        self.records = 0

    def write(self, frame: bytes, *, t_unix_s: float | None = None) -> None:
        t = time.time() if t_unix_s is None else t_unix_s
        self._file.write(_TIMESTAMP.pack(int(t * 1e6)) + frame)
        self.records += 1
        now = time.monotonic()
        if now - self._last_flush >= self._flush_interval_s:
            self.flush()

    def flush(self) -> None:
        self._file.flush()
        self._last_flush = time.monotonic()

    def close(self) -> None:
        if not self._file.closed:
            self._file.flush()
            self._file.close()

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
