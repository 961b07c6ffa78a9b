"""N vehicles in one process: their sockets, the sim clock, the dynamics loop, faults.

Sim time runs `speedup` times faster than wall time. The dynamics step at a fixed 50 Hz
of sim time, vectorised over all vehicles; each vehicle's logic runs after every second
step (25 Hz of sim time) and its streams once per loop turn (at least 20 Hz of sim
time), so per-vehicle Python work stays small.
"""

from __future__ import annotations

import asyncio
import functools
import heapq
import itertools
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from sitl_stub import dynamics, payload
from sitl_stub.autopilots import DIALECTS
from sitl_stub.camera import Camera
from sitl_stub.config import MAX_SYSID, FleetConfig, sysid_of
from sitl_stub.dialect import mode_by_name
from sitl_stub.faults import Fault, FaultState
from sitl_stub.link import Link
from sitl_stub.transport import TcpProtocol, UdpProtocol, socket_host, split_url
from sitl_stub.vehicle import Vehicle
from sitl_stub.world import BootParams, World

log = logging.getLogger(__name__)

DYNAMICS_DT_S = 0.02  # 50 Hz of sim time
LOGIC_PERIOD_S = 0.05  # streams at >= 20 Hz of sim time
STEPS_PER_LOGIC = 2  # vehicle logic at >= 25 Hz of sim time
MAX_WALL_PERIOD_S = 0.02
MAX_BACKLOG_S = 1.0  # sim seconds the loop may fall behind before it stops catching up
MAX_STALL_S = 0.25  # ... or this much wall time, whichever is more
MAX_UDP_PEERS = 8
MAX_TCP_BUFFER_BYTES = 256 * 1024
VERBOSE_VEHICLES = 20  # up to this many, the log names each vehicle as it comes up


@dataclass(order=True)
class _Delayed:
    release_s: float
    seq: int
    action: Callable[[], None] = field(compare=False)


