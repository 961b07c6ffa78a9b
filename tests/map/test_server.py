"""The map server over real loopback sockets: the page, the WebSocket, tokens, origins, tiles."""

from __future__ import annotations

import asyncio
import json
import re
import sqlite3
from collections.abc import AsyncIterator, Mapping
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any

import aiohttp
import pytest

from bee_gcs.errors import MapConfigError
from bee_gcs.map.feed import MapFeed
from bee_gcs.map.server import MapServer, open_map_server
from bee_gcs.map.settings import MapSettings, make_settings, parse_bind

TOKEN = "a-test-token-of-24-chars"


class Source:
    """A mission with one vehicle that moves east one step per frame."""

    def __init__(self) -> None:
        self.n = 0

    def mission(self) -> dict[str, Any]:
        return {"name": "test", "corners": [[0, 0], [0, 1], [1, 1], [1, 0]]}

    def frame(self) -> dict[str, Any]:
        self.n += 1
        return {"t_s": float(self.n), "phase": "survey", "vehicles": [{"key": "1", "lon": self.n}]}

    def timeline(self) -> list[dict[str, Any]] | None:
        return None


async def accept_all(command: Mapping[str, Any]) -> dict[str, Any]:
    return {
        "id": command.get("id"),
        "command": command.get("command"),
        "accepted": True,
        "reason": "",
    }


@asynccontextmanager
async def serving(settings: MapSettings) -> AsyncIterator[MapServer]:
    async with open_map_server(settings, Source(), commands=accept_all) as server:
        pump = asyncio.create_task(server.run())
        try:
            yield server
        finally:
            pump.cancel()
            await asyncio.gather(pump, return_exceptions=True)


async def next_of_type(ws: aiohttp.ClientWebSocketResponse, kind: str) -> dict[str, Any]:
    async with asyncio.timeout(10):
        while True:
            msg = json.loads((await ws.receive()).data)
            if msg["type"] == kind:
                return msg


async def test_loopback_page_streams_frames_and_takes_commands() -> None:
    async with serving(MapSettings(port=0, rate_hz=20)) as server, aiohttp.ClientSession() as http:
        async with http.get(server.url()) as page:
            assert page.status == 200
            assert "leaflet.js" in await page.text()
        async with http.get(server.url() + "static/vendor/leaflet/leaflet.js") as asset:
            assert asset.status == 200
        async with http.ws_connect(server.url() + "ws") as ws:
            assert (await next_of_type(ws, "hello"))["role"] == "operator"
            first = await next_of_type(ws, "frame")
            later = await next_of_type(ws, "frame")
            assert later["t_s"] > first["t_s"]
            await ws.send_json({"type": "command", "command": {"id": 7, "command": "pause"}})
            ack = await next_of_type(ws, "ack")
            assert ack == {
                "type": "ack",
                "id": 7,
                "command": "pause",
                "accepted": True,
                "reason": "",
            }


async def test_bound_beyond_loopback_without_token_gets_401_and_nothing_else() -> None:
    settings = MapSettings(host="0.0.0.0", port=0, token=TOKEN)
    # unsafe: aiohttp's jar keeps no cookies from IP-address hosts unless told; browsers do.
    jar = aiohttp.CookieJar(unsafe=True)
    async with serving(settings) as server, aiohttp.ClientSession(cookie_jar=jar) as http:
        for path in ("", "mission.json", "static/app.js", "ws"):
            async with http.get(server.url() + path) as refused:
                assert refused.status == 401
                assert "token" in await refused.text()
                assert "leaflet" not in await refused.text()
        async with http.get(server.url() + "?token=wrong-token-wrong-token") as wrong:
            assert wrong.status == 401
        async with http.get(server.url(with_token=True)) as page:
            assert page.status == 200
        # The cookie set with the page carries the token to the WebSocket.
        async with http.ws_connect(server.url() + "ws") as ws:
            assert (await next_of_type(ws, "hello"))["role"] == "operator"


async def test_read_only_viewers_watch_but_cannot_command() -> None:
    settings = MapSettings(host="0.0.0.0", port=0, token=TOKEN, viewers=True)
    async with (
        serving(settings) as server,
        aiohttp.ClientSession() as http,
        http.ws_connect(server.url() + "ws") as ws,
    ):
        assert (await next_of_type(ws, "hello"))["role"] == "viewer"
        await next_of_type(ws, "frame")
        await ws.send_json({"type": "command", "command": {"id": "v1", "command": "land"}})
        ack = await next_of_type(ws, "ack")
        assert ack["accepted"] is False
        assert "read-only" in ack["reason"]


