"""The flight's MQTT side, `MqttBridge`: connects, publishes and receives in the background.

`MqttBridge` is an observability component: the flight starts `run()` as a
named task and feeds it through non-blocking calls (`update`, `event`, `ack`);
it reads commands from `commands()` or `command_nowait()`. Nothing here ever
blocks the flight or raises into it: the bridge connects in the background,
reconnects with backoff, samples the latest snapshot at `state_rate_hz`
instead of queueing states, and keeps events and acks in a bounded outbox that
drops the oldest (and counts the drops). Topics and payloads: docs/MQTT.md.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import time
from collections.abc import AsyncIterator, Callable, Mapping
from dataclasses import dataclass

import aiomqtt

from bee_gcs.commands import Command, CommandId
from bee_gcs.errors import MqttConfigError
from bee_gcs.geo import Origin
from bee_gcs.mission import Grid, Mission
from bee_gcs.model import EventKind
from bee_gcs.mqtt.cancellation import first_to_fail, honour_cancellation
from bee_gcs.mqtt.connection import is_auth_failure, parse_url, tls_context
from bee_gcs.mqtt.inbox import CommandInbox
from bee_gcs.mqtt.outbox import Outbox
from bee_gcs.mqtt.payloads import (
    JsonScalar,
    SwarmSnapshot,
    Topics,
    ack_payload,
    coverage_payload,
    event_payload,
    state_payload,
    status_payload,
)

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class MqttParams:
    """Tunables of the bridge. Seconds are wall seconds (a sped-up stub does not change them)."""

    outbox_size: int = 1000  # events, acks, status; full: the oldest is dropped and counted
    command_queue_size: int = 16  # valid commands not yet read by the flight; full: rejected
    incoming_queue_size: int = 64  # aiomqtt's max_queued_incoming_messages; full: discarded
    backoff_initial_s: float = 0.5
    backoff_max_s: float = 30.0
    keepalive_s: int = 15  # the broker publishes the last will after 1.5x this of silence
    connect_timeout_s: float = 10.0
    operation_timeout_s: float = 5.0  # publish, subscribe, CONNACK
    goodbye_timeout_s: float = 2.0  # on exit: flush the outbox, then the offline status
    max_payload_bytes: int = 4096  # larger commands are rejected unread
    recent_ids: int = 256  # command ids remembered to reject duplicates


@dataclass(frozen=True)
class MqttStats:
    """Counters of one bridge, for logs, tests and metrics.json."""

    connected: bool
    attempts: int  # connection attempts
    connections: int  # successful ones
    published: int  # outbox messages delivered (states and coverage are not counted)
    dropped: int  # outbox messages dropped because it was full
    commands_received: int  # valid commands handed to the flight
    commands_rejected: int  # rejected by the bridge (malformed, unknown, duplicate, queue full)
    last_error: str | None


class MqttBridge:
    """The flight's MQTT side. Start `run()` as a task; feed it with `update`, `event`, `ack`.

    Every method but `run` and `commands` is synchronous and never blocks or raises.
    """

    def __init__(
        self,
        url: str,
        *,
        mission_name: str,
        grid: Grid,
        origin: Origin,
        ca_file: str | None = None,
        state_rate_hz: float = 2.0,
        params: MqttParams | None = None,
        wall_clock: Callable[[], float] = time.time,
    ) -> None:
        """Validate everything now (MqttConfigError is an InputError): bad settings fail early."""
        self.url = parse_url(url)
        self._tls = tls_context(self.url, ca_file)
        if not (math.isfinite(state_rate_hz) and state_rate_hz > 0):
            raise MqttConfigError("mqtt.state_rate_hz", f"must be > 0 (got {state_rate_hz:g})")
        self.mission_name = mission_name
        self.topics = Topics.of(self.url.prefix, mission_name)
        self._period_s = 1.0 / state_rate_hz
        self._params = params or MqttParams()
        self._wall = wall_clock
        self._outbox = Outbox(self._params.outbox_size)
        self._inbox = CommandInbox(
            grid=grid,
            origin=origin,
            reject=self._publish_rejection,
            queue_size=self._params.command_queue_size,
            recent_ids=self._params.recent_ids,
            max_payload_bytes=self._params.max_payload_bytes,
        )
        self._snapshot: SwarmSnapshot | None = None
        self._phase: str | None = None
        self._connected = False
        self._attempts = 0
        self._connections = 0
        self._last_error: str | None = None
        self._warned_auth = False

    @classmethod
    def from_mission(
        cls, mission: Mission, *, params: MqttParams | None = None
    ) -> MqttBridge | None:
        """The bridge the mission's `mqtt:` block asks for; None when `mqtt.url` is not set."""
        if mission.mqtt.url is None:
            return None
        return cls(
            mission.mqtt.url,
            mission_name=mission.name,
            grid=mission.grid,
            origin=mission.origin,
            ca_file=mission.mqtt.ca_file,
            state_rate_hz=mission.mqtt.state_rate_hz,
            params=params,
        )

    # -- the flight's side: synchronous, never blocking, never raising -------------------------

    def update(self, snapshot: SwarmSnapshot) -> None:
        """The latest swarm state (replaces the previous one; published at state_rate_hz).

        A phase different from the last one publishes the retained status and a
        `phase_changed` event at once.
        """
        self._snapshot = snapshot
        if snapshot.phase != self._phase:
            previous, self._phase = self._phase, snapshot.phase
            self._outbox.put(self.topics.status, self._status(online=True), qos=1, retain=True)
            self.event(
                "phase_changed",
                t_s=snapshot.t_s,
                message=f"phase {snapshot.phase}",
                data={"from": previous, "to": snapshot.phase},
            )

    def event(
        self,
        kind: EventKind,
        *,
        t_s: float,
        sysid: int | None = None,
        message: str = "",
        data: Mapping[str, JsonScalar] | None = None,
    ) -> None:
        """Publish one event on PREFIX/MISSION/events (through the bounded outbox)."""
        payload = event_payload(
            kind, t_s=t_s, wall_s=self._wall(), sysid=sysid, message=message, data=data or {}
        )
        self._outbox.put(self.topics.events, payload, qos=1)

    def ack(self, command: Command, *, accepted: bool, reason: str = "") -> None:
        """The flight's verdict on a command it read: published on PREFIX/MISSION/cmd/ack."""
        level = logging.INFO if accepted else logging.WARNING
        log.log(
            level,
            "mqtt: command %s %r %s%s",
            command.name,
            command.id,
            "accepted" if accepted else "refused",
            f": {reason}" if reason else "",
        )
        payload = ack_payload(
            command.id, command.name, accepted=accepted, reason=reason, wall_s=self._wall()
        )
        self._outbox.put(self.topics.ack, payload, qos=1)

    def command_nowait(self) -> Command | None:
        """The next valid command, or None (for a flight loop that polls once per tick)."""
        return self._inbox.get_nowait()

    async def commands(self) -> AsyncIterator[Command]:
        """Valid commands, in arrival order, forever; the flight acks each with `ack`."""
        while True:
            yield await self._inbox.get()

    @property
    def stats(self) -> MqttStats:
        return MqttStats(
            connected=self._connected,
            attempts=self._attempts,
            connections=self._connections,
            published=self._outbox.published,
            dropped=self._outbox.dropped,
            commands_received=self._inbox.received,
            commands_rejected=self._inbox.rejected,
            last_error=self._last_error,
        )

    # -- the background task ---------------------------------------------------------------------

    async def run(self) -> None:
        """Connect, publish and receive until cancelled, reconnecting with backoff.

        Failure policy: observability never takes the flight down, so this
        returns only by cancellation and raises nothing else; errors are logged.
        """
        p = self._params
        backoff_s = p.backoff_initial_s
        failing = False  # in a streak of failed attempts: only the first one is logged
        while True:
            self._attempts += 1
            connections = self._connections
            error: Exception | None = None
            try:
                await self._session()
            except (aiomqtt.MqttError, OSError) as exc:
                error = exc
            except Exception as exc:
                # A bug of ours: log it with its traceback, then carry on as after a drop.
                error = exc
                log.error("mqtt: internal error, reconnecting", exc_info=exc)
            self._connected = False
            self._last_error = str(error)
            honour_cancellation()
            if self._connections > connections:
                backoff_s = p.backoff_initial_s
                log.warning(
                    "mqtt: connection to %s lost (%s); reconnecting", self.url.redacted, error
                )
            elif is_auth_failure(error):
                if not self._warned_auth:
                    self._warned_auth = True
                    log.error(
                        "mqtt: %s refused the credentials of user %r (%s): fix the user and "
                        "password in mqtt.url; retrying up to every %g s, the flight goes on",
                        self.url.redacted,
                        self.url.username,
                        error,
                        p.backoff_max_s,
                    )
            elif not failing:
                log.warning(
                    "mqtt: cannot reach %s (%s); retrying with backoff up to %g s, "
                    "the flight goes on",
                    self.url.redacted,
                    error,
                    p.backoff_max_s,
                )
            failing = True
            await asyncio.sleep(backoff_s)
            backoff_s = min(backoff_s * 2, p.backoff_max_s)

    async def _session(self) -> None:
        """One connection: subscribe, then send and receive until it breaks or we are cancelled."""
        p = self._params
        client = aiomqtt.Client(
            self.url.host,
            self.url.port,
            username=self.url.username,
            password=self.url.password,
            will=aiomqtt.Will(
                self.topics.status,
                status_payload(
                    self.mission_name,
                    online=False,
                    phase=None,
                    reason="connection lost",
                    wall_s=None,
                ),
                qos=1,
                retain=True,
            ),
            keepalive=p.keepalive_s,
            timeout=p.operation_timeout_s,
            max_queued_incoming_messages=p.incoming_queue_size,
            tls_context=self._tls,
        )
        async with contextlib.AsyncExitStack() as stack:
            async with asyncio.timeout(p.connect_timeout_s):
                await stack.enter_async_context(client)
            self._connected = True
            self._connections += 1
            self._last_error = None
            log.info("mqtt: connected to %s", self.url.redacted)
            try:
                await client.publish(
                    self.topics.status, self._status(online=True), qos=1, retain=True
                )
                await self._subscribe(client)
                await first_to_fail(
                    asyncio.create_task(self._receive(client), name="mqtt.receive"),
                    asyncio.create_task(self._send(client), name="mqtt.send"),
                )
            except asyncio.CancelledError:
                await self._goodbye(client)
                raise

    async def _subscribe(self, client: aiomqtt.Client) -> None:
        for topic, what in ((self.topics.cmd, "commands"), (self.topics.detections, "detections")):
            granted = await client.subscribe(topic, qos=1)
            codes = [getattr(g, "value", g) for g in granted]
            if any(not isinstance(c, int) or c >= 0x80 for c in codes):
                log.error("mqtt: the broker refused the subscription to %s: no %s", topic, what)

    async def _goodbye(self, client: aiomqtt.Client) -> None:
        """On a clean exit: what is left in the outbox, then the retained offline status."""
        try:
            async with asyncio.timeout(self._params.goodbye_timeout_s):
                await self._outbox.drain(client)
                status = self._status(online=False, reason="ground station stopped")
                await client.publish(self.topics.status, status, qos=1, retain=True)
            log.info("mqtt: offline status published")
        except (aiomqtt.MqttError, OSError, TimeoutError) as exc:
            log.warning("mqtt: could not publish the offline status (%s)", exc)

    async def _send(self, client: aiomqtt.Client) -> None:
        loop = asyncio.get_running_loop()
        next_state_s = loop.time()
        while True:
            honour_cancellation()
            self._outbox.wake.clear()
            await self._outbox.drain(client)
            if loop.time() >= next_state_s:
                await self._publish_snapshot(client)
                # Behind schedule (a slow broker): skip, never burst to catch up.
                next_state_s = max(next_state_s + self._period_s, loop.time())
            with contextlib.suppress(TimeoutError):
                async with asyncio.timeout_at(next_state_s):
                    await self._outbox.wake.wait()

    async def _publish_snapshot(self, client: aiomqtt.Client) -> None:
        snap = self._snapshot
        if snap is None:
            return
        wall_s = self._wall()
        for v in snap.vehicles:
            payload = state_payload(v, t_s=snap.t_s, phase=snap.phase, wall_s=wall_s)
            await client.publish(self.topics.vehicle_state(v.sysid), payload, qos=0)
        if snap.coverage is not None:
            payload = coverage_payload(snap.coverage, t_s=snap.t_s, wall_s=wall_s)
            await client.publish(self.topics.coverage, payload, qos=0)

    async def _receive(self, client: aiomqtt.Client) -> None:
        async for message in client.messages:
            raw = message.payload
            payload = bytes(raw) if isinstance(raw, bytes | bytearray) else str(raw).encode()
            detection = message.topic.matches(self.topics.detections)
            self._inbox.handle(
                payload, retained=message.retain, implied="detection" if detection else None
            )

    def _publish_rejection(
        self, command_id: CommandId | None, command: str | None, reason: str
    ) -> None:
        payload = ack_payload(
            command_id, command, accepted=False, reason=reason, wall_s=self._wall()
        )
        self._outbox.put(self.topics.ack, payload, qos=1)

    def _status(self, *, online: bool, reason: str = "") -> bytes:
        return status_payload(
            self.mission_name, online=online, phase=self._phase, reason=reason, wall_s=self._wall()
        )
