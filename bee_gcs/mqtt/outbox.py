"""The bridge's bounded outbox: events, acks and status waiting for the broker.

Full, it drops the oldest message and counts it (warning once per streak):
the flight never waits for the broker.
"""

from __future__ import annotations

import asyncio
import logging
from collections import deque
from dataclasses import dataclass

import aiomqtt

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Outgoing:
    topic: str
    payload: bytes
    qos: int
    retain: bool


class Outbox:
    """Messages to publish in order; `wake` is set whenever one is added."""

    def __init__(self, size: int) -> None:
        self.size = size
        self.wake = asyncio.Event()
        self.published = 0  # delivered
        self.dropped = 0  # dropped because the outbox was full
        self._items: deque[Outgoing] = deque(maxlen=size)
        self._warned = False

    def put(self, topic: str, payload: bytes, *, qos: int, retain: bool = False) -> None:
        if len(self._items) == self.size:
            self.dropped += 1  # the deque drops the oldest on append
            if not self._warned:
                self._warned = True
                log.warning("mqtt: outbox full (%d): dropping the oldest messages", self.size)
        self._items.append(Outgoing(topic, payload, qos, retain))
        self.wake.set()

    async def drain(self, client: aiomqtt.Client) -> None:
        """Publish everything waiting; on a failure the message stays first in line."""
        while self._items:
            item = self._items.popleft()
            try:
                await client.publish(item.topic, item.payload, qos=item.qos, retain=item.retain)
            except BaseException:
                # Not delivered: back to the front, unless newer messages filled the outbox.
                if len(self._items) < self.size:
                    self._items.appendleft(item)
                else:
                    self.dropped += 1
                raise
            self.published += 1
        self._warned = False
