"""The page in real Chromium, fed by the real server with frames built from real missions."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from bee_gcs import coverage, display, found, metrics
from bee_gcs.geo import cell_to_wgs84
from bee_gcs.map.frames import Json, frame, mission_doc
from bee_gcs.map.settings import MapSettings
from bee_gcs.mission import Mission
from bee_gcs.mission_file import load_mission
from bee_gcs.mqtt.payloads import SwarmSnapshot, VehicleSnapshot
from bee_gcs.truth import listed_truth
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


def searching(mission: Mission, *, with_truth: bool) -> tuple[Json, str]:
    """Two detections at estimates 0 and 1, a sensor placed at the first; the page's frame
    and the closing line's words for the same state."""
    cov = coverage.for_mission(mission)
    first, second = mission.hotspots[0], mission.hotspots[1]
    cov = coverage.with_detection(cov, first.x, first.y)
    cov = coverage.with_detection(cov, second.x, second.y)
    # A vehicle passes over the first detection: a sensor is placed there, not at the second.
    starts = np.array([[first.x - 2.0, first.y]] + [[0.0, 0.0]] * 4)
    ends = np.array([[first.x + 2.0, first.y]] + [[0.0, 0.0]] * 4)
    cov = coverage.advance(cov, starts, ends, t_s=80.0, step=1, active=np.arange(5) == 0)
    swarm = SwarmSnapshot(
        t_s=120.0,
        phase="survey",
        vehicles=vehicles_at(
            mission,
            [(first.x + 2.0, first.y), (30.0, 40.0), (50.0, 50.0), (60.0, 20.0), (70.0, 70.0)],
            mode="GUIDED",
            armed=True,
            role="plan",
        ),
    )
    if not with_truth:
        # Cameras or MQTT detections, no truth: what a field flight knows.
        return frame(mission, swarm, coverage=cov), metrics.search_tally(cov).phrase()
    truth = found.initial(listed_truth(mission), 5)
    for k, h in enumerate((first, second)):
        truth, _ = found.with_find(
            truth, np.array([h.x, h.y]), within=1.0, vehicle=0, t_s=70.0, step=k
        )
    truth = replace(truth, placed=truth.found & (np.arange(20) == 0))
    still = frame(mission, swarm, coverage=cov, found=truth)
    return still, metrics.search_tally(cov, truth).phrase()


def open_page(server: Any, page: Any) -> None:
    page.get(server.url())
    wait_until(lambda: js(page, "return window.beeMap.frames > 1"), what="the frames")


def test_every_vehicle_carries_its_sysid_on_the_map_without_a_hover() -> None:
    mission = load_mission(ROOT / "missions" / "small-sitl.yaml")
    with (
        serving_in_thread(MapSettings(port=0), StillSource(mission, surveying(mission))) as server,
        open_browser() as page,
    ):
        open_page(server, page)
        labels = js(
            page,
            """
            const m = window.beeMap.map;
            return [...window.beeMap.vehicles.values()].map(e => {
              const label = [...document.querySelectorAll('.vehicle-id')]
                .find(l => l.textContent === e.view.key);
              if (!label) return {key: e.view.key, label: null};
              const box = label.getBoundingClientRect();
              const map = m.getContainer().getBoundingClientRect();
              const at = m.latLngToContainerPoint([e.view.lat, e.view.lon]);
              const centre = [box.left + box.width / 2 - map.left,
                              box.top + box.height / 2 - map.top];
              return {key: e.view.key, label: label.textContent, shown: box.width > 0 &&
                      getComputedStyle(label).visibility === 'visible',
                      away_px: Math.hypot(centre[0] - at.x, centre[1] - at.y)};
            });
            """,
        )
        screenshot(page, "page-vehicle-ids")
    assert [v["label"] for v in labels] == ["1", "2", "3"], labels
    assert all(v["shown"] and v["away_px"] < 30 for v in labels), labels


def legend_symbols(page: Any) -> list[str]:
    symbols: list[str] = js(
        page, "return [...document.querySelectorAll('#legend .entry')].map(e => e.dataset.symbol)"
    )
    return symbols


def test_the_legend_explains_the_marks_and_layers_not_only_the_role_colours() -> None:
    search = load_mission(ROOT / "missions" / "search-uncertain.yaml")
    exact = load_mission(ROOT / "missions" / "small-sitl.yaml")
    everywhere = {"vehicle", "id", "trail", "setpoint", "launch", "open", "placed", "coverage"}
    with open_browser() as page:
        still, _ = searching(search, with_truth=False)
        with serving_in_thread(MapSettings(port=0), StillSource(search, still)) as server:
            open_page(server, page)
            shown = legend_symbols(page)
            texts = js(page, "return document.getElementById('legend').textContent")
            screenshot(page, "page-legend-search")
        assert everywhere | {"estimate", "detection", "posterior"} <= set(shown), shown
        assert shown.count("role") == 10
        assert "hotspot, sensor placed" in texts and "posterior" in texts
        with serving_in_thread(MapSettings(port=0), StillSource(exact, surveying(exact))) as server:
            open_page(server, page)
            shown = legend_symbols(page)
        # An exact mission has no estimates' circles, detections or posterior to explain.
        assert everywhere <= set(shown) and not {"estimate", "detection", "posterior"} & set(shown)


