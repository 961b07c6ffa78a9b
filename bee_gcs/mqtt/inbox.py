"""Commands in: each message validated (through `bee_gcs.commands`), deduplicated, bounded.

The flight reads what passes; everything refused goes to the `reject` callback
(the bridge publishes it on the ack topic) with its id and the reason.
"""

from __future__ import annotations

import asyncio
import logging
from collections import deque
from collections.abc import Callable

from bee_gcs.commands import Command, CommandId
from bee_gcs.errors import CommandRejected
from bee_gcs.geo import Origin
from bee_gcs.mission import Grid
from bee_gcs.mqtt.payloads import read_command

log = logging.getLogger(__name__)

Reject = Callable[[CommandId | None, str | None, str], None]


class CommandInbox:
    """Valid commands not yet read by the flight; full, a new one is rejected as busy."""

    def __init__(
        self,
        *,
        grid: Grid,
        origin: Origin,
        reject: Reject,
        queue_size: int,
        recent_ids: int,
        max_payload_bytes: int,
    ) -> None:
        self._grid = grid
        self._origin = origin
        self._reject_to = reject
        self._queue: asyncio.Queue[Command] = asyncio.Queue(queue_size)
        self._queue_size = queue_size
        self._recent_ids: deque[CommandId] = deque(maxlen=recent_ids)
        self._max_payload_bytes = max_payload_bytes
        self.received = 0  # valid commands handed to the flight
        self.rejected = 0

    def get_nowait(self) -> Command | None:
        try:
            return self._queue.get_nowait()
        except asyncio.QueueEmpty:
            return None

    async def get(self) -> Command:
        return await self._queue.get()

    def handle(self, payload: bytes, *, retained: bool, implied: str | None = None) -> None:
        """One message from the cmd topic (`implied`: a one-command topic): queued, or rejected."""
        try:
            command = read_command(
                payload,
                grid=self._grid,
                origin=self._origin,
                max_bytes=self._max_payload_bytes,
                implied=implied,
            )
        except CommandRejected as exc:
            self._reject(exc.id, exc.command, str(exc))
            return
        if retained:
            # A retained command would be obeyed again at every reconnect.
            self._reject(command.id, command.name, "retained: publish commands without retain")
        elif command.id in self._recent_ids:
            self._reject(command.id, command.name, "duplicate id: already received")
        else:
            self._recent_ids.append(command.id)
            try:
                self._queue.put_nowait(command)
            except asyncio.QueueFull:
                self._reject(
                    command.id, command.name, f"busy: {self._queue_size} commands not yet handled"
                )
                return
            self.received += 1
            log.info("mqtt: command %s %r received", command.name, command.id)

    def _reject(self, command_id: CommandId | None, command: str | None, reason: str) -> None:
        self.rejected += 1
        log.warning("mqtt: command %r rejected: %s", command_id, reason)
        self._reject_to(command_id, command, reason)
