"""The MAVLink mission protocol for geofence and rally plans: upload, download, clear.

As ArduPilot's MissionItemProtocol does it: MISSION_COUNT starts an upload, the
vehicle pulls each item with MISSION_REQUEST_INT (asked again after 1 s of silence,
given up after 8 s with MAV_MISSION_OPERATION_CANCELLED), checks each item as it
comes (frame, command, param1) and the whole plan at the end (every polygon whole),
and answers with one MISSION_ACK. A download is MISSION_REQUEST_LIST, MISSION_COUNT,
then the GCS's MISSION_REQUEST_INT (or MISSION_REQUEST) per item. Plans other than
FENCE and RALLY are refused (the stub flies no missions), and so is either over
MAVLink 1 ("Need mavlink2 for item transfer"). Faults: `mission_drop` loses the
first arrival of every item, `mission_corrupt` stores a fence with one vertex moved.
"""

from __future__ import annotations

import math
from dataclasses import replace

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from sitl_stub import plans
from sitl_stub.link import Link
from sitl_stub.plans import PlanItem, Upload
from sitl_stub.state import VehicleState

M = mavlink2
REREQUEST_S = 1.0  # ArduPilot: 1000 ms plus the link's stream slowdown
UPLOAD_TIMEOUT_S = 8.0  # ArduPilot's upload_timeout_ms
CORRUPT_LAT_E7 = 1000  # mission_corrupt: one vertex about 11 m north of where it was sent
_NAMES = {plans.FENCE: "Fence", plans.RALLY: "Rally"}


def _source(msg: mavlink2.MAVLink_message) -> tuple[int, int]:
    return (msg.get_srcSystem(), msg.get_srcComponent())


def _ack(link: Link, to: tuple[int, int], result: int, mission_type: int) -> None:
    link.send(M.MAVLink_mission_ack_message(to[0], to[1], result, mission_type))


def _refused(v: VehicleState, link: Link, msg: mavlink2.MAVLink_message) -> bool:
    """Answer what this vehicle does not transfer; True if answered."""
    mission_type = int(msg.mission_type)
    if link.mavlink1:
        v.statustext(M.MAV_SEVERITY_WARNING, "Need mavlink2 for item transfer")
        _ack(link, _source(msg), M.MAV_MISSION_UNSUPPORTED, mission_type)
        return True
    if mission_type not in plans.COMMANDS:
        _ack(link, _source(msg), M.MAV_MISSION_UNSUPPORTED, mission_type)
        return True
    return False


def _request(link: Link, up: Upload) -> None:
    seq = len(up.items)
    link.send(M.MAVLink_mission_request_int_message(*up.source, seq, up.mission_type))


def on_mission_count(v: VehicleState, link: Link, msg: mavlink2.MAVLink_message) -> None:
    if _refused(v, link, msg):
        return
    source, mission_type, count = _source(msg), int(msg.mission_type), int(msg.count)
    if v.upload is not None and v.upload.source != source:
        _ack(link, source, M.MAV_MISSION_DENIED, mission_type)
        return  # someone else's upload is under way
    if count > plans.MAX_ITEMS:
        v.statustext(M.MAV_SEVERITY_WARNING, f"Only {plans.MAX_ITEMS} items are supported")
        _ack(link, source, M.MAV_MISSION_NO_SPACE, mission_type)
        return
    v.upload = Upload(mission_type, count, source, link.name, v.now_s, v.now_s)
    if count == 0:
        _complete(v, link, v.upload)
        return
    _request(link, v.upload)


def on_mission_item_int(v: VehicleState, link: Link, msg: mavlink2.MAVLink_message) -> None:
    up = v.upload
    if up is None or up.mission_type != int(msg.mission_type):
        last = v.last_upload
        if last is not None and last[:3] == (int(msg.mission_type), _source(msg), int(msg.seq)):
            # The last item again: our MISSION_ACK was lost on the way. The same answer.
            _ack(link, last[1], last[3], last[0])
            return
        _ack(link, _source(msg), M.MAV_MISSION_ERROR, int(msg.mission_type))
        return
    if _source(msg) != up.source:
        _ack(link, _source(msg), M.MAV_MISSION_DENIED, up.mission_type)
        return
    if int(msg.seq) != len(up.items):
        # Not the one asked for (a resend that crossed our re-request): said, not fatal.
        _ack(link, up.source, M.MAV_MISSION_INVALID_SEQUENCE, up.mission_type)
        return
    if v.faults.mission_drop and int(msg.seq) not in v.faults.mission_dropped:
        v.faults.mission_dropped.add(int(msg.seq))
        return
    item = PlanItem(
        int(msg.command),
        int(msg.frame),
        float(msg.param1),
        float(msg.param2),
        float(msg.param3),
        float(msg.param4),
        int(msg.x),
        int(msg.y),
        float(msg.z),
    )
    result = _check_item(up.mission_type, item)
    if result != M.MAV_MISSION_ACCEPTED:
        v.upload = None
        _ack(link, up.source, result, up.mission_type)
        return
    up.items.append(item)
    up.heard_s = up.requested_s = v.now_s
    if len(up.items) == up.count:
        _complete(v, link, up)
    else:
        _request(link, up)


