"""Routes MAVLink between transports and vehicle links by (connection, sysid).

The router is given its transports (`link/transport.py`: sockets and serial
lines; `link/memory.py` in tests) and opens none itself. Each (transport,
address) a frame came from is a peer with its own codec (and its own link id
when signing); a vehicle is answered unicast at the peer its packets come
from. Frames from sysids that are not ours are counted and ignored. A second
source claiming a sysid on one connection is an `IdentityConflict`
(`link/identity.py`): recorded, announced through `conflict_heard`, and its
frames kept out of the vehicle's state. With signing on, an unsigned, badly signed
or replayed frame decides nothing (no join, move, conflict or version rule reads
it): it is dropped and counted per source (`signing_rejected`). A vehicle joins
with an autopilot HEARTBEAT of an allowed MAV_TYPE from a sysid that may be a
vehicle (never 0, the broadcast, nor our own); another type is refused
(`refused_types`). Vehicle ids follow the order of the connections
(`identity.vehicle_ids`) until the flight fixes them. A vehicle's camera
components (compid 100..105)
feed `camera` (`link/camera.py`), never the state. The router also owns the two
fixed-rate loops of the link: GCS HEARTBEAT and the setpoint stream (which
also carries each vehicle's spaced resends). Other ground stations
(`add_forward`, link/forward.py) get a copy of every vehicle's frames and send
theirs, unchanged, to the vehicle they target.
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections import Counter, deque
from collections.abc import Sequence
from dataclasses import dataclass, field

from bee_gcs.errors import VehicleTypeError
from bee_gcs.link import codec as mav
from bee_gcs.link.camera import CAMERA_COMPIDS, CameraDetection, CameraReports
from bee_gcs.link.codec import Codec, Frame, FrameKind
from bee_gcs.link.forward import Forward
from bee_gcs.link.identity import (
    CONFLICT_WINDOW_S,
    IdentityConflict,
    SigningRejects,
    vehicle_ids,
)
from bee_gcs.link.tlog import TlogWriter, connection_tlog_path
from bee_gcs.link.transport import Address, Transport
from bee_gcs.link.vehicle import CommandParams, Peer, VehicleLink
from bee_gcs.model import CONNECTION_ID_STRIDE, MissionClock

log = logging.getLogger(__name__)

_LATENESS_KEPT = 100_000
# With signing on, what anyone without the key can send.
_SIGNING_REJECTS = frozenset({FrameKind.BAD_SIGNATURE, FrameKind.REPLAYED})


@dataclass(frozen=True)
class RouterParams:
    gcs_sysid: int = 255
    gcs_compid: int = 190  # MAV_COMP_ID_MISSIONPLANNER
    sysids: tuple[int, ...] | None = None  # None: the first `max_vehicles` autopilots heard
    max_vehicles: int | None = None
    heartbeat_hz: float = 1.0
    setpoint_hz: float = 10.0
    signing_key: bytes | None = field(default=None, repr=False)  # never shown
    allowed_types: frozenset[int] | None = None  # MAV_TYPEs that may be vehicles; None: any
    allowed_names: tuple[str, ...] = ()  # the same, as the mission spells them (for errors)
    command: CommandParams = field(default_factory=CommandParams)


class Router:
    """Every transport of the GCS, every peer behind them, one VehicleLink per (connection, sysid).

    `vehicles` is keyed by vehicle id (`identity.vehicle_ids`): the sysid, plus 1000
    for each earlier connection with a vehicle of that sysid.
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
        # One tlog per connection (tlog.connection_tlog_path): sysid 1 on two networks is
        # two vehicles, and a tlog frame does not say which network it came over.
        self._tlogs: dict[int, TlogWriter] = {}
        self.transports: list[Transport] = []
        self.forwards: list[Forward] = []  # other ground stations (link/forward.py)
        self.vehicles: dict[int, VehicleLink] = {}  # by vehicle id
        self._links: dict[tuple[int, int], VehicleLink] = {}  # by (connection, sysid)
        self._ids_fixed = False
        self._streams: dict[int, dict[tuple[int, int, int], int]] = {}  # per connection
        self._peers: dict[tuple[int, Address], Peer] = {}
        self._connection: dict[int, int] = {}  # id(transport) -> its index
        self.conflicts: list[IdentityConflict] = []
        self.conflict_heard = asyncio.Event()  # set on each conflict or refused type
        self.frames_from_conflicts = 0  # frames of a second source, kept out of the state
        self.signing_rejected = SigningRejects()
        self.refused_types: dict[tuple[int, int], VehicleTypeError] = {}  # (connection, sysid)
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

    def add_forward(self, transport: Transport) -> None:
        """Another ground station on `transport`: the vehicles' frames to it, its to them."""
        p = self.params

        def codec() -> Codec:
            # Its own signing streams: a station's frames are checked as it signs them.
            return Codec(sysid=p.gcs_sysid, compid=p.gcs_compid, signing_key=p.signing_key)

        def not_its_sysid(sysid: int) -> bool:
            return sysid == p.gcs_sysid or any(s == sysid for _, s in self._links)

        self.forwards.append(
            Forward(
                transport, codec=codec, to_vehicles=self._from_station, not_its_sysid=not_its_sysid
            )
        )

    def _from_station(self, frame: Frame) -> None:
        """A forwarded station's frame, unchanged, to the vehicle it targets or to all."""
        target = getattr(frame.msg, "target_system", 0)
        peers = {
            id(link.peer): link.peer
            for link in self._links.values()
            if link.peer is not None and target in (0, link.sysid)
        }
        for peer in peers.values():
            peer.send(frame.raw)

    async def run(self) -> None:
        """Keep transports alive and stream HEARTBEAT and setpoints until cancelled."""
        try:
            await self._run()
        finally:
            for tlog in self._tlogs.values():
                tlog.close()

    async def _run(self) -> None:
        async with asyncio.TaskGroup() as tg:
            for transport in self.transports:
                tg.create_task(transport.run(), name=f"link.transport[{transport.url}]")
            for forward in self.forwards:
                tg.create_task(forward.run(), name=f"link.forward[{forward.url}]")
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
                streams=self._streams.setdefault(connection, {}),
            )

            tlog = self._tlog_of(connection)

            def send(frame: bytes, port: Transport = port, address: Address = address) -> None:
                if tlog is not None:
                    tlog.write(frame)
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

    def _tlog_of(self, connection: int) -> TlogWriter | None:
        """The first connection's frames go to the flight's tlog, each other's to its own."""
        if self._tlog is None or connection == 0:
            return self._tlog
        tlog = self._tlogs.get(connection)
        if tlog is None:
            tlog = self._tlogs[connection] = TlogWriter(
                connection_tlog_path(self._tlog.path, connection)
            )
        return tlog

    def _receive(self, port: Transport, address: Address, data: bytes) -> None:
        peer = self._peer(port, address)
        for frame in peer.codec.decode(data):
            if frame.kind is FrameKind.MESSAGE:
                tlog = self._tlog_of(peer.connection)
                if tlog is not None:
                    tlog.write(frame.raw)
                if self.forwards and frame.sysid not in (0, self.params.gcs_sysid):
                    for forward in self.forwards:  # ours never go out as a vehicle's
                        forward.offer(frame.raw)
            self._route(frame, peer)

    def _route(self, frame: Frame, peer: Peer) -> None:
        key = (peer.connection, frame.sysid)
        link = self._links.get(key)
        if frame.kind in _SIGNING_REJECTS:
            # Anyone can send these: they decide nothing, and only the vehicle's own
            # count in its link quality.
            self.signing_rejected.drop(peer.label, frame.sysid, mavlink1=frame.mavlink1)
            if link is not None and peer is link.peer:
                link.handle(frame)
            return
        if link is None:
            if frame.kind is not FrameKind.MESSAGE or not self._admit(frame, peer):
                if not self._may_join(frame.sysid):
                    self._ignore(frame)
                return
            link = self._join(key, peer)
        if frame.kind is FrameKind.MESSAGE and frame.compid in CAMERA_COMPIDS:
            self._camera(link, frame)  # its own sequence numbers: not the autopilot's state
            return
        if frame.kind is FrameKind.MESSAGE and frame.compid != link.compid:
            self.ignored_components += 1
            return
        # CRC errors count against the sysid from any source (a noisy link is worth
        # knowing). Only a decoded message can claim the sysid.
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

    def _join(self, key: tuple[int, int], peer: Peer) -> VehicleLink:
        connection, sysid = key
        link = VehicleLink(
            sysid,
            clock=self._clock,
            gcs_sysid=self.params.gcs_sysid,
            command_params=self.params.command,
            vehicle_id=self._next_id(sysid),
            connection=self.transports[connection].url,
        )
        link.peer = peer
        self._links[key] = link
        if not self._ids_fixed:
            self._renumber()
        self.vehicles[link.vehicle_id] = link
        log.info("vehicle %d heard on %s", link.vehicle_id, peer.label)
        # Our first heartbeat at once, not up to a period later: a real ArduCopter that
        # heard our sysid before (fly restarted) still counts from that last heartbeat,
        # and preflight sets FS_GCS_ENABLE and arms within a second, so its GCS
        # failsafe disarmed it on arming ("GCS Failsafe - Disarming").
        peer.send(peer.codec.heartbeat())
        self.new_vehicle.set()
        return link

    def _next_id(self, sysid: int) -> int:
        """Once ids are fixed, a new vehicle's: after every vehicle of its sysid."""
        return sum(s == sysid for _, s in self._links) * CONNECTION_ID_STRIDE + sysid

    def _renumber(self) -> None:
        """Every vehicle's id from the order of the connections, whichever was heard first."""
        ids = vehicle_ids(self._links)
        moved = {}
        for key, link in self._links.items():
            if link.vehicle_id != ids[key] and link.vehicle_id in self.vehicles:
                moved[link.vehicle_id] = ids[key]
                log.info(
                    "vehicle %d is vehicle %d: ids follow the order of the connections",
                    link.vehicle_id,
                    ids[key],
                )
            link.renumber(ids[key])
        self.vehicles = {link.vehicle_id: link for link in self._links.values()}
        if moved:
            self.camera.renumber(moved)

    def fix_vehicle_ids(self) -> None:
        """From now on no vehicle changes its id (the flight knows them): the connect
        phase's end. A vehicle heard later takes the next free id of its sysid."""
        self._ids_fixed = True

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

    def _refuse_type(self, peer: Peer, frame: Frame) -> None:
        key = (peer.connection, frame.sysid)
        if key not in self.refused_types:
            name = mav.mav_type_name(int(frame.msg.type))
            refusal = VehicleTypeError(frame.sysid, peer.label, name, self.params.allowed_names)
            self.refused_types[key] = refusal
            log.error("%s", refusal)
            self.conflict_heard.set()

    def _may_join(self, sysid: int) -> bool:
        """Could this sysid still become one of our vehicles (once its HEARTBEAT comes)?

        `sysids` are allowed on every connection; `max_vehicles` counts them all.
        """
        p = self.params
        if sysid in (0, p.gcs_sysid):  # the broadcast sysid (to every vehicle), our own
            return False
        if p.sysids is not None:
            return sysid in p.sysids
        return p.max_vehicles is None or len(self.vehicles) < p.max_vehicles

    def _admit(self, frame: Frame, peer: Peer) -> bool:
        """A new vehicle: an autopilot's HEARTBEAT, of a type we fly, from a sysid we expect."""
        if not (_autopilot_heartbeat(frame) and self._may_join(frame.sysid)):
            return False
        allowed = self.params.allowed_types
        if allowed is not None and frame.msg.type not in allowed:
            self._refuse_type(peer, frame)
            return False
        return True

    def _ignore(self, frame: Frame) -> None:
        if self.ignored_sysids[frame.sysid] == 0 and frame.kind is FrameKind.MESSAGE:
            why = {
                0: "the broadcast sysid, never a vehicle",
                self.params.gcs_sysid: "the ground station's own, link.gcs_sysid",
            }.get(frame.sysid, "not one of the mission's vehicles")
            log.warning("ignoring sysid %d (%s)", frame.sysid, why)
        self.ignored_sysids[frame.sysid] += 1

    def check_types(self) -> None:
        """VehicleTypeError if an autopilot of a type the mission does not fly was heard."""
        for refusal in self.refused_types.values():
            raise refusal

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