@pytest.mark.parametrize(
    ("with_truth", "expected"),
    [
        (True, "placed 1/20 true hotspots (2 found)"),
        (False, "2 hotspots detected, 1 with a sensor"),
    ],
)
def test_the_top_bar_counts_a_search_as_the_closing_line_does(
    with_truth: bool, expected: str
) -> None:
    mission = load_mission(ROOT / "missions" / "search-uncertain.yaml")
    still, closing = searching(mission, with_truth=with_truth)
    with (
        serving_in_thread(MapSettings(port=0), StillSource(mission, still)) as server,
        open_browser() as page,
    ):
        open_page(server, page)
        bar = js(page, "return document.getElementById('coverage').textContent")
        residual = js(page, "return document.getElementById('residual').textContent")
        screenshot(page, f"page-top-bar-truth-{with_truth}")
    # Beside the count, how likely a hotspot still hides (the stopping rule's measure): 18
    # estimates real and unfound, so surely one.
    assert still["coverage"]["residual_p"] == 1.0 and residual == "residual 100 %", residual
    # 20 estimates and 2 detections are 22 rows: never a count of them.
    assert bar == closing, (bar, closing)
    assert bar.startswith(expected) and "22" not in bar
    assert bar.endswith("estimates: 2/20 resolved, 18 remain")


def test_the_side_table_names_its_columns_as_the_terminal_does() -> None:
    mission = load_mission(ROOT / "missions" / "small-sitl.yaml")
    header = display.Header("survey", 0.0, 0.0, "hotspots covered", "covered 0/6 hotspots")
    terminal = [c.header for c in display.table(header, []).renderables[0].columns]
    with (
        serving_in_thread(MapSettings(port=0), StillSource(mission, surveying(mission))) as server,
        open_browser() as page,
    ):
        open_page(server, page)
        headers = js(
            page, "return [...document.querySelectorAll('#vehicles th')].map(t => t.textContent)"
        )
        row = js(page, "return [...document.querySelectorAll('#vehicles tbody tr')][0].innerText")
    named = [h for h in headers if h]
    assert set(named) <= set(terminal), (named, terminal)
    assert {"link %", "age s"} <= set(named)
    cells = dict(zip(named, row.split("\t"), strict=False))
    assert cells["link %"] == "97"  # link quality, as the terminal's link %
    assert cells["age s"] == "0.2"  # seconds since heard, as the terminal's age s


def preflight(mission: Mission) -> Json:
    """Every vehicle on the ground, disarmed; one with the longest mode and role a flight gives."""
    vehicles = vehicles_at(
        mission,
        [(5.0, 5.0), (6.0, 5.0), (7.0, 5.0), (8.0, 5.0), (9.0, 5.0)],
        rel_alt_m=0.0,
        battery_pct=100.0,
        mode="STABILIZE",
        armed=False,
        link_pct=100.0,
        role="plan",
        age_s=0.1,
    )
    vehicles = (
        *vehicles[:4],
        replace(vehicles[4], mode="GUIDED_NOGPS", role="autopilot failsafe: GUIDED_NOGPS"),
    )
    swarm = SwarmSnapshot(t_s=4.0, phase="preflight", vehicles=vehicles)
    return frame(mission, swarm, coverage=coverage.for_mission(mission))


@pytest.mark.parametrize(("width", "height"), [(1400, 900), (1024, 768)])
def test_preflight_leaves_every_vehicle_button_in_view(width: int, height: int) -> None:
    mission = load_mission(ROOT / "missions" / "search-uncertain.yaml")
    with (
        serving_in_thread(MapSettings(port=0), StillSource(mission, preflight(mission))) as server,
        open_browser(width=width, height=height) as page,
    ):
        open_page(server, page)
        screenshot(page, f"page-preflight-{width}")
        side = js(
            page,
            "const s = document.getElementById('side');"
            "return {scroll: s.scrollWidth, client: s.clientWidth};",
        )
        buttons = js(
            page,
            """
            const side = document.getElementById('side').getBoundingClientRect();
            return [...document.querySelectorAll('#vehicles tbody button')].map(b => {
              b.scrollIntoView({block: 'center'});  // rows below the fold: scrolling down is fine
              const r = b.getBoundingClientRect();
              const top = document.elementFromPoint(r.left + r.width / 2, r.top + r.height / 2);
              return {text: b.textContent, inside: r.left >= side.left && r.right <= side.right,
                      on_top: top === b};
            });
            """,
        )
        modes = js(
            page, "return [...document.querySelectorAll('#vehicles td.mode')].map(t => t.innerText)"
        )
    assert side["scroll"] <= side["client"], side  # no horizontal scrollbar
    assert len(buttons) == 15
    assert all(b["inside"] and b["on_top"] for b in buttons), buttons
    assert modes[0] == "STABILIZE\ndisarmed"