def _check_item(mission_type: int, item: PlanItem) -> int:
    if item.frame not in plans.GLOBAL_FRAMES:
        return int(M.MAV_MISSION_UNSUPPORTED_FRAME)
    if not math.isfinite(item.param1):
        return int(M.MAV_MISSION_INVALID_PARAM1)
    if item.command not in plans.COMMANDS[mission_type]:
        return int(M.MAV_MISSION_UNSUPPORTED)
    polygon = item.command in (plans.INCLUSION, plans.EXCLUSION)
    if polygon and not 0 <= item.param1 <= 255:
        return int(M.MAV_MISSION_INVALID_PARAM1)
    return int(M.MAV_MISSION_ACCEPTED)


def _complete(v: VehicleState, link: Link, up: Upload) -> None:
    v.upload = None
    items = list(up.items)
    result = int(M.MAV_MISSION_ACCEPTED)
    if up.mission_type == plans.FENCE and not plans.polygons_valid(items):
        result = int(M.MAV_MISSION_ERROR)
    else:
        if up.mission_type == plans.FENCE and v.faults.mission_corrupt and len(items) > 1:
            items[1] = replace(items[1], x=items[1].x + CORRUPT_LAT_E7)
        store(v, up.mission_type, tuple(items))
    v.last_upload = (up.mission_type, up.source, up.count - 1, result)
    _ack(link, up.source, result, up.mission_type)


def store(v: VehicleState, mission_type: int, items: tuple[PlanItem, ...]) -> None:
    """Keep a plan and what it means to the vehicle (fence shapes, rally points in NED)."""
    v.plans[mission_type] = items
    if mission_type == plans.FENCE:
        v.fence_shapes = plans.shapes(items, v.world.to_ned)
        v.fence_breached = False
    else:
        v.rally_ned = tuple(
            (*v.world.to_ned(i.x * 1e-7, i.y * 1e-7), v.home_or_boot_ned[2] - i.z) for i in items
        )


def on_mission_request_list(v: VehicleState, link: Link, msg: mavlink2.MAVLink_message) -> None:
    if _refused(v, link, msg):
        return
    mission_type = int(msg.mission_type)
    if v.upload is not None:
        _ack(link, _source(msg), M.MAV_MISSION_DENIED, mission_type)
        return
    count = len(v.plans.get(mission_type, ()))
    link.send(M.MAVLink_mission_count_message(*_source(msg), count, mission_type))


def on_mission_request_int(v: VehicleState, link: Link, msg: mavlink2.MAVLink_message) -> None:
    _send_item(v, link, msg, as_int=True)


def on_mission_request(v: VehicleState, link: Link, msg: mavlink2.MAVLink_message) -> None:
    _send_item(v, link, msg, as_int=False)


def _send_item(v: VehicleState, link: Link, msg: mavlink2.MAVLink_message, *, as_int: bool) -> None:
    if _refused(v, link, msg):
        return
    mission_type, seq, to = int(msg.mission_type), int(msg.seq), _source(msg)
    if v.upload is not None:
        _ack(link, to, M.MAV_MISSION_DENIED, mission_type)
        return
    items = v.plans.get(mission_type, ())
    if seq >= len(items):
        _ack(link, to, M.MAV_MISSION_INVALID_SEQUENCE, mission_type)
        return
    i = items[seq]
    head = (*to, seq, i.frame, i.command, 0, 1, i.param1, i.param2, i.param3, i.param4)
    if as_int:
        link.send(M.MAVLink_mission_item_int_message(*head, i.x, i.y, i.z, mission_type))
    else:
        link.send(M.MAVLink_mission_item_message(*head, i.x * 1e-7, i.y * 1e-7, i.z, mission_type))


def on_mission_clear_all(v: VehicleState, link: Link, msg: mavlink2.MAVLink_message) -> None:
    if _refused(v, link, msg):
        return
    mission_type = int(msg.mission_type)
    if v.upload is not None:
        _ack(link, _source(msg), M.MAV_MISSION_ERROR, mission_type)
        return
    store(v, mission_type, ())
    _ack(link, _source(msg), M.MAV_MISSION_ACCEPTED, mission_type)


def on_mission_ack(_v: VehicleState, _link: Link, _msg: mavlink2.MAVLink_message) -> None:
    """The GCS's ACK at the end of a download: nothing to do."""


def tick(v: VehicleState) -> None:
    """Ask again for an item not sent; give up on an upload that has gone quiet."""
    up = v.upload
    if up is None:
        return
    link = next((k for k in v.links if k.name == up.link_name), None)
    if link is None or v.now_s - up.heard_s > UPLOAD_TIMEOUT_S:
        v.upload = None
        v.statustext(M.MAV_SEVERITY_WARNING, f"{_NAMES[up.mission_type]} upload timeout")
        if link is not None:
            _ack(link, up.source, M.MAV_MISSION_OPERATION_CANCELLED, up.mission_type)
        return
    if v.now_s - up.requested_s > REREQUEST_S:
        up.requested_s = v.now_s
        _request(link, up)
