"""The mission protocol's frames (geofence and rally plans): what the Codec packs for it.

One of the modules of `bee_gcs.link.codec`, the only place pymavlink is imported.
Coordinates go as MISSION_ITEM_INT's integers (1e-7 degrees), never as floats.
"""

from __future__ import annotations

from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

MAV_MISSION_TYPE_FENCE = mavlink.MAV_MISSION_TYPE_FENCE
MAV_MISSION_TYPE_RALLY = mavlink.MAV_MISSION_TYPE_RALLY
MAV_MISSION_ACCEPTED = mavlink.MAV_MISSION_ACCEPTED
MAV_MISSION_INVALID_SEQUENCE = mavlink.MAV_MISSION_INVALID_SEQUENCE
MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION = mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION = mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
MAV_CMD_NAV_RALLY_POINT = mavlink.MAV_CMD_NAV_RALLY_POINT
MAV_FRAME_GLOBAL_INT = mavlink.MAV_FRAME_GLOBAL_INT
MAV_FRAME_GLOBAL_RELATIVE_ALT_INT = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


def mission_result_name(result: int) -> str:
    """MAV_MISSION_RESULT code to its name, e.g. 4 -> 'NO_SPACE'."""
    entry = mavlink.enums["MAV_MISSION_RESULT"].get(result)
    return (
        f"MAV_MISSION_RESULT({result})"
        if entry is None
        else entry.name.removeprefix("MAV_MISSION_")
    )


def mission_type_name(mission_type: int) -> str:
    """MAV_MISSION_TYPE code to its name, e.g. 1 -> 'FENCE'."""
    entry = mavlink.enums["MAV_MISSION_TYPE"].get(mission_type)
    name = "" if entry is None else entry.name.removeprefix("MAV_MISSION_TYPE_")
    return name or f"MAV_MISSION_TYPE({mission_type})"


class PlanFrames:
    """The mission protocol's encoders, mixed into Codec (which packs them)."""

    def _pack(self, message: Any) -> bytes:
        raise NotImplementedError

    def mission_count(
        self, *, target_system: int, target_component: int, count: int, mission_type: int
    ) -> bytes:
        return self._pack(
            mavlink.MAVLink_mission_count_message(
                target_system, target_component, count, mission_type
            )
        )

    def mission_item_int(
        self,
        *,
        target_system: int,
        target_component: int,
        seq: int,
        frame: int,
        command: int,
        mission_type: int,
        param1: float = 0.0,
        x: int = 0,
        y: int = 0,
        z: float = 0.0,
    ) -> bytes:
        return self._pack(
            mavlink.MAVLink_mission_item_int_message(
                target_system=target_system,
                target_component=target_component,
                seq=seq,
                frame=frame,
                command=command,
                current=0,
                autocontinue=1,
                param1=param1,
                param2=0.0,
                param3=0.0,
                param4=0.0,
                x=x,
                y=y,
                z=z,
                mission_type=mission_type,
            )
        )

    def mission_request_list(
        self, *, target_system: int, target_component: int, mission_type: int
    ) -> bytes:
        return self._pack(
            mavlink.MAVLink_mission_request_list_message(
                target_system, target_component, mission_type
            )
        )

    def mission_request_int(
        self, *, target_system: int, target_component: int, seq: int, mission_type: int
    ) -> bytes:
        return self._pack(
            mavlink.MAVLink_mission_request_int_message(
                target_system, target_component, seq, mission_type
            )
        )

    def mission_clear_all(
        self, *, target_system: int, target_component: int, mission_type: int
    ) -> bytes:
        return self._pack(
            mavlink.MAVLink_mission_clear_all_message(target_system, target_component, mission_type)
        )

    def mission_ack(
        self, *, target_system: int, target_component: int, result: int, mission_type: int
    ) -> bytes:
        return self._pack(
            mavlink.MAVLink_mission_ack_message(
                target_system, target_component, result, mission_type
            )
        )
