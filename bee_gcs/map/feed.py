"""Latest-value fan-out to every page: a slow browser loses frames, never slows the flight."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from dataclasses import dataclass


@dataclass
class FeedStats:
    """What the feed did: frames offered, frames dropped because a page was behind."""

    published: int = 0
    dropped: int = 0
    clients: int = 0


class Subscription:
    """One page's bounded queue of encoded frames; full means drop the oldest."""

    def __init__(self, size: int, stats: FeedStats) -> None:
        self._queue: asyncio.Queue[str] = asyncio.Queue(maxsize=size)
        self._stats = stats

    def offer(self, frame: str) -> None:
        if self._queue.full():
            self._queue.get_nowait()
            self._stats.dropped += 1
        self._queue.put_nowait(frame)

    async def next(self) -> str:
        return await self._queue.get()


class MapFeed:
    """Hands each encoded frame to every subscribed page without waiting for any of them."""

    def __init__(self, *, queue_size: int = 2) -> None:
        self._size = queue_size
        self._subscriptions: set[Subscription] = set()
        self.stats = FeedStats()
        self.latest: str | None = None

    def publish(self, frame: str) -> None:
        self.latest = frame
        self.stats.published += 1
        for subscription in self._subscriptions:
            subscription.offer(frame)

    @asynccontextmanager
    async def subscribe(self) -> AsyncIterator[Subscription]:
        subscription = Subscription(self._size, self.stats)
        if self.latest is not None:
            subscription.offer(self.latest)
        self._subscriptions.add(subscription)
        self.stats.clients = len(self._subscriptions)
        try:
            yield subscription
        finally:
            self._subscriptions.discard(subscription)
            self.stats.clients = len(self._subscriptions)
