"""The sensors a log shows released: the GCS's DO_GRIPPER / DO_SET_SERVO COMMAND_LONGs and
the vehicles' COMMAND_ACKs to them, read from the tlog instead of recomputed.

A release is a COMMAND_LONG of one of the two commands from the GCS to a vehicle,
answered ACCEPTED (PX4's IN_PROGRESS before it is waited through); resends of the
same try (confirmation > 0) and their repeated ACKs count once, as `fly` counts
them. The drop point is the vehicle's last GLOBAL_POSITION_INT before that ACK, as
`fly` takes its telemetry position at the accepted ACK; the hotspot is the nearest
one without a sensor; the sortie is the vehicle's arming count. Pure accounting.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from bee_gcs.link import codec

RELEASE_COMMANDS = frozenset({codec.MAV_CMD_DO_GRIPPER, codec.MAV_CMD_DO_SET_SERVO})


@dataclass(frozen=True)
class LoggedDrop:
    sysid: int
    sortie: int
    t_s: float
    lat_deg: float
    lon_deg: float


@dataclass
class ReleaseLog:
    """Releases asked and answered so far (mutable, owned by the replay)."""

    asked: dict[int, int] = field(default_factory=dict)  # sysid -> command awaiting its ACK
    sorties: dict[int, int] = field(default_factory=dict)  # sysid -> times armed
    drops: list[LoggedDrop] = field(default_factory=list)

    def command_long(self, fields: tuple[object, ...]) -> None:
        """A COMMAND_LONG the GCS sent (wire order: param1..7, command, target, compid, conf)."""
        command, target = fields[7], fields[8]
        if command in RELEASE_COMMANDS and isinstance(target, int):
            self.asked[target] = int(command)  # type: ignore[call-overload]

    def armed(self, sysid: int) -> None:
        self.sorties[sysid] = self.sorties.get(sysid, 0) + 1

    def ack(
        self, sysid: int, command: int, result: int, *, t_s: float, lat_deg: float, lon_deg: float
    ) -> LoggedDrop | None:
        """The drop this ACK completes, if it does."""
        if self.asked.get(sysid) != command or result == codec.MAV_RESULT_IN_PROGRESS:
            return None
        del self.asked[sysid]
        if result != codec.MAV_RESULT_ACCEPTED or not np.isfinite([lat_deg, lon_deg]).all():
            return None
        drop = LoggedDrop(sysid, max(1, self.sorties.get(sysid, 0)), t_s, lat_deg, lon_deg)
        self.drops.append(drop)
        return drop
