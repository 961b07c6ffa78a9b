"""The real map server on its own event loop in a thread, for a browser test to open."""

from __future__ import annotations

import asyncio
import threading
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from typing import Any

from bee_gcs.map.server import MapServer, MapSource, open_map_server
from bee_gcs.map.settings import MapSettings


async def refuse_all(command: Mapping[str, Any]) -> dict[str, Any]:
    return {
        "id": command.get("id"),
        "command": command.get("command"),
        "accepted": False,
        "reason": "a test page",
    }


@contextmanager
def serving_in_thread(settings: MapSettings, source: MapSource) -> Iterator[MapServer]:
    """A started server pumping `source`'s frames; stopped (and its pages told) on exit."""
    started = threading.Event()
    box: dict[str, Any] = {}

    async def serve() -> None:
        stop = asyncio.Event()
        box["stop"] = stop
        box["loop"] = asyncio.get_running_loop()
        async with open_map_server(settings, source, commands=refuse_all) as server:
            box["server"] = server
            started.set()
            pump = asyncio.create_task(server.run(), name="map")
            await stop.wait()
            pump.cancel()
            await asyncio.gather(pump, return_exceptions=True)

    def main() -> None:
        try:
            asyncio.run(serve())
        finally:
            started.set()

    thread = threading.Thread(target=main, name="map-server", daemon=True)
    thread.start()
    assert started.wait(timeout=30), "the map server did not start"
    assert "server" in box, "the map server failed to start"
    try:
        yield box["server"]
    finally:
        box["loop"].call_soon_threadsafe(box["stop"].set)
        thread.join(timeout=30)
