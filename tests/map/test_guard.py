"""Who reaches the map, over real sockets: foreign Host and Origin, tile numbers, the token."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
import urllib.request
from http.cookiejar import CookieJar
from pathlib import Path

import aiohttp
import pytest

from bee_gcs.map.settings import MapSettings, make_settings
from bee_gcs.mission_file import load_mission
from tests.map.test_server import TOKEN, make_mbtiles, next_of_type, serving
from tests.replay.conftest import HAND_MISSION
from tests.replay.logs import two_vehicle_flight

ROOT = Path(__file__).resolve().parents[2]
PATHS = ("", "mission.json", "static/app.js", "tiles/1/0/1", "no-such-page")


async def test_a_foreign_host_name_gets_421_and_nothing_else(tmp_path: Path) -> None:
    # DNS rebinding: a page of rebind.example, its name now pointing at 127.0.0.1.
    make_mbtiles(tmp_path / "forest.mbtiles", b"\x89PNG\r\n\x1a\nfake")
    settings = make_settings("0", mbtiles=tmp_path / "forest.mbtiles")
    async with serving(settings) as server, aiohttp.ClientSession() as http:
        foreign = {"Host": f"rebind.example:{server.port}"}
        for path in PATHS:
            async with http.get(server.url() + path, headers=foreign) as refused:
                assert refused.status == 421, path
                body = await refused.text()
                assert "leaflet" not in body and "corners" not in body and "PNG" not in body
        with pytest.raises(aiohttp.WSServerHandshakeError) as upgrade:
            await http.ws_connect(server.url() + "ws", headers=foreign)
        assert upgrade.value.status == 421
        # The names it is bound to, with any port (an ssh tunnel changes the port).
        for host in (f"127.0.0.1:{server.port}", "localhost:9000", "LOCALHOST."):
            async with http.get(server.url() + "mission.json", headers={"Host": host}) as own:
                assert own.status == 200, host
        async with http.ws_connect(server.url() + "ws") as ws:
            assert (await next_of_type(ws, "hello"))["role"] == "operator"


async def test_a_foreign_host_is_refused_even_with_the_token() -> None:
    settings = MapSettings(host="0.0.0.0", port=0, token=TOKEN)
    async with serving(settings) as server, aiohttp.ClientSession() as http:
        bearer = {"Authorization": f"Bearer {TOKEN}"}
        async with http.get(server.url() + "mission.json", headers=bearer) as own:
            assert own.status == 200
        # Bound to every interface: reached at another of this machine's addresses.
        lan = next(u for u in server.urls() if "127.0.0.1" not in u)
        async with http.get(lan.split("?")[0] + "mission.json", headers=bearer) as other:
            assert other.status == 200
        foreign = {**bearer, "Host": "rebind.example"}
        async with http.get(server.url() + "mission.json", headers=foreign) as refused:
            assert refused.status == 421


async def test_a_foreign_origin_is_refused() -> None:
    async with serving(MapSettings(port=0)) as server, aiohttp.ClientSession() as http:
        for origin in ("http://evil.example", "null", f"http://localhost:{server.port + 1}"):
            async with http.get(server.url() + "mission.json", headers={"Origin": origin}) as r:
                assert r.status == 403, origin
            with pytest.raises(aiohttp.WSServerHandshakeError) as upgrade:
                await http.ws_connect(server.url() + "ws", origin=origin)
            assert upgrade.value.status == 403
        own = server.url().rstrip("/")
        async with http.ws_connect(server.url() + "ws", origin=own) as ws:
            assert (await next_of_type(ws, "hello"))["role"] == "operator"


async def test_tile_numbers_outside_the_file_get_404_at_once(tmp_path: Path) -> None:
    make_mbtiles(tmp_path / "forest.mbtiles", b"\x89PNG\r\n\x1a\nfake")  # zoom 0..3
    settings = make_settings("0", mbtiles=tmp_path / "forest.mbtiles")
    async with serving(settings) as server, aiohttp.ClientSession() as http:
        for z, x, y in [
            ("9" * 5000, "0", "0"),  # past Python's int-from-text limit
            ("100000000", "0", "0"),  # 1 << z would be a 12 MB integer
            ("99", "0", "0"),
            ("4", "0", "0"),  # just past the file's max zoom
            ("1", "2", "0"),  # x outside 0..2^z-1
            ("1", "0", "2"),
            ("1", "0", "9" * 30),
        ]:
            started = time.monotonic()
            async with http.get(server.url() + f"tiles/{z}/{x}/{y}") as refused:
                assert refused.status == 404, (z[:10], x, y[:10])
            assert time.monotonic() - started < 1.0
        async with http.get(server.url() + "tiles/1/0/1") as found:
            assert found.status == 200


async def test_the_token_moves_from_the_url_into_a_strict_cookie() -> None:
    settings = MapSettings(host="0.0.0.0", port=0, token=TOKEN)
    jar = aiohttp.CookieJar(unsafe=True)  # aiohttp keeps no cookies from IP hosts unless told
    async with serving(settings) as server, aiohttp.ClientSession(cookie_jar=jar) as http:
        page = server.url()
        async with http.get(page + "?token=" + TOKEN, allow_redirects=False) as first:
            assert first.status == 303
            assert first.headers["Location"] == "/"
            assert first.headers["Cache-Control"] == "no-store"
            cookie = first.headers["Set-Cookie"]
            assert TOKEN in cookie
            assert re.search(r"HttpOnly", cookie, re.I) and "SameSite=Strict" in cookie
            assert "Path=/" in cookie
        async with http.get(page + "mission.json?token=" + TOKEN, allow_redirects=False) as other:
            assert other.headers["Location"] == "/mission.json"
        # From here on the cookie alone: the page, its data and the WebSocket.
        for path in ("", "mission.json", "static/app.js"):
            async with http.get(page + path, allow_redirects=False) as later:
                assert later.status == 200, path
        async with http.ws_connect(page + "ws") as ws:
            assert (await next_of_type(ws, "hello"))["role"] == "operator"
        async with aiohttp.ClientSession() as stranger:
            async with stranger.get(page + "mission.json") as refused:
                assert refused.status == 401
            with pytest.raises(aiohttp.WSServerHandshakeError) as upgrade:
                await stranger.ws_connect(page + "ws")
            assert upgrade.value.status == 401


async def test_every_answer_carries_the_policy_headers() -> None:
    settings = MapSettings(host="0.0.0.0", port=0, token=TOKEN)
    async with serving(settings) as server, aiohttp.ClientSession() as http:
        cases = [
            ("?token=" + TOKEN, {}, 303),
            ("", {"Authorization": f"Bearer {TOKEN}"}, 200),
            ("static/app.js", {"Authorization": f"Bearer {TOKEN}"}, 200),
            ("mission.json", {}, 401),
            ("mission.json", {"Host": "rebind.example"}, 421),
            ("nothing", {"Authorization": f"Bearer {TOKEN}"}, 404),
        ]
        for path, headers, status in cases:
            async with http.get(server.url() + path, headers=headers, allow_redirects=False) as r:
                assert r.status == status, path
                assert r.headers["Referrer-Policy"] == "no-referrer"
                policy = r.headers["Content-Security-Policy"]
                assert "default-src 'self'" in policy
                assert "img-src 'self' data:;" in policy
                assert "frame-ancestors 'none'" in policy
                assert "unsafe" not in policy


async def test_an_external_tile_server_is_the_one_other_image_source() -> None:
    tiles = "https://{s}.tile.openstreetmap.org/{z}/{x}/{y}.png"
    async with (
        serving(MapSettings(port=0, tiles_url=tiles)) as server,
        aiohttp.ClientSession() as http,
        http.get(server.url()) as page,
    ):
        policy = page.headers["Content-Security-Policy"]
        assert "img-src 'self' data: https://*.tile.openstreetmap.org;" in policy
        assert "default-src 'self';" in policy


def test_bound_to_every_interface_it_prints_urls_other_machines_can_open(tmp_path: Path) -> None:
    (tmp_path / "hand.yaml").write_text(HAND_MISSION, encoding="utf-8")
    tlog = two_vehicle_flight(load_mission(tmp_path / "hand.yaml")).write(tmp_path / "hand.tlog")
    command = [sys.executable, "-m", "bee_gcs", "replay", str(tlog), "--mission"]
    with subprocess.Popen(
        [*command, str(tmp_path / "hand.yaml"), "--map", "0.0.0.0:0"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT), "BEE_GCS_MAP_TOKEN": TOKEN},
    ) as served:
        try:
            assert served.stdout is not None
            first = next(
                (m.group(1) for line in served.stdout if (m := re.match(r"map: (\S+)", line))), None
            )
            assert first is not None, "no map URL printed"
            # A browser on another machine: the printed URL, its redirect, the cookie it sets.
            opener = urllib.request.build_opener(urllib.request.HTTPCookieProcessor(CookieJar()))
            with opener.open(first, timeout=10) as page:
                assert page.status == 200
                assert "token" not in page.url
                assert b"leaflet.js" in page.read()
            with opener.open(page.url + "timeline.json", timeout=10) as timeline:
                assert timeline.status == 200
        finally:
            # The page was served: every URL was printed before the server took requests.
            served.send_signal(signal.SIGINT)
            rest, _ = served.communicate(timeout=30)
    urls = [first, *re.findall(r"^map: (\S+)", rest, re.M)]
    for url in urls:
        assert "127.0.0.1" not in url and "0.0.0.0" not in url, url
        assert re.fullmatch(rf"http://[^/]+:\d+/\?token={TOKEN}", url), url
