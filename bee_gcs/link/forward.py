"""Another ground station beside us (`fly --forward URL`), as MAVProxy's `--out` does.

Every frame a vehicle sends us is copied, byte for byte, to the station; every
frame the station sends goes, byte for byte, to the vehicle it targets (or to
all of them when it targets none). Nothing is rewritten: with signing on the
station signs with the mission's key, and a frame it sends unsigned, badly
signed or replayed is dropped and counted here before any vehicle sees it. A
frame from the station that claims our own sysid or a vehicle's is dropped and
counted too: it would feed the vehicles' GCS-loss failsafe in our name, or
echo a vehicle back at itself. What the station makes a vehicle do (a mode
change) is the pilot's: the flight sees it in the vehicle's HEARTBEAT and the
authority rules decide (flight/failsafes.py).

The copy out goes through a bounded queue drained by this forward's own task:
a station that cannot keep up loses frames (counted), never the flight's loop.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable
from dataclasses import dataclass

from bee_gcs.link.codec import Codec, Frame, FrameKind
from bee_gcs.link.transport import Address, Transport

log = logging.getLogger(__name__)

QUEUE_FRAMES = 4096  # frames waiting for the station: a few seconds of a swarm's telemetry


@dataclass(frozen=True)
class ForwardCounts:
    """What went through one forward, for metrics.json `forward[]`."""

    url: str
    frames_out: int  # vehicles' frames sent to the station
    dropped_out: int  # vehicles' frames lost: the queue to the station was full
    frames_in: int  # the station's frames sent on to vehicles
    rejected_in: int  # the station's frames dropped: signing, a sysid not its own, garbage


class Forward:
    """One other ground station: `offer` the vehicles' frames; its own go to `to_vehicles`."""

    def __init__(
        self,
        transport: Transport,
        *,
        codec: Callable[[], Codec],
        to_vehicles: Callable[[Frame], None],
        not_its_sysid: Callable[[int], bool],
        queue_frames: int = QUEUE_FRAMES,
    ) -> None:
        self.transport = transport
        self._codec = codec
        self._to_vehicles = to_vehicles
        self._not_its_sysid = not_its_sysid
        self._queue: asyncio.Queue[bytes] = asyncio.Queue(maxsize=queue_frames)
        # The station's addresses: udpout's remote at once, a udpin's once heard.
        self._codecs: dict[Address, Codec] = {a: codec() for a in transport.initial_addresses}
        self.frames_out = 0
        self.dropped_out = 0
        self.frames_in = 0
        self.rejected_in = 0
        self._told: set[str] = set()
        transport.attach(self._receive)

    @property
    def url(self) -> str:
        return self.transport.url

    def counts(self) -> ForwardCounts:
        return ForwardCounts(
            self.url, self.frames_out, self.dropped_out, self.frames_in, self.rejected_in
        )

    def offer(self, raw: bytes) -> None:
        """A vehicle's frame, for the station (dropped and counted when the queue is full)."""
        try:
            self._queue.put_nowait(raw)
        except asyncio.QueueFull:
            self.dropped_out += 1

    async def run(self) -> None:
        """Keep the station's connection and send it the vehicles' frames until cancelled."""
        async with asyncio.TaskGroup() as tg:
            tg.create_task(self.transport.run(), name=f"link.forward[{self.url}]")
            tg.create_task(self._drain(), name=f"link.forward.out[{self.url}]")

    async def _drain(self) -> None:
        while True:
            frames = [await self._queue.get()]
            while not self._queue.empty():
                frames.append(self._queue.get_nowait())
            if not self._codecs:
                continue  # a udpin nobody has talked to yet: nowhere to send
            for raw in frames:  # one frame a datagram, as the vehicles send them
                for address in self._codecs:
                    self.transport.send(raw, address)
            self.frames_out += len(frames)

    def _receive(self, transport: Transport, address: Address, data: bytes) -> None:
        codec = self._codecs.get(address)
        if codec is None:
            codec = self._codecs[address] = self._codec()
            log.info("%s: a ground station at %s", self.url, address)
        for frame in codec.decode(data):
            if frame.kind is not FrameKind.MESSAGE:
                self._reject(frame, str(frame.kind.value))
            elif self._not_its_sysid(frame.sysid):
                self._reject(frame, f"sysid {frame.sysid} is ours or a vehicle's")
            else:
                self.frames_in += 1
                self._to_vehicles(frame)

    def _reject(self, frame: Frame, why: str) -> None:
        self.rejected_in += 1
        if why not in self._told:  # once per reason: a station may send thousands
            self._told.add(why)
            log.warning(
                "%s: dropping the station's frames (%s), counted in metrics.json forward[]",
                self.url,
                why,
            )
