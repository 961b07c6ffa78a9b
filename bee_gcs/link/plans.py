"""The MAVLink mission protocol for a vehicle's geofence and rally plans: upload,
download (the read-back), clear.

Upload: MISSION_COUNT, then one MISSION_ITEM_INT per MISSION_REQUEST_INT (or the old
MISSION_REQUEST) the vehicle sends, until its MISSION_ACK. Download:
MISSION_REQUEST_LIST, its MISSION_COUNT, one MISSION_REQUEST_INT per item, our
MISSION_ACK. Every step is sent again after `timeout_s` of silence, at most `retries`
times (the MAVLink guide's 1.5 s and 5), then PlanTimeoutError; a MISSION_ACK other
than ACCEPTED is PlanRejectedError naming its MAV_MISSION_RESULT, but for
INVALID_SEQUENCE during an upload (a resend that crossed the vehicle's own re-request:
ArduPilot keeps the transfer open). One transfer per vehicle at a time.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

from bee_gcs.errors import PlanMismatchError, PlanRejectedError, PlanTimeoutError
from bee_gcs.link import codec as mav
from bee_gcs.link.codec import Codec
from bee_gcs.link.vehicle import VehicleLink

log = logging.getLogger(__name__)

FENCE = mav.MAV_MISSION_TYPE_FENCE
RALLY = mav.MAV_MISSION_TYPE_RALLY
_INBOX = 16  # a transfer is one question and one answer at a time: a few late ones at most


@dataclass(frozen=True)
class PlanParams:
    """How long to wait for each answer (mission seconds) and how often to ask again."""

    timeout_s: float = 1.5
    retries: int = 5


@dataclass(frozen=True)
class PlanItem:
    """One MISSION_ITEM_INT of a plan: command, frame, lat/lon in 1e-7 degrees, z, param1."""

    command: int
    frame: int
    x: int
    y: int
    z: float = 0.0
    param1: float = 0.0


def fence_vertex(lat_deg: float, lon_deg: float, *, inclusion: bool, count: int) -> PlanItem:
    """One vertex of a polygon of `count` vertices (param1 is the polygon's size)."""
    command = (
        mav.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
        if inclusion
        else mav.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
    )
    return PlanItem(
        command, mav.MAV_FRAME_GLOBAL_INT, _e7(lat_deg), _e7(lon_deg), param1=float(count)
    )


def rally_point(lat_deg: float, lon_deg: float, rel_alt_m: float) -> PlanItem:
    return PlanItem(
        mav.MAV_CMD_NAV_RALLY_POINT,
        mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        _e7(lat_deg),
        _e7(lon_deg),
        z=rel_alt_m,
    )


def _e7(deg: float) -> int:
    return round(deg * 1e7)


def _plan(mission_type: int) -> str:
    return mav.mission_type_name(mission_type)


@contextlib.contextmanager
def _inbox(link: VehicleLink) -> Iterator[asyncio.Queue[Any]]:
    queue: asyncio.Queue[Any] = asyncio.Queue(maxsize=_INBOX)
    link.plan_inbox = queue
    try:
        yield queue
    finally:
        link.plan_inbox = None


async def _answer(
    link: VehicleLink, queue: asyncio.Queue[Any], mission_type: int, timeout_s: float
) -> Any | None:
    """The next mission message of this plan type within `timeout_s`; None on silence."""
    try:
        async with asyncio.timeout(link.clock.wall_s(timeout_s)):
            while True:
                msg = await queue.get()
                if int(getattr(msg, "mission_type", 0)) == mission_type:
                    return msg
    except TimeoutError:
        return None


async def upload(
    link: VehicleLink, mission_type: int, items: tuple[PlanItem, ...], params: PlanParams
) -> None:
    """Put `items` on the vehicle as its plan of `mission_type` (replacing what it had)."""
    plan, n = _plan(mission_type), len(items)
    target = {"target_system": link.sysid, "target_component": link.compid}

    def count(c: Codec) -> bytes:
        return c.mission_count(count=n, mission_type=mission_type, **target)

    def item(seq: int) -> Any:
        i = items[seq]
        return lambda c: c.mission_item_int(
            seq=seq,
            frame=i.frame,
            command=i.command,
            mission_type=mission_type,
            param1=i.param1,
            x=i.x,
            y=i.y,
            z=i.z,
            **target,
        )

    async with link.plan_lock:
        with _inbox(link) as queue:
            last, step, sent = count, "MISSION_COUNT", -1
            link.transmit(last)
            tries = 1
            while True:
                msg = await _answer(link, queue, mission_type, params.timeout_s)
                if msg is None:
                    if tries > params.retries:
                        raise PlanTimeoutError(link.vehicle_id, plan, step, tries)
                    link.transmit(last)  # the vehicle may also ask again itself
                    tries += 1
                    continue
                kind = msg.get_type()
                if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
                    seq = int(msg.seq)
                    if not 0 <= seq < n:
                        raise PlanRejectedError(
                            link.vehicle_id, plan, f"asked for item {seq} of {n}"
                        )
                    if seq != sent:
                        tries = 1
                    last, step, sent = item(seq), f"item {seq}", seq
                    link.transmit(last)
                elif kind == "MISSION_ACK":
                    result = int(msg.type)
                    if result == mav.MAV_MISSION_INVALID_SEQUENCE:
                        continue
                    if result != mav.MAV_MISSION_ACCEPTED:
                        name = mav.mission_result_name(result)
                        raise PlanRejectedError(link.vehicle_id, plan, f"{name} at {step}")
                    if sent != n - 1:
                        raise PlanRejectedError(
                            link.vehicle_id, plan, f"accepted after {sent + 1} of {n} items"
                        )
                    log.info("vehicle %d: %s uploaded (%d items)", link.vehicle_id, plan, n)
                    return


async def download(
    link: VehicleLink, mission_type: int, params: PlanParams
) -> tuple[PlanItem, ...]:
    """The vehicle's plan of `mission_type`, as it holds it."""
    target = {"target_system": link.sysid, "target_component": link.compid}
    async with link.plan_lock:
        with _inbox(link) as queue:

            def request_list(c: Codec) -> bytes:
                return c.mission_request_list(mission_type=mission_type, **target)

            counted = await _ask(
                link, queue, request_list, "MISSION_COUNT", None, mission_type, params
            )
            items: list[PlanItem] = []
            for seq in range(int(counted.count)):

                def request(c: Codec, s: int = seq) -> bytes:
                    return c.mission_request_int(seq=s, mission_type=mission_type, **target)

                got = await _ask(
                    link, queue, request, "MISSION_ITEM_INT", seq, mission_type, params
                )
                items.append(
                    PlanItem(
                        int(got.command),
                        int(got.frame),
                        int(got.x),
                        int(got.y),
                        float(got.z),
                        float(got.param1),
                    )
                )
            link.transmit(
                lambda c: c.mission_ack(
                    result=mav.MAV_MISSION_ACCEPTED, mission_type=mission_type, **target
                )
            )
    return tuple(items)


async def _ask(
    link: VehicleLink,
    queue: asyncio.Queue[Any],
    encode: Any,
    wanted: str,
    seq: int | None,
    mission_type: int,
    params: PlanParams,
) -> Any:
    """Send `encode` until the `wanted` answer (item `seq`) comes; a MISSION_ACK refuses."""
    plan = _plan(mission_type)
    step = "MISSION_REQUEST_LIST" if seq is None else f"MISSION_REQUEST_INT {seq}"
    for _ in range(params.retries + 1):
        link.transmit(encode)
        while (msg := await _answer(link, queue, mission_type, params.timeout_s)) is not None:
            kind = msg.get_type()
            if kind == "MISSION_ACK":
                name = mav.mission_result_name(int(msg.type))
                raise PlanRejectedError(link.vehicle_id, plan, f"{name} at {step}")
            if kind == wanted and (seq is None or int(msg.seq) == seq):
                return msg
    raise PlanTimeoutError(link.vehicle_id, plan, step, params.retries + 1)


async def clear(link: VehicleLink, mission_type: int, params: PlanParams) -> None:
    """MISSION_CLEAR_ALL: the vehicle holds no plan of `mission_type`."""
    plan = _plan(mission_type)
    target = {"target_system": link.sysid, "target_component": link.compid}
    async with link.plan_lock:
        with _inbox(link) as queue:
            for _ in range(params.retries + 1):
                link.transmit(lambda c: c.mission_clear_all(mission_type=mission_type, **target))
                while (
                    msg := await _answer(link, queue, mission_type, params.timeout_s)
                ) is not None:
                    if msg.get_type() != "MISSION_ACK":
                        continue
                    if int(msg.type) != mav.MAV_MISSION_ACCEPTED:
                        name = mav.mission_result_name(int(msg.type))
                        raise PlanRejectedError(
                            link.vehicle_id, plan, f"{name} at MISSION_CLEAR_ALL"
                        )
                    return
    raise PlanTimeoutError(link.vehicle_id, plan, "MISSION_CLEAR_ALL", params.retries + 1)


def compare(
    vehicle_id: int, mission_type: int, sent: tuple[PlanItem, ...], got: tuple[PlanItem, ...]
) -> None:
    """PlanMismatchError at the first difference between a plan sent and one read back.

    Compared as the autopilots keep them: a fence vertex's command, polygon size and
    position (ArduPilot returns fence items in MAV_FRAME_GLOBAL with z 0); a rally
    point's position and altitude (to the centimetre, as ArduPilot stores it).
    """
    plan = _plan(mission_type)
    if len(sent) != len(got):
        raise PlanMismatchError(vehicle_id, plan, f"{len(got)} items, {len(sent)} sent")
    for seq, (a, b) in enumerate(zip(sent, got, strict=True)):
        if mission_type == RALLY:
            same = (a.command, a.x, a.y, round(a.z, 2)) == (b.command, b.x, b.y, round(b.z, 2))
        else:
            same = (a.command, a.x, a.y, a.param1) == (b.command, b.x, b.y, b.param1)
        if not same:
            raise PlanMismatchError(
                vehicle_id,
                plan,
                f"item {seq} is {mav.command_name(b.command)} at ({b.x * 1e-7:.7f}, "
                f"{b.y * 1e-7:.7f}), sent {mav.command_name(a.command)} at "
                f"({a.x * 1e-7:.7f}, {a.y * 1e-7:.7f})",
            )
