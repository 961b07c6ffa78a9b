"""Re-streaming a log at `--speed X`: raw frames to `--forward URL`, the swarm to `--mqtt URL`."""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from collections.abc import AsyncIterator, Callable, Iterable
from typing import TYPE_CHECKING, Literal

from bee_gcs.errors import InputError
from bee_gcs.link.tlog import TlogFrame
from bee_gcs.link.transport import open_transport
from bee_gcs.replay.reading import LogReplay

if TYPE_CHECKING:
    from bee_gcs.mqtt import MqttBridge

log = logging.getLogger(__name__)

_PACE_SLACK_S = 0.002  # do not sleep for less than this (wall seconds)
_SNAPSHOT_PERIOD_S = 0.05  # wall seconds between swarm snapshots handed to the MQTT bridge
_YIELD_EVERY = 256  # frames between yields to the event loop when re-streaming flat out


async def stream(
    reader: Iterable[TlogFrame],
    state: LogReplay,
    *,
    speed: float,
    forward: str | None,
    mqtt: str | None,
) -> None:
    """Feed the frames at `speed` times the pace they were logged, forwarding as we go."""
    bridge = None
    if mqtt is not None:
        from bee_gcs.mqtt import MqttBridge

        bridge = MqttBridge(
            mqtt,
            mission_name=state.mission.name,
            grid=state.mission.grid,
            origin=state.mission.origin,
            state_rate_hz=state.mission.mqtt.state_rate_hz,
        )
    async with _open_forward(forward) as send, asyncio.TaskGroup() as tg:
        background = []
        if bridge is not None:
            background.append(tg.create_task(bridge.run(), name="replay.mqtt"))
        try:
            wall0 = time.monotonic()
            first_unix_s: float | None = None
            covered = found = 0  # events already told
            next_update_s = 0.0
            for n, fr in enumerate(reader):
                if first_unix_s is None:
                    first_unix_s = fr.t_unix_s
                ahead_s = (fr.t_unix_s - first_unix_s) / speed - (time.monotonic() - wall0)
                if ahead_s > _PACE_SLACK_S:
                    await asyncio.sleep(ahead_s)
                elif n % _YIELD_EVERY == 0:
                    await asyncio.sleep(0)  # behind schedule: still let the bridge run
                if send is not None and fr.sysid != state.gcs_sysid:
                    send(fr.frame)
                state.feed(fr)
                swarm = state.swarm
                covered = tell_events(bridge, swarm.covered_events, covered, "hotspot_covered")
                found = tell_events(bridge, swarm.found_events, found, "hotspot_detected")
                if bridge is not None and time.monotonic() >= next_update_s:
                    bridge.update(state.snapshot())  # the bridge samples the latest anyway
                    next_update_s = time.monotonic() + _SNAPSHOT_PERIOD_S
            if bridge is not None:
                bridge.update(state.snapshot())
        finally:
            for task in background:
                task.cancel()


def tell_events(
    bridge: MqttBridge | None,
    events: list[tuple[float, int, int]],
    told: int,
    kind: Literal["hotspot_covered", "hotspot_detected"],
) -> int:
    """Log (and publish) the events after the first `told`; how many are told now."""
    what = "covered" if kind == "hotspot_covered" else "found (truth)"
    for t_s, k, sysid in events[told:]:
        log.info("hotspot %d %s by vehicle %d at %.1f s", k, what, sysid, t_s)
        if bridge is not None:
            bridge.event(
                kind, t_s=t_s, sysid=sysid, message=f"hotspot {k} {what}", data={"hotspot": k}
            )
    return len(events)


@contextlib.asynccontextmanager
async def _open_forward(url: str | None) -> AsyncIterator[Callable[[bytes], None] | None]:
    """A send function for raw frames to a MAVLink URL through the link's transport."""
    if url is None:
        yield None
        return
    async with open_transport(url) as port:
        if not port.initial_addresses:
            raise InputError(f"--forward: {url}: needs a destination, e.g. udpout:HOST:PORT")
        address = port.initial_addresses[0]
        # Nothing is attached to the port: what the destination sends back is discarded.

        def send(frame: bytes) -> None:
            port.send(frame, address)

        yield send