async def test_cross_origin_websocket_is_refused() -> None:
    async with serving(MapSettings(port=0)) as server, aiohttp.ClientSession() as http:
        with pytest.raises(aiohttp.WSServerHandshakeError) as refused:
            await http.ws_connect(server.url() + "ws", origin="http://evil.example")
        assert refused.value.status == 403


async def test_slow_page_loses_oldest_frames_and_they_are_counted() -> None:
    feed = MapFeed(queue_size=2)
    async with feed.subscribe() as slow:
        for i in range(10):
            feed.publish(str(i))
        assert [await slow.next(), await slow.next()] == ["8", "9"]
    assert feed.stats.dropped == 8
    assert feed.stats.clients == 0


def make_mbtiles(path: Path, tile: bytes) -> None:
    with sqlite3.connect(path) as db:
        db.execute("CREATE TABLE metadata (name TEXT, value TEXT)")
        db.execute(
            "CREATE TABLE tiles (zoom_level INT, tile_column INT, tile_row INT, tile_data BLOB)"
        )
        db.executemany(
            "INSERT INTO metadata VALUES (?, ?)",
            [("format", "png"), ("minzoom", "0"), ("maxzoom", "3"), ("name", "forest")],
        )
        # MBTiles rows count from the south (TMS): XYZ y=1 at z=1 is row 0.
        db.execute("INSERT INTO tiles VALUES (1, 0, 0, ?)", (tile,))


async def test_mbtiles_are_served_by_the_ground_station(tmp_path: Path) -> None:
    tile = b"\x89PNG\r\n\x1a\nfake"
    make_mbtiles(tmp_path / "forest.mbtiles", tile)
    settings = make_settings("0", mbtiles=tmp_path / "forest.mbtiles")
    async with serving(settings) as server, aiohttp.ClientSession() as http:
        async with http.get(server.url() + "mission.json") as doc:
            assert (await doc.json())["tiles"]["url"] == "/tiles/{z}/{x}/{y}"
        async with http.get(server.url() + "tiles/1/0/1") as found:
            assert found.status == 200
            assert found.content_type == "image/png"
            assert await found.read() == tile
        async with http.get(server.url() + "tiles/1/0/0") as missing:
            assert missing.status == 404


def test_a_bad_mbtiles_file_is_refused_naming_it(tmp_path: Path) -> None:
    bad = tmp_path / "notes.mbtiles"
    bad.write_text("not sqlite")
    with pytest.raises(MapConfigError, match=r"notes\.mbtiles: not an MBTiles file"):
        MapServer(make_settings("0", mbtiles=bad), Source())


@pytest.mark.parametrize(
    ("text", "expected"),
    [("8080", ("127.0.0.1", 8080)), ("0.0.0.0:9000", ("0.0.0.0", 9000)), ("[::1]:81", ("::1", 81))],
)
def test_bind_forms(text: str, expected: tuple[str, int]) -> None:
    assert parse_bind(text) == expected


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("http", "port must be 0..65535"),
        ("70000", "port must be 0..65535"),
        ("field-laptop:80", "host must be an IP address or localhost"),
        ("[::1]80", "expected [HOST]:PORT"),
    ],
)
def test_bad_bind_names_the_flag(text: str, message: str) -> None:
    with pytest.raises(MapConfigError, match="^--map: " + re.escape(message)):
        parse_bind(text)


def test_beyond_loopback_a_token_is_made_or_taken_from_the_environment(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.delenv("BEE_GCS_MAP_TOKEN", raising=False)
    assert make_settings("8080").token is None
    made = make_settings("0.0.0.0:8080").token
    assert made is not None and len(made) >= 16
    assert made not in repr(make_settings("0.0.0.0:8080"))
    monkeypatch.setenv("BEE_GCS_MAP_TOKEN", TOKEN)
    assert make_settings("0.0.0.0:8080").token == TOKEN
    monkeypatch.setenv("BEE_GCS_MAP_TOKEN", "short")
    with pytest.raises(MapConfigError, match="at least 16 characters"):
        make_settings("0.0.0.0:8080")
