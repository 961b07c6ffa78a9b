"""Vehicle identity: (connection, sysid), and two sources claiming one sysid.

Two connections (radios, networks) may each carry a sysid 1: they are two
vehicles. On one connection a sysid belongs to one source. A second source
claiming it is a conflict, the commonest swarm set-up mistake (every vehicle
flashed with sysid 1), and is reported, never merged:

- another address: an autopilot HEARTBEAT from a second address while the
  first was heard within `CONFLICT_WINDOW_S` (a vehicle that went quiet and
  came back from a new address, after a reboot, has moved, not doubled);
- one address, two sequence streams interleaved (two vehicles behind one
  serial radio or TCP link): a single stream's sequence numbers only step
  forward (by one, or more over a lossy link); interleaving two makes about
  every other step go backwards. `INTERLEAVED_BACKSTEPS` backward or repeated
  steps among the last `SEQUENCE_WINDOW` frames is a conflict; a reboot gives
  one, UDP reordering a few at most.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

from bee_gcs.errors import SysidConflictError
from bee_gcs.model import CONNECTION_ID_STRIDE

CONFLICT_WINDOW_S = 3.0  # mission seconds
SEQUENCE_WINDOW = 64
INTERLEAVED_BACKSTEPS = 12


def vehicle_id(connection: int, sysid: int) -> int:
    """The id the flight shows a vehicle by: the sysid on the first connection, 1000 + sysid
    on the second, and so on (connections numbered in --connect order)."""
    return connection * CONNECTION_ID_STRIDE + sysid


@dataclass(frozen=True)
class IdentityConflict:
    """A second source claiming a sysid already heard on the same connection."""

    vehicle_id: int
    sysid: int
    connection: str  # the transport's URL
    first: str  # the source the sysid was first heard from
    second: str  # the one that claims it too
    t_s: float

    def error(self) -> SysidConflictError:
        return SysidConflictError(self.sysid, self.connection, self.first, self.second)

    def __str__(self) -> str:
        return str(self.error())


class SequenceWatch:
    """Backward or repeated sequence steps among the last frames of one source."""

    def __init__(self) -> None:
        self._last: int | None = None
        self._steps: deque[bool] = deque(maxlen=SEQUENCE_WINDOW)
        self._back = 0

    def step(self, seq: int) -> int:
        """Take one frame's sequence number; return the frames missing before it (0 if none)."""
        last = self._last
        self._last = seq
        if last is None:
            return 0
        gap = (seq - last - 1) % 256
        back = gap >= 128  # a step backwards, or 255: the same number again
        steps = self._steps
        if len(steps) == steps.maxlen and steps[0]:
            self._back -= 1
        steps.append(back)
        self._back += back
        return 0 if back else gap

    @property
    def interleaved(self) -> bool:
        return self._back >= INTERLEAVED_BACKSTEPS
