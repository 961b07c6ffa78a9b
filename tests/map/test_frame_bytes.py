"""What a page is sent: 250 vehicles in under 60 bytes each a frame, the layers when they change."""

from __future__ import annotations

import asyncio
import json
from typing import Any

import aiohttp

from bee_gcs.map.feed import MapFeed
from bee_gcs.map.frames import LAYERS as LAYER_NAMES
from bee_gcs.map.server import open_map_server
from bee_gcs.map.settings import MapSettings
from tests.map.survey import SurveySource

N = 250
LAYERS = set(LAYER_NAMES)


async def frames_of(ws: aiohttp.ClientWebSocketResponse, count: int) -> list[str]:
    texts: list[str] = []
    async with asyncio.timeout(60):
        while len(texts) < count:
            text = (await ws.receive()).data
            if json.loads(text)["type"] == "frame":
                texts.append(text)
    return texts


async def test_a_page_gets_250_vehicles_in_under_60_bytes_each_and_the_layers_once() -> None:
    source = SurveySource(N)
    async with (
        open_map_server(MapSettings(port=0, rate_hz=20), source) as server,
        aiohttp.ClientSession() as http,
    ):
        pump = asyncio.create_task(server.run())
        try:
            async with http.ws_connect(server.url() + "ws") as ws:
                texts = await frames_of(ws, 40)
            # A page that connects later gets every layer with its first frame.
            async with http.ws_connect(server.url() + "ws") as late:
                late_first = json.loads((await frames_of(late, 1))[0])
        finally:
            pump.cancel()
            await asyncio.gather(pump, return_exceptions=True)
    frames: list[dict[str, Any]] = [json.loads(t) for t in texts]
    # Bytes a vehicle, on average over every frame, the layers included (hotspots change as
    # vehicles reach them), and in every frame that carries only the vehicles.
    per_vehicle = [len(t) / N for t in texts]
    assert sum(per_vehicle) / len(per_vehicle) < 60, per_vehicle
    assert all(len(f["vehicles"]["sysid"]) == N for f in frames)
    assert {"heat", "hotspots"} <= set(frames[0]) and {"heat", "hotspots"} <= set(late_first)
    # The heat layer changed in every frame, but is sent at most every 10 s: once here.
    assert sum("heat" in f for f in frames) == 1
    only_vehicles = [b for b, f in zip(per_vehicle, frames, strict=True) if not LAYERS & set(f)]
    assert only_vehicles and max(only_vehicles) < 60, per_vehicle


async def test_a_page_that_dropped_the_frame_a_layer_changed_in_gets_it_with_the_next() -> None:
    feed = MapFeed(queue_size=2)
    async with feed.subscribe() as page:
        feed.publish('{"t_s":1}', {"hotspots": "[1]"})
        assert await page.next() == '{"t_s":1,"hotspots":[1]}'
        feed.publish('{"t_s":2}', {"hotspots": "[2]"})  # the change: dropped, page behind
        for t in (3, 4):
            feed.publish(f'{{"t_s":{t}}}', {"hotspots": "[2]"})
        assert [await page.next(), await page.next()] == ['{"t_s":3,"hotspots":[2]}', '{"t_s":4}']
    assert feed.stats.dropped == 1