class Fleet:
    """All vehicles of one stub process."""

    def __init__(self, config: FleetConfig) -> None:
        self.config = config
        self.dialect = DIALECTS[config.autopilot]
        n = config.vehicles
        east = (np.arange(n) - (n - 1) / 2.0) * config.spacing_m
        spawn = np.stack([np.zeros(n), east, np.zeros(n)], axis=1)
        self.world = World(config.home, spawn)
        self.params = dynamics.DynamicsParams(wind_gust_m_s=config.wind_gust_m_s)
        seeds = np.random.SeedSequence(config.seed).spawn(2 * n + 1)
        self.rng = np.random.default_rng(seeds[0])
        boot = BootParams.fast() if config.fast_boot else BootParams()
        self._boot = boot
        self.vehicles = [
            Vehicle(
                i,
                sysid=sysid_of(config.sysid_base, i),
                dialect=self.dialect,
                world=self.world,
                boot=boot,
                faults=FaultState(rng=np.random.default_rng(seeds[1 + n + i])),
                rng=np.random.default_rng(seeds[1 + i]),
            )
            for i in range(n)
        ]
        for v in self.vehicles:
            v.set_params(dict(config.params))
            self._fit_camera(v)
            self._fit_payload(v)
        # Beyond 255 vehicles sysids repeat; the first vehicle with a sysid answers queries.
        self.by_sysid: dict[int, Vehicle] = {}
        for v in self.vehicles:
            self.by_sysid.setdefault(v.sysid, v)
        if n > MAX_SYSID:
            log.warning("%d vehicles: MAVLink has %d sysids, so they repeat", n, MAX_SYSID)
        self.endpoints: list[str] = []
        self._pending = sorted(config.faults, key=lambda f: f.at_s)
        self._duplicates_due: list[int] = []  # sysids a scheduled `duplicate` fault claims
        self._stalls_due: list[float] = []  # sim seconds the whole loop is to stop for
        self._booting = list(self.vehicles)  # not yet ready (no position), for the log
        self._udp: list[asyncio.DatagramTransport] = []
        self._udp_links: list[dict[tuple[str, int], Link]] = [{} for _ in range(n)]
        self._servers: list[asyncio.Server] = []
        self._delayed: list[_Delayed] = []
        self._seq = itertools.count()
        self.sim_s = 0.0
        self.lag_events = 0
        self._wall0 = self._started_wall = time.monotonic()
        self._sim0 = 0.0

    def _target_sim_s(self) -> float:
        return self._sim0 + (time.monotonic() - self._wall0) * self.config.speedup

    async def open(self) -> list[tuple[int, str]]:
        """Bind every vehicle's socket; returns (sysid, endpoint) per vehicle."""
        loop = asyncio.get_running_loop()
        cfg = self.config
        if cfg.listen is not None:
            scheme, host, base = split_url(cfg.listen)
            if scheme != "tcp":
                raise ValueError(f"--listen supports tcp:HOST:PORT, not {cfg.listen!r}")
            for i in range(cfg.vehicles):
                port = base + 10 * i if base else 0
                server = await loop.create_server(
                    functools.partial(TcpProtocol, self, i), host, port
                )
                self._servers.append(server)
                bound = server.sockets[0].getsockname()
                self.endpoints.append(f"tcp:{bound[0]}:{bound[1]}")
        else:
            assert cfg.gcs is not None
            scheme, host, port = split_url(cfg.gcs)
            if scheme not in ("udpout", "udp"):
                raise ValueError(f"--gcs supports udpout:HOST:PORT, not {cfg.gcs!r}")
            for i in range(cfg.vehicles):
                await self._open_udp(i)
        return [(v.sysid, ep) for v, ep in zip(self.vehicles, self.endpoints, strict=True)]

    async def _open_udp(self, i: int) -> str:
        """Vehicle i's own UDP socket, sending to the GCS address; returns its endpoint."""
        assert self.config.gcs is not None
        _, host, port = split_url(self.config.gcs)
        transport, _ = await asyncio.get_running_loop().create_datagram_endpoint(
            functools.partial(UdpProtocol, self, i),
            local_addr=(host if host in ("127.0.0.1", "localhost") else "0.0.0.0", 0),
        )
        self._udp.append(transport)
        bound = transport.get_extra_info("sockname")
        self.endpoints.append(f"{bound[0]}:{bound[1]}")
        self._udp_link(i, (socket_host(host), port))
        return self.endpoints[-1]

    def close(self) -> None:
        for transport in self._udp:
            transport.close()
        for server in self._servers:
            server.close()

    def _new_link(self, i: int, name: str, write: Callable[[bytes], None]) -> Link:
        v = self.vehicles[i]
        link = Link(
            name,
            write,
            sysid=v.sysid,
            streams_hz=dict(self.dialect.default_streams_hz),
            signing_key=self.config.signing_key,
            now_s=self.sim_s,
            phase=(i * 0.6180339887) % 1.0,
        )
        link.mavlink1 = v.faults.mavlink1
        v.links.append(link)
        return link

    def _udp_link(self, i: int, addr: tuple[str, int]) -> Link:
        links = self._udp_links[i]
        link = links.get(addr)
        if link is None:
            if len(links) >= MAX_UDP_PEERS:
                oldest = next(iter(links))
                self.close_link(i, links.pop(oldest))
            transport = self._udp[i]
            faults = self.vehicles[i].faults

            def write(frame: bytes) -> None:
                self._send(faults, lambda data: transport.sendto(data, addr), frame)

            link = self._new_link(i, f"udp:{addr[0]}:{addr[1]}", write)
            links[addr] = link
        return link

    def open_tcp_link(self, i: int, transport: asyncio.Transport) -> Link:
        faults = self.vehicles[i].faults
        peer = transport.get_extra_info("peername")

        def put(data: bytes) -> None:
            # Bounded: a peer that stops reading loses telemetry, not our memory.
            if not transport.is_closing() and (
                transport.get_write_buffer_size() < MAX_TCP_BUFFER_BYTES
            ):
                transport.write(data)

        return self._new_link(
            i, f"tcp:{peer[0]}:{peer[1]}", lambda frame: self._send(faults, put, frame)
        )

    def close_link(self, i: int, link: Link) -> None:
        links = self.vehicles[i].links
        if link in links:
            links.remove(link)

    def _send(self, faults: FaultState, put: Callable[[bytes], None], frame: bytes) -> None:
        if faults.drop_out():
            return
        frame = faults.corrupt(frame)
        release = faults.release_s(self.sim_s)
        if release <= self.sim_s:
            put(frame)
        else:
            heapq.heappush(self._delayed, _Delayed(release, next(self._seq), lambda: put(frame)))

    def on_datagram(self, i: int, data: bytes, addr: tuple[str, int]) -> None:
        self.on_data(i, self._udp_link(i, addr), data)

    def on_data(self, i: int, link: Link, data: bytes) -> None:
        faults = self.vehicles[i].faults
        if faults.silent(self.sim_s) or faults.drop_in():
            return
        release = faults.release_s(self.sim_s)
        if release <= self.sim_s:
            self._deliver(i, link, data)
        else:
            heapq.heappush(
                self._delayed,
                _Delayed(release, next(self._seq), lambda: self._deliver(i, link, data)),
            )

    def _deliver(self, i: int, link: Link, data: bytes) -> None:
        vehicle = self.vehicles[i]
        if vehicle.faults.silent(self.sim_s):
            return
        for msg in link.parse(data):
            try:
                vehicle.handle(link, msg, self.sim_s)
            except Exception:
                # One bad message never stops the vehicle.
                log.exception("vehicle %d failed on %s", vehicle.sysid, msg.get_type())

    def query(self, sysid: int) -> dict[str, object]:
        return self.by_sysid[sysid].truth()

    def inject(self, fault: Fault) -> None:
        """Apply `fault` now; a `duplicate` appears on the loop's next turn."""
        if fault.kind == "pilot" and fault.mode:
            mode_by_name(self.dialect, fault.mode)  # KeyError: the CLI and control say so
        if fault.kind == "duplicate":
            self._check_duplicate(fault.sysid)
            self._duplicates_due.append(fault.sysid)
            return
        if fault.kind == "stall":
            if fault.sysid != 0 or not math.isfinite(fault.duration_s) or fault.duration_s < 0:
                raise ValueError("stall stops the whole stub: wants sysid 0 and a duration_s")
            log.info("fault stall at %.1f s: the stub stops for %g s", self.sim_s, fault.duration_s)
            self._stalls_due.append(fault.duration_s)
            return
        targets = self.vehicles if fault.sysid == 0 else [self.by_sysid[fault.sysid]]
        log.info("fault %s on %s at %.1f s", fault.kind, fault.sysid or "all", self.sim_s)
        for v in targets:
            v.faults.apply(fault, self.sim_s)
            if fault.kind == "mavlink1":
                for link in v.links:
                    link.mavlink1 = True

    def _fit_camera(self, v: Vehicle) -> None:
        if self.config.camera is not None:
            # Its own generator per vehicle (and per duplicate): the same seed, the same finds.
            seed = np.random.SeedSequence([self.config.seed, 0xCA, len(self.vehicles), v.i])
            v.camera = Camera(self.config.camera, self.world, np.random.default_rng(seed))

    def _fit_payload(self, v: Vehicle) -> None:
        v.payload, v.endurance_mah, v.swap = payload.fitted(self.config, len(self.vehicles), v.i)

    def _check_duplicate(self, sysid: int) -> None:
        if sysid not in self.by_sysid:
            raise ValueError(f"duplicate: no vehicle has sysid {sysid}")

    async def spawn_duplicate(self, sysid: int) -> str:
        """A second vehicle claiming `sysid`: 2 m north of the first one's boot point, its
        own codec (sequence numbers) and, on UDP, its own socket. Returns its endpoint."""
        self._check_duplicate(sysid)
        first = self.by_sysid[sysid]
        k = len(self.vehicles)
        i = self.world.add((first.boot_ned[0] + 2.0, first.boot_ned[1], 0.0))
        seeds = np.random.SeedSequence([self.config.seed, k]).spawn(2)
        v = Vehicle(
            i,
            sysid=sysid,
            dialect=self.dialect,
            world=self.world,
            boot=self._boot,
            faults=FaultState(rng=np.random.default_rng(seeds[0])),
            rng=np.random.default_rng(seeds[1]),
        )
        v.set_params(dict(self.config.params))
        self._fit_camera(v)
        self._fit_payload(v)
        self.vehicles.append(v)
        self._booting.append(v)
        self._udp_links.append({})
        if self._udp:
            endpoint = await self._open_udp(i)
        else:
            # TCP: it talks on the first one's connections, interleaved with it.
            for link in list(first.links):
                self._new_link(i, link.name, link.write)
            endpoint = self.endpoints[first.i]
            self.endpoints.append(endpoint)
        log.info("duplicate sysid %d appears at %s", sysid, endpoint)
        return endpoint

    def stats(self) -> dict[str, object]:
        wall = time.monotonic() - self._started_wall
        return {
            "sim_s": self.sim_s,
            "wall_s": wall,
            "speedup_achieved": self.sim_s / wall if wall > 0 else 0.0,
            "lag_events": self.lag_events,
            "vehicles": len(self.vehicles),
        }

    async def run(self) -> None:
        """Step the world forever (cancel to stop)."""
        cfg = self.config
        wall_period = max(0.002, min(MAX_WALL_PERIOD_S, LOGIC_PERIOD_S / cfg.speedup))
        # Ride out a stall of the machine of up to MAX_STALL_S of wall time by catching
        # up; beyond that, sim time falls behind instead of jumping.
        max_backlog_s = max(MAX_BACKLOG_S, MAX_STALL_S * cfg.speedup)
        self._started_wall = self._wall0 = time.monotonic()
        self._sim0 = self.sim_s
        world = self.world
        vehicles = self.vehicles
        self._inject_due()  # faults from boot (e.g. --mavlink1) act on the first packet
        while True:
            for v in vehicles:  # the loop's sleep below ran their sockets' callbacks
                v.inputs_read_s = self.sim_s
            target = self._target_sim_s()
            if target - self.sim_s > max_backlog_s:
                self.lag_events += 1
                self._sim0, self._wall0 = self.sim_s, time.monotonic()
                target = self.sim_s
            steps = int((target - self.sim_s) / DYNAMICS_DT_S)
            while steps > 0:
                # Logic between short runs of dynamics, so a catch-up stays accurate.
                chunk = min(steps, STEPS_PER_LOGIC)
                steps -= chunk
                state = world.state
                for _ in range(chunk):
                    state = dynamics.step(
                        state, world.setpoint, DYNAMICS_DT_S, self.params, self.rng
                    )
                world.state = state
                self.sim_s += chunk * DYNAMICS_DT_S
                world.refresh()
                self._logic(chunk * DYNAMICS_DT_S)
            while self._duplicates_due:
                await self.spawn_duplicate(self._duplicates_due.pop(0))
            for v in vehicles:
                v.stream(self.sim_s)
            while self._stalls_due:
                # As a descheduled process: nothing runs, not even the sockets. Beyond the
                # backlog the loop does not catch up, so sim time falls behind for good.
                time.sleep(self._stalls_due.pop(0) / cfg.speedup)  # noqa: ASYNC251
            next_step_wall = (DYNAMICS_DT_S - (target - self.sim_s)) / cfg.speedup
            await asyncio.sleep(max(wall_period, min(next_step_wall, MAX_WALL_PERIOD_S)))

    def _inject_due(self) -> None:
        while self._pending and self._pending[0].at_s <= self.sim_s:
            self.inject(self._pending.pop(0))

    def _logic(self, dt_s: float) -> None:
        now = self.sim_s
        self._inject_due()
        while self._delayed and self._delayed[0].release_s <= now:
            heapq.heappop(self._delayed).action()
        for v in self.vehicles:
            v.tick(now, dt_s)
        if self._booting:
            self._log_ready()

    def _log_ready(self) -> None:
        """Say when vehicles have their position (each, for a small fleet), then all."""
        booting = [v for v in self._booting if not v.position_ok]
        if len(self.vehicles) <= VERBOSE_VEHICLES:
            for v in self._booting:
                if v.position_ok:
                    log.info("vehicle %d ready: GPS fix and position at %.1f s", v.sysid, v.now_s)
        if not booting:
            log.info("all %d vehicles ready at %.1f s", len(self.vehicles), self.sim_s)
        self._booting = booting
