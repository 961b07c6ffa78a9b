"""The page in real Chromium, fed by the real server with frames built from real missions."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from bee_gcs import coverage
from bee_gcs.geo import cell_to_wgs84
from bee_gcs.map.frames import Json, frame, mission_doc
from bee_gcs.map.settings import MapSettings
from bee_gcs.mission import Mission
from bee_gcs.mission_file import load_mission
from bee_gcs.mqtt.payloads import SwarmSnapshot, VehicleSnapshot
from tests.map.browser import js, open_browser, screenshot, wait_until
from tests.map.serve import serving_in_thread

ROOT = Path(__file__).resolve().parents[2]
TOKEN = "a-page-test-token-0123456789"


class StillSource:
    """One mission and one frame, sent again and again: the page as it stands at one moment."""

    def __init__(self, mission: Mission, still: Json) -> None:
        self._mission = mission
        self._frame = still

    def mission(self) -> Json:
        return mission_doc(self._mission)

    def frame(self) -> Json:
        return self._frame

    def timeline(self) -> list[Json] | None:
        return None


def vehicles_at(
    mission: Mission, cells: list[tuple[float, float]], **fields: Any
) -> tuple[VehicleSnapshot, ...]:
    lat, lon = cell_to_wgs84(mission, np.array(cells, dtype=np.float64))
    return tuple(
        VehicleSnapshot(
            sysid=i + 1,
            x=x,
            y=y,
            lat_deg=float(a),
            lon_deg=float(b),
            heading_deg=45.0 * i,
            **fields,
        )
        for i, ((x, y), a, b) in enumerate(zip(cells, lat, lon, strict=True))
    )


def surveying(mission: Mission) -> Json:
    swarm = SwarmSnapshot(
        t_s=93.0,
        phase="survey",
        vehicles=vehicles_at(
            mission,
            [(10.0, 10.0), (20.0, 12.0), (30.0, 30.0)],
            rel_alt_m=15.0,
            battery_pct=80.0,
            mode="GUIDED",
            armed=True,
            link_pct=97.0,
            role="plan",
            age_s=0.2,
        ),
    )
    return frame(mission, swarm, coverage=coverage.for_mission(mission))


def test_the_token_leaves_every_url_and_the_page_keeps_to_its_policy() -> None:
    mission = load_mission(ROOT / "missions" / "small-sitl.yaml")
    settings = MapSettings(host="0.0.0.0", port=0, token=TOKEN)
    with (
        serving_in_thread(settings, StillSource(mission, surveying(mission))) as server,
        open_browser() as page,
    ):
        # The URL printed for other machines, as the operator pastes it.
        page.get(next(u for u in server.urls() if "127.0.0.1" not in u))
        wait_until(
            lambda: js(
                page, "return window.beeMap.role === 'operator' && window.beeMap.frames > 1"
            ),
            what="the live page, commanding",
        )
        assert TOKEN not in page.current_url
        assert page.current_url.endswith(f":{server.port}/")
        requested = js(page, "return performance.getEntriesByType('resource').map(e => e.name)")
        assert any("mission.json" in u for u in requested), requested
        assert not [u for u in requested if TOKEN in u]
        assert TOKEN not in js(page, "return document.cookie")  # HttpOnly: no script reads it
        # The heat layers are data: images, allowed by the policy and drawn.
        drawn = js(
            page,
            "return [...document.querySelectorAll('img.leaflet-image-layer')]"
            ".map(i => i.complete && i.naturalWidth > 0)",
        )
        assert drawn and all(drawn), drawn
        screenshot(page, "page-token-cookie")
    # open_browser fails the test on any console error: a CSP violation is one.
