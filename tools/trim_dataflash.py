"""Keep only some record types of an ArduPilot DataFlash .bin, byte for byte (a fixture).

    python tools/trim_dataflash.py IN.BIN OUT.bin [TYPE ...]

Every FMT (and FMTU, UNIT, MULT) record is kept, so the result reads as the original
did; of the others only the named types (default: what `bee-gcs replay` reads, plus the
messages and versions an operator would look at). A real SITL log is mostly SITL's own
400 Hz SIM2 and the EKF's records; what is kept is as the autopilot wrote it. A record
cut short at the end is dropped.
"""

from __future__ import annotations

import sys
from pathlib import Path

_HEAD = b"\xa3\x95"
_FMT = 0x80
_META = {"FMT", "FMTU", "UNIT", "MULT"}
_REPLAY = {"PARM", "GPS", "POS", "MODE", "EV", "ARM", "BAT", "MSG", "VER", "ORGN", "ERR"}


def trim(data: bytes, keep: set[str]) -> bytes:
    lengths = {_FMT: 89}
    names = {_FMT: "FMT"}
    out = bytearray()
    i = 0
    while i + 3 <= len(data):
        if data[i : i + 2] != _HEAD or data[i + 2] not in lengths:
            i += 1  # damage: skipped as DFReader does
            continue
        mtype = data[i + 2]
        end = i + lengths[mtype]
        if end > len(data):
            break
        if mtype == _FMT:
            defined, length = data[i + 3], data[i + 4]
            lengths[defined] = length
            names[defined] = data[i + 5 : i + 9].rstrip(b"\0").decode()
        if names[mtype] in _META | keep:
            out += data[i:end]
        i = end
    return bytes(out)


def main(argv: list[str]) -> int:
    source, target, *types = argv
    Path(target).write_bytes(trim(Path(source).read_bytes(), set(types) or _REPLAY))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
