"""The map's web server: the page, its assets, tiles and one WebSocket per browser.

aiohttp serves HTTP and WebSockets on the flight's own event loop (no thread,
no second process), so the server is a task in the flight's TaskGroup and
shuts down with it. It only reads frames and hands commands to a callback.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import time
from collections.abc import AsyncIterator, Awaitable, Callable, Mapping
from contextlib import asynccontextmanager
from dataclasses import replace
from importlib import resources
from pathlib import Path
from typing import Any, Protocol

from aiohttp import WSMsgType, web

from bee_gcs.map.feed import MapFeed
from bee_gcs.map.frames import HEAT_LAYERS, LAYERS
from bee_gcs.map.guard import MapGuard, content_security_policy, secure_headers
from bee_gcs.map.settings import MapSettings, page_urls
from bee_gcs.map.tiles import MbTiles

log = logging.getLogger(__name__)

_ROLE = web.RequestKey("role", str)
Json = dict[str, Any]
# Validates and carries out one command; returns its ack (id, command, accepted, reason).
CommandSink = Callable[[Mapping[str, Any]], Awaitable[Json]]
HEAT_PERIOD_S = 10.0  # wall seconds between two looks at the heat layers (sent if changed)


class MapSource(Protocol):
    """What the page shows: the mission (once) and frames (live) or a timeline (replay)."""

    def mission(self) -> Json: ...

    def frame(self) -> Json | None: ...

    def timeline(self) -> list[Json] | None: ...


_STATIC = resources.files("bee_gcs.map") / "static"
_TYPES = {
    ".html": "text/html",
    ".js": "text/javascript",
    ".css": "text/css",
    ".png": "image/png",
    ".svg": "image/svg+xml",
}


def static_bytes(name: str) -> bytes:
    """One shipped asset (also used by the report to write a page that opens from disk)."""
    return (_STATIC / name).read_bytes()


class MapServer:
    """Serves one flight's (or one replay's) map; `run()` pumps frames at `settings.rate_hz`."""

    def __init__(
        self, settings: MapSettings, source: MapSource, *, commands: CommandSink | None = None
    ) -> None:
        self.settings = settings
        self.source = source
        self.commands = commands
        self.feed = MapFeed()
        self.port = settings.port
        self._tiles = MbTiles(settings.mbtiles) if settings.mbtiles else None
        self._timeline: str | None = None
        self._sockets: set[web.WebSocketResponse] = set()
        self._mission_doc = json.dumps({**self._mission(), "replay": self._is_replay()})
        self._runner: web.AppRunner | None = None
        self._guard = MapGuard(settings, port=settings.port)
        self._policy = content_security_policy(settings)

    # -- lifecycle ----------------------------------------------------------------------------

    async def start(self) -> None:
        app = web.Application(middlewares=[self._authorise])
        app.on_response_prepare.append(self._headers)
        app.router.add_get("/", self._index)
        app.router.add_get("/mission.json", self._mission_json)
        app.router.add_get("/timeline.json", self._timeline_json)
        app.router.add_get("/ws", self._websocket)
        app.router.add_get("/static/{name:.+}", self._static)
        # 2^30 tiles a side is past any imagery: longer numbers are not a route at all.
        app.router.add_get("/tiles/{z:\\d{1,2}}/{x:\\d{1,10}}/{y:\\d{1,10}}", self._tile)
        self._runner = web.AppRunner(app, handle_signals=False, access_log=None)
        await self._runner.setup()
        site = web.TCPSite(self._runner, self.settings.host, self.settings.port)
        await site.start()
        self.port = int(self._runner.addresses[0][1])
        if self.settings.port == 0:
            self._guard = MapGuard(self.settings, port=self.port)
        for url in self.urls(with_token=False):
            log.info("map at %s", url)

    async def close(self) -> None:
        """Tell every page the flight is over (so it stops reconnecting), then stop."""
        for ws in list(self._sockets):
            with contextlib.suppress(ConnectionError, RuntimeError):
                await ws.send_json({"type": "end"})
                await ws.close()
        if self._runner is not None:
            await self._runner.cleanup()
            self._runner = None
        if self._tiles is not None:
            self._tiles.close()

    def url(self, *, with_token: bool = False) -> str:
        return replace(self.settings, port=self.port).url(with_token=with_token)

    def urls(self, *, with_token: bool = True) -> list[str]:
        """Where the page opens, from this machine or (bound to every interface) from others."""
        return page_urls(replace(self.settings, port=self.port), with_token=with_token)

    async def run(self) -> None:
        """Publish the latest frame to every page at the map rate, until cancelled."""
        period_s = 1.0 / self.settings.rate_hz
        heat_due_s = 0.0
        while True:
            try:
                frame = self.source.frame()
                if frame is not None:
                    now_s = time.monotonic()
                    # The heat layers change a little every frame, and weigh more than all
                    # the vehicles: each page gets them at most every HEAT_PERIOD_S.
                    heat = now_s >= heat_due_s
                    if heat:
                        heat_due_s = now_s + HEAT_PERIOD_S
                    self._publish(frame, heat=heat)
            except Exception:
                # The map is observability: a bad frame is logged, the flight flies on.
                log.exception("map: could not build a frame")
            await asyncio.sleep(period_s)

    def _publish(self, frame: Json, *, heat: bool) -> None:
        body = {k: v for k, v in frame.items() if k not in LAYERS}
        layers = {
            name: _compact(frame[name])
            for name in LAYERS
            if name in frame and (heat or name not in HEAT_LAYERS)
        }
        self.feed.publish(_compact({"type": "frame", **body}), layers)

    # -- authorisation ------------------------------------------------------------------------

    @web.middleware
    async def _authorise(
        self, request: web.Request, handler: Callable[[web.Request], Awaitable[web.StreamResponse]]
    ) -> web.StreamResponse:
        verdict = self._guard.judge(request)
        if verdict.refusal is not None:
            return verdict.refusal
        request[_ROLE] = verdict.role
        return await handler(request)

    async def _headers(self, request: web.Request, response: web.StreamResponse) -> None:
        secure_headers(response, self._policy)

    # -- handlers -----------------------------------------------------------------------------

    async def _index(self, request: web.Request) -> web.Response:
        return web.Response(body=static_bytes("index.html"), content_type="text/html")

    async def _static(self, request: web.Request) -> web.Response:
        name = request.match_info["name"]
        parts = Path(name).parts
        if ".." in parts or name.startswith("/"):
            raise web.HTTPNotFound()
        target = _STATIC.joinpath(*parts)
        if not target.is_file():
            raise web.HTTPNotFound()
        kind = _TYPES.get(Path(name).suffix, "application/octet-stream")
        return web.Response(body=target.read_bytes(), content_type=kind)

    async def _mission_json(self, request: web.Request) -> web.Response:
        return web.Response(text=self._mission_doc, content_type="application/json")

    async def _timeline_json(self, request: web.Request) -> web.Response:
        timeline = self._timeline_text()
        if timeline is None:
            raise web.HTTPNotFound()
        return web.Response(text=timeline, content_type="application/json")

    def _timeline_text(self) -> str | None:
        if self._timeline is None:
            timeline = self.source.timeline()
            if timeline is not None:
                self._timeline = json.dumps(timeline, allow_nan=False)
        return self._timeline

    async def _tile(self, request: web.Request) -> web.Response:
        if self._tiles is None:
            raise web.HTTPNotFound()
        z, x, y = (int(request.match_info[k]) for k in ("z", "x", "y"))
        if not self._tiles.covers(z, x, y):
            raise web.HTTPNotFound()
        data = await asyncio.to_thread(self._tiles.tile, z, x, y)
        if data is None:
            raise web.HTTPNotFound()
        return web.Response(body=data, content_type=self._tiles.content_type)

    async def _websocket(self, request: web.Request) -> web.StreamResponse:
        # Host, Origin and token were checked for this upgrade as for every request.
        ws = web.WebSocketResponse(heartbeat=10.0, max_msg_size=64 * 1024)
        await ws.prepare(request)
        role = request[_ROLE]
        await ws.send_json({"type": "hello", "role": role, "replay": self._is_replay()})
        self._sockets.add(ws)
        try:
            async with self.feed.subscribe() as subscription, asyncio.TaskGroup() as tasks:
                sender = tasks.create_task(
                    self._send_frames(ws, subscription.next), name="map.send"
                )
                try:
                    async for message in ws:
                        if message.type is WSMsgType.TEXT:
                            await ws.send_json(await self._on_text(message.data, role))
                finally:
                    sender.cancel()
        finally:
            self._sockets.discard(ws)
        return ws

    def _is_replay(self) -> bool:
        return self._timeline_text() is not None

    async def _send_frames(
        self, ws: web.WebSocketResponse, next_frame: Callable[[], Awaitable[str]]
    ) -> None:
        with contextlib.suppress(ConnectionError):
            while not ws.closed:
                await ws.send_str(await next_frame())

    async def _on_text(self, text: str, role: str) -> Json:
        try:
            message = json.loads(text)
        except json.JSONDecodeError:
            return _ack(None, None, accepted=False, reason="not JSON")
        if not isinstance(message, dict) or message.get("type") != "command":
            return _ack(None, None, accepted=False, reason='expected {"type": "command", ...}')
        command = message.get("command")
        command_id = command.get("id") if isinstance(command, dict) else None
        name = command.get("command") if isinstance(command, dict) else None
        if role != "operator":
            return _ack(command_id, name, accepted=False, reason="read-only viewer: no token")
        if self.commands is None:
            return _ack(command_id, name, accepted=False, reason="a replay takes no commands")
        if not isinstance(command, dict):
            return _ack(None, None, accepted=False, reason="command: expected an object")
        return {"type": "ack", **(await self.commands(command))}

    def _mission(self) -> Json:
        doc = self.source.mission()
        tiles = self._tiles
        if tiles is not None:
            doc["tiles"] = {
                "url": "/tiles/{z}/{x}/{y}",
                "min_zoom": tiles.min_zoom,
                "max_zoom": tiles.max_zoom,
                "attribution": tiles.attribution,
            }
        elif self.settings.tiles_url is not None:
            doc["tiles"] = {"url": self.settings.tiles_url, "min_zoom": 0, "max_zoom": 22}
        return doc


def _compact(doc: Any) -> str:
    # No spaces after separators: with 250 vehicles of 12 columns, 12 bytes a vehicle.
    return json.dumps(doc, allow_nan=False, separators=(",", ":"))


def _ack(command_id: Any, command: Any, *, accepted: bool, reason: str) -> Json:
    return {
        "type": "ack",
        "id": command_id,
        "command": command,
        "accepted": accepted,
        "reason": reason,
    }


@asynccontextmanager
async def open_map_server(
    settings: MapSettings, source: MapSource, *, commands: CommandSink | None = None
) -> AsyncIterator[MapServer]:
    """A started map server, listening on entry and closed on exit."""
    server = MapServer(settings, source, commands=commands)
    await server.start()
    try:
        yield server
    finally:
        await server.close()
