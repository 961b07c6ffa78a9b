"""MAVLink framing: the only package of bee-gcs that imports pymavlink.

pymavlink's generated `MAVLink` class is used as a codec only: one instance per
peer (its own parse state, sequence numbers and signing streams), fed bytes by
our transports and asked to pack messages. `time_boot_ms` and the other wire
details stay here; the rest of the link speaks keyword-named functions.

Versions: a codec speaks MAVLink 1 to its peer until it hears a MAVLink 2 frame
from it, then MAVLink 2 (the MAVLink guide's "automatic switching", as ArduPilot
and MAVProxy do); with signing it speaks signed MAVLink 2 from the start.
Signatures are checked here, not by pymavlink (which records a stream's
timestamp before checking the signature, so one forged frame could make every
genuine one look old): a frame with a good signature but a timestamp not newer
than its stream's last (a replay) is rejected as REPLAYED and counted apart.

Rooms: `frames` (Frame, the wire constants, the dialect's tables), `peer` (the
Codec), `plans` (the mission protocol's frames, for geofence and rally plans) and
`fast` (the common telemetry decoded and setpoints packed without pymavlink's
parser, with the same results).
"""

from bee_gcs.link.codec.frames import (
    BIT_REVERSED,
    CAMERA_TRACKING_STATUS_FLAGS_ACTIVE,
    EKF_POS_HORIZ_ABS,
    EKF_PRED_POS_HORIZ_ABS,
    ESTIMATOR_POS_HORIZ_ABS,
    GRIPPER_ACTION_RELEASE,
    MAV_AUTOPILOT_ARDUPILOTMEGA,
    MAV_AUTOPILOT_INVALID,
    MAV_AUTOPILOT_PX4,
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_DO_GRIPPER,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_DO_SET_SERVO,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_SET_MESSAGE_INTERVAL,
    MAV_COMP_ID_AUTOPILOT1,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MAV_MODE_FLAG_SAFETY_ARMED,
    MAV_PARAM_TYPE_REAL32,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_IN_PROGRESS,
    MAV_RESULT_TEMPORARILY_REJECTED,
    MAV_TYPE_GCS,
    Frame,
    FrameKind,
    boot_clock_s,
    command_name,
    crc_extras,
    mav_type,
    mav_type_name,
    message_id,
    param_from_wire,
    param_id,
    param_to_wire,
    param_type_name,
    payload_decoder,
    payload_format,
    result_name,
    tracking_geo,
)
from bee_gcs.link.codec.packing import frame_bytes, frames_bytes
from bee_gcs.link.codec.peer import Codec
from bee_gcs.link.codec.plans import (
    MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
    MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    MAV_CMD_NAV_RALLY_POINT,
    MAV_FRAME_GLOBAL_INT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    MAV_MISSION_ACCEPTED,
    MAV_MISSION_INVALID_SEQUENCE,
    MAV_MISSION_TYPE_FENCE,
    MAV_MISSION_TYPE_RALLY,
    mission_result_name,
    mission_type_name,
)

__all__ = [
    "BIT_REVERSED",
    "CAMERA_TRACKING_STATUS_FLAGS_ACTIVE",
    "EKF_POS_HORIZ_ABS",
    "EKF_PRED_POS_HORIZ_ABS",
    "ESTIMATOR_POS_HORIZ_ABS",
    "GRIPPER_ACTION_RELEASE",
    "MAV_AUTOPILOT_ARDUPILOTMEGA",
    "MAV_AUTOPILOT_INVALID",
    "MAV_AUTOPILOT_PX4",
    "MAV_CMD_COMPONENT_ARM_DISARM",
    "MAV_CMD_DO_CHANGE_SPEED",
    "MAV_CMD_DO_GRIPPER",
    "MAV_CMD_DO_SET_MODE",
    "MAV_CMD_DO_SET_SERVO",
    "MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION",
    "MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION",
    "MAV_CMD_NAV_LAND",
    "MAV_CMD_NAV_RALLY_POINT",
    "MAV_CMD_NAV_RETURN_TO_LAUNCH",
    "MAV_CMD_NAV_TAKEOFF",
    "MAV_CMD_SET_MESSAGE_INTERVAL",
    "MAV_COMP_ID_AUTOPILOT1",
    "MAV_FRAME_GLOBAL_INT",
    "MAV_FRAME_GLOBAL_RELATIVE_ALT_INT",
    "MAV_MISSION_ACCEPTED",
    "MAV_MISSION_INVALID_SEQUENCE",
    "MAV_MISSION_TYPE_FENCE",
    "MAV_MISSION_TYPE_RALLY",
    "MAV_MODE_FLAG_CUSTOM_MODE_ENABLED",
    "MAV_MODE_FLAG_SAFETY_ARMED",
    "MAV_PARAM_TYPE_REAL32",
    "MAV_RESULT_ACCEPTED",
    "MAV_RESULT_IN_PROGRESS",
    "MAV_RESULT_TEMPORARILY_REJECTED",
    "MAV_TYPE_GCS",
    "Codec",
    "Frame",
    "FrameKind",
    "boot_clock_s",
    "command_name",
    "crc_extras",
    "frame_bytes",
    "frames_bytes",
    "mav_type",
    "mav_type_name",
    "message_id",
    "mission_result_name",
    "mission_type_name",
    "param_from_wire",
    "param_id",
    "param_to_wire",
    "param_type_name",
    "payload_decoder",
    "payload_format",
    "result_name",
    "tracking_geo",
]
