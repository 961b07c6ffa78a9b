"""Latest-value fan-out to every page: a slow browser loses frames, never slows the flight.

A frame is a small body (the vehicles, every time) and layers (heat, hotspots, ...) that
change rarely and weigh more than all the vehicles. Each page is sent a layer with the
first frame it gets after that layer changed, and never again until it changes: a page
that dropped the frame a change came in gets it with the next one, a page that just
connected gets every layer with its first frame.
"""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator, Mapping
from contextlib import asynccontextmanager
from dataclasses import dataclass


@dataclass
class FeedStats:
    """What the feed did: frames offered and dropped because a page was behind, bytes sent."""

    published: int = 0
    dropped: int = 0
    clients: int = 0
    frames_sent: int = 0
    bytes_sent: int = 0


@dataclass(frozen=True)
class Layer:
    """One layer's encoded JSON and its version (which publish changed it last)."""

    version: int
    text: str


class Subscription:
    """One page's bounded queue of frame bodies (full: drop the oldest) and the layers it has."""

    def __init__(self, size: int, feed: MapFeed) -> None:
        self._queue: asyncio.Queue[str] = asyncio.Queue(maxsize=size)
        self._feed = feed
        self._has: dict[str, int] = {}

    def offer(self, body: str) -> None:
        if self._queue.full():
            self._queue.get_nowait()
            self._feed.stats.dropped += 1
        self._queue.put_nowait(body)

    async def next(self) -> str:
        """The next frame as sent: its body with every layer this page does not have yet."""
        body = await self._queue.get()
        fresh = [
            f',"{name}":{layer.text}'
            for name, layer in self._feed.layers.items()
            if self._has.get(name) != layer.version
        ]
        self._has.update((name, layer.version) for name, layer in self._feed.layers.items())
        text = body[:-1] + "".join(fresh) + "}" if fresh else body
        self._feed.stats.frames_sent += 1
        self._feed.stats.bytes_sent += len(text)
        return text


class MapFeed:
    """Hands each encoded frame to every subscribed page without waiting for any of them."""

    def __init__(self, *, queue_size: int = 2) -> None:
        self._size = queue_size
        self._subscriptions: set[Subscription] = set()
        self.stats = FeedStats()
        self.latest: str | None = None
        self.layers: dict[str, Layer] = {}

    def publish(self, body: str, layers: Mapping[str, str] | None = None) -> None:
        """`body`: a JSON object's text; `layers`: name -> JSON text, kept until changed."""
        self.stats.published += 1
        for name, text in (layers or {}).items():
            held = self.layers.get(name)
            if held is None or held.text != text:
                self.layers[name] = Layer(self.stats.published, text)
        self.latest = body
        for subscription in self._subscriptions:
            subscription.offer(body)

    @asynccontextmanager
    async def subscribe(self) -> AsyncIterator[Subscription]:
        subscription = Subscription(self._size, self)
        if self.latest is not None:
            subscription.offer(self.latest)
        self._subscriptions.add(subscription)
        self.stats.clients = len(self._subscriptions)
        try:
            yield subscription
        finally:
            self._subscriptions.discard(subscription)
            self.stats.clients = len(self._subscriptions)
