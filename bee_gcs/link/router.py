"""Routes MAVLink between transports and vehicle links by (connection, sysid).

The router is given its transports (`link/transport.py`: sockets and serial
lines; `link/memory.py` in tests) and opens none itself. Each (transport,
address) a frame came from is a peer with its own codec (and its own link id
when signing); a vehicle is answered unicast at the peer its packets come
from. Frames from sysids that are not ours are counted and ignored. A second
source claiming a sysid on one connection is an `IdentityConflict`
(`link/identity.py`): recorded, announced through `conflict_heard`, and its
frames kept out of the vehicle's state. A vehicle's camera components (compid 100..105)
feed `camera` (`link/camera.py`), never the state. The router also owns the two
fixed-rate loops of the link: GCS HEARTBEAT and the setpoint stream (which
also carries each vehicle's spaced resends).
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections import Counter, deque
from collections.abc import Sequence
from dataclasses import dataclass, field

from bee_gcs.errors import SigningError
from bee_gcs.link import codec as mav
from bee_gcs.link.camera import CAMERA_COMPIDS, CameraDetection, CameraReports
from bee_gcs.link.codec import Codec, Frame, FrameKind
from bee_gcs.link.identity import CONFLICT_WINDOW_S, IdentityConflict, next_vehicle_id
from bee_gcs.link.tlog import TlogWriter
from bee_gcs.link.transport import Address, Transport
from bee_gcs.link.vehicle import CommandParams, Peer, VehicleLink
from bee_gcs.model import MissionClock

log = logging.getLogger(__name__)

_LATENESS_KEPT = 100_000


@dataclass(frozen=True)
class RouterParams:
    gcs_sysid: int = 255
    gcs_compid: int = 190  # MAV_COMP_ID_MISSIONPLANNER
    sysids: tuple[int, ...] | None = None  # None: the first `max_vehicles` autopilots heard
    max_vehicles: int | None = None
    heartbeat_hz: float = 1.0
    setpoint_hz: float = 10.0
    signing_key: bytes | None = field(default=None, repr=False)  # never shown
    command: CommandParams = field(default_factory=CommandParams)


class Router:
    """Every transport of the GCS, every peer behind them, one VehicleLink per (connection, sysid).

    `vehicles` is keyed by vehicle id (`identity.next_vehicle_id`): the sysid,
    unless another connection already has a vehicle with it.
    """

    def __init__(
        self,
        params: RouterParams,
        transports: Sequence[Transport] = (),
        *,
        clock: MissionClock,
        tlog: TlogWriter | None = None,
    ) -> None:
        self.params = params
        self._clock = clock
        self._tlog = tlog
        self.transports: list[Transport] = []
        self.vehicles: dict[int, VehicleLink] = {}  # by vehicle id
        self._links: dict[tuple[int, int], VehicleLink] = {}  # by (connection, sysid)
        self._claims: Counter[int] = Counter()  # vehicles per sysid, over all connections
        self._peers: dict[tuple[int, Address], Peer] = {}
        self._connection: dict[int, int] = {}  # id(transport) -> its index
        self.conflicts: list[IdentityConflict] = []
        self.conflict_heard = asyncio.Event()  # set on each conflict or signing refusal
        self.frames_from_conflicts = 0  # frames of a second source, kept out of the state
        self.signing_refused: dict[str, int] = {}  # MAVLink 1 peer label -> sysid, with signing
        self.ignored_sysids: Counter[int] = Counter()
        self.ignored_components = 0
        self.camera = CameraReports()  # the vehicles' cameras' detections, for the flight
        self.new_vehicle = asyncio.Event()  # set whenever a vehicle joins
        self.tick_lateness_s: deque[float] = deque(maxlen=_LATENESS_KEPT)  # wall seconds
        for transport in transports:
            self.add_transport(transport)

    def add_transport(self, transport: Transport) -> None:
        """Route what `transport` receives from now on, and talk through it."""
        transport.attach(self._receive)
        self._connection[id(transport)] = len(self.transports)
        self.transports.append(transport)

    async def run(self) -> None:
        """Keep transports alive and stream HEARTBEAT and setpoints until cancelled."""
        async with asyncio.TaskGroup() as tg:
            for transport in self.transports:
                tg.create_task(transport.run(), name=f"link.transport[{transport.url}]")
            tg.create_task(self._heartbeats(), name="link.heartbeat")
            tg.create_task(self._setpoints(), name="link.setpoints")

    # -- receive ---------------------------------------------------------------------------

    def _peer(self, port: Transport, address: Address) -> Peer:
        key = (id(port), address)
        peer = self._peers.get(key)
        if peer is None:
            connection = self._connection[id(port)]
            codec = Codec(
                sysid=self.params.gcs_sysid,
                compid=self.params.gcs_compid,
                signing_key=self.params.signing_key,
                link_id=connection,  # a distinct signing stream per connection
            )

            def send(frame: bytes, port: Transport = port, address: Address = address) -> None:
                if self._tlog is not None:
                    self._tlog.write(frame)
                port.send(frame, address)

            peer = Peer(
                send=send,
                codec=codec,
                label=f"{port.url} {_address(address)}",
                connection=connection,
                address=_address(address),
            )
            self._peers[key] = peer
        return peer

    def _receive(self, port: Transport, address: Address, data: bytes) -> None:
        peer = self._peer(port, address)
        for frame in peer.codec.decode(data):
            if frame.kind is FrameKind.MESSAGE and self._tlog is not None:
                self._tlog.write(frame.raw)
            self._route(frame, peer)

    def _route(self, frame: Frame, peer: Peer) -> None:
        key = (peer.connection, frame.sysid)
        link = self._links.get(key)
        if link is None:
            if frame.kind is not FrameKind.MESSAGE or not self._admit(frame):
                if not self._may_join(frame.sysid):
                    self._ignore(frame)
                elif (
                    peer.codec.heard_mavlink1
                    and peer.codec.signing
                    and frame.compid == mav.MAV_COMP_ID_AUTOPILOT1
                ):
                    self._refuse_unsigned(peer, frame.sysid)
                return
            vid = next_vehicle_id(self._claims, frame.sysid)
            link = VehicleLink(
                frame.sysid,
                clock=self._clock,
                gcs_sysid=self.params.gcs_sysid,
                command_params=self.params.command,
                vehicle_id=vid,
                connection=self.transports[peer.connection].url,
            )
            link.peer = peer
            self._links[key] = link
            self.vehicles[vid] = link
            log.info("vehicle %d heard on %s", vid, peer.label)
            self.new_vehicle.set()
        if frame.kind is FrameKind.MESSAGE and frame.compid in CAMERA_COMPIDS:
            self._camera(link, frame)  # its own sequence numbers: not the autopilot's state
            return
        if frame.kind is FrameKind.MESSAGE and frame.compid != link.compid:
            self.ignored_components += 1
            return
        # Rejected frames (bad signature, CRC) count against the sysid from any source:
        # a spoofer's are a warning sign. Only a decoded message can claim the sysid.
        if (
            frame.kind is FrameKind.MESSAGE
            and peer is not link.peer
            and not self._moved(link, peer, frame)
        ):
            self.frames_from_conflicts += 1
            return
        link.handle(frame)
        if link.sequence_interleaved and link.conflict is None:
            self._conflict(link, peer, f"{peer.address} (a second sequence stream)")

    def _camera(self, link: VehicleLink, frame: Frame) -> None:
        """A frame of the vehicle's camera (from any peer on its connection: a companion
        computer may have a radio of its own). Its HEARTBEAT is never an autopilot's."""
        if frame.type == "HEARTBEAT":
            self.camera.heard_camera(link.vehicle_id)
        elif frame.type == "CAMERA_TRACKING_GEO_STATUS":
            fix = mav.tracking_geo(frame.msg)
            if fix is None:
                self.camera.invalid += 1
                return
            lat, lon, alt, h_acc = fix
            self.camera.report(
                CameraDetection(
                    link.vehicle_id, frame.compid, lat, lon, alt, h_acc, t_s=self._clock.now_s()
                )
            )
        else:
            self.ignored_components += 1

    def _moved(self, link: VehicleLink, peer: Peer, frame: Frame) -> bool:
        """Has the vehicle moved to `peer` (True), or does a second source claim it (False)?"""
        quiet_s = self._clock.now_s() - (link.state.last_heard_s or 0.0)
        if (
            link.conflict is None
            and quiet_s > CONFLICT_WINDOW_S
            and frame.kind is FrameKind.MESSAGE
        ):
            log.info("vehicle %d moved to %s", link.vehicle_id, peer.label)
            link.peer = peer  # answer where the vehicle's packets come from now
            return True
        if link.conflict is None and _autopilot_heartbeat(frame):
            self._conflict(link, peer, peer.address)
        return False

    def _conflict(self, link: VehicleLink, peer: Peer, second: str) -> None:
        first = link.peer.address if link.peer is not None else "?"
        conflict = IdentityConflict(
            vehicle_id=link.vehicle_id,
            sysid=link.sysid,
            connection=link.connection,
            first=first,
            second=second,
            t_s=self._clock.now_s(),
        )
        link.conflict = conflict
        self.conflicts.append(conflict)
        log.error("%s", conflict, extra={"vehicle_id": link.vehicle_id})
        self.conflict_heard.set()

    def _refuse_unsigned(self, peer: Peer, sysid: int) -> None:
        if peer.label not in self.signing_refused:
            self.signing_refused[peer.label] = sysid
            log.error("%s", SigningError(sysid, peer.label))
            self.conflict_heard.set()

    def _may_join(self, sysid: int) -> bool:
        """Could this sysid still become one of our vehicles (once its HEARTBEAT comes)?

        `sysids` are allowed on every connection; `max_vehicles` counts them all.
        """
        p = self.params
        if sysid == p.gcs_sysid:
            return False
        if p.sysids is not None:
            return sysid in p.sysids
        return p.max_vehicles is None or len(self.vehicles) < p.max_vehicles

    def _admit(self, frame: Frame) -> bool:
        """A new vehicle: an autopilot's HEARTBEAT from a sysid we expect."""
        return _autopilot_heartbeat(frame) and self._may_join(frame.sysid)

    def _ignore(self, frame: Frame) -> None:
        if self.ignored_sysids[frame.sysid] == 0 and frame.kind is FrameKind.MESSAGE:
            log.warning("ignoring sysid %d (not one of the mission's vehicles)", frame.sysid)
        self.ignored_sysids[frame.sysid] += 1

    def check_signing(self) -> None:
        """SigningError if a MAVLink 1-only peer was heard while signing is on."""
        for label, sysid in self.signing_refused.items():
            raise SigningError(sysid, label)

    # -- fixed-rate loops ------------------------------------------------------------------

    def heartbeat_peers(self) -> list[Peer]:
        """One peer per address a vehicle talks from, plus every port's initial address."""
        peers = {id(link.peer): link.peer for link in self.vehicles.values() if link.peer}
        for port in self.transports:
            for address in port.initial_addresses:
                peer = self._peer(port, address)
                peers[id(peer)] = peer
        return list(peers.values())

    def send_heartbeats(self) -> None:
        for peer in self.heartbeat_peers():
            peer.send(peer.codec.heartbeat())

    async def _heartbeats(self) -> None:
        period_s = self._clock.wall_s(1.0 / self.params.heartbeat_hz)
        while True:
            self.send_heartbeats()
            await asyncio.sleep(period_s)

    async def _setpoints(self) -> None:
        """Every vehicle's latest setpoint, at a fixed rate on an absolute schedule."""
        period_s = self._clock.wall_s(1.0 / self.params.setpoint_hz)
        next_s = time.monotonic()
        while True:
            self.tick_lateness_s.append(max(0.0, time.monotonic() - next_s))
            now_s = self._clock.now_s()
            for link in self.vehicles.values():
                link.send_setpoint()
                if link.resends:
                    link.send_resends(now_s)
            next_s += period_s
            if next_s < time.monotonic():  # fell behind by a whole tick: skip, do not burst
                next_s = time.monotonic() + period_s
            await asyncio.sleep(max(0.0, next_s - time.monotonic()))


def _address(address: Address) -> str:
    """('127.0.0.1', 14550) -> '127.0.0.1:14550'; a stream's or memory address as it is."""
    if isinstance(address, tuple) and len(address) >= 2:
        return f"{address[0]}:{address[1]}"
    return str(address)


def _autopilot_heartbeat(frame: Frame) -> bool:
    """A vehicle's HEARTBEAT: from an autopilot component, not a GCS's, not a peripheral's."""
    if frame.type != "HEARTBEAT" or frame.compid != mav.MAV_COMP_ID_AUTOPILOT1:
        return False
    return bool(
        frame.msg.type != mav.MAV_TYPE_GCS and frame.msg.autopilot != mav.MAV_AUTOPILOT_INVALID
    )
