"""A job of sorties on the operator's page (issue 20), in a real browser over a real
`bee-gcs fly --sitl`: every drop drawn where it was released, each vehicle's sortie and
sensors left in its row, and the crew's `reloaded` sent from the page."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from selenium.webdriver.common.by import By

from tests.map.browser import js, open_browser, screenshot, wait_until
from tests.map.test_fly_map import TOKEN, ack_of, flying_with_map

pytestmark = pytest.mark.slow

# One vehicle with two sensors and three hotspots: two sorties, the second after the crew's
# word. The stub's own reload takes swap_s; past it the vehicle waits for `reloaded`.
SORTIES_MISSION = """\
name: sorties-map
grid: {size: [40, 40], cell_m: 10.0}
start: [20, 0]
hotspots:
  - {x: 8, y: 12}
  - {x: 30, y: 10}
  - {x: 20, y: 25}
vehicles:
  count: 1
  payload: {sensors: 2, release: gripper, drop_altitude_m: 8, dwell_s: 2, drop_tolerance_m: 3}
  battery: {endurance_s: 900, reserve: 0.25, swap_s: 5, confirm_swap: true}
safety: {reserve_battery_pct: 5}
"""
ROW = '#vehicles tr[data-key="1"]'
RELOADED = ROW + ' button[data-command="reloaded"]'


def row_note(page: Any) -> str | None:
    """What the row says of the vehicle's sortie, under its role."""
    note: str | None = js(page, f"const n = document.querySelector('{ROW} td.role .sortie');"
                                "return n ? n.textContent : null;")  # fmt: skip
    return note


def drawn_drops(page: Any) -> list[list[float]]:
    script = (
        "return window.beeMap.layers.drops.getLayers()"
        ".map(l => [l.getLatLng().lat, l.getLatLng().lng])"
    )
    drops: list[list[float]] = js(page, script)
    return drops


@pytest.mark.timeout(480)
def test_the_page_draws_each_drop_and_sends_the_crews_reloaded(tmp_path: Path) -> None:
    mission = tmp_path / "sorties-map.yaml"
    mission.write_text(SORTIES_MISSION)
    out = tmp_path / "out"
    with (
        flying_with_map(out, speedup=5.0, mission=mission) as (url, process),
        open_browser() as page,
    ):
        page.get(url + f"?token={TOKEN}")
        wait_until(
            lambda: js(page, "return window.beeMap.role === 'operator'"), what="the operator page"
        )
        assert wait_until(lambda: row_note(page), timeout_s=60, what="the row's sortie") == (
            "sortie 1, 2 left"
        )
        assert drawn_drops(page) == [] and not page.find_elements(By.CSS_SELECTOR, RELOADED)
        # Its sensors released, home, down and swapped: the button is offered, and only now.
        button = wait_until(
            lambda: page.find_elements(By.CSS_SELECTOR, RELOADED),
            timeout_s=240,
            what="the Reloaded button on the waiting vehicle",
        )[0]
        # The planner may send it home with a sensor to spare: the row counts what is left.
        placed = len(drawn_drops(page))
        assert placed >= 1 and row_note(page) == f"sortie 1, {2 - placed} left"
        view = js(page, "return window.beeMap.vehicles.get('1').view")
        assert view["awaiting_reload"] and not view["armed"], view
        screenshot(page, "fly-sorties-awaiting-reload")
        button.click()
        ack = ack_of(page, "reloaded")
        assert ack["reason"] == "", ack  # the MQTT command's own path and answer
        wait_until(
            lambda: not page.find_elements(By.CSS_SELECTOR, RELOADED),
            what="the button gone once reloaded",
        )
        # It flies again: armed, climbing, on its second sortie with a full load.
        wait_until(
            lambda: js(
                page,
                "const v = window.beeMap.vehicles.get('1').view;"
                "return v.armed && v.rel_alt_m > 5 && v.sortie === 2;",
            ),
            timeout_s=120,
            what="the vehicle airborne on its second sortie",
        )
        wait_until(lambda: process.poll() is not None, timeout_s=240, what="the flight to end")
        screenshot(page, "fly-sorties-done")
        drawn = drawn_drops(page)
    assert process.returncode == 0
    (run,) = json.loads((out / "flight" / "metrics.json").read_text())["runs"]
    assert run["sensors_placed"] == 3 and {d["sortie"] for d in run["drops"]} == {1, 2}
    # Each marker is at a drop point of the metrics (the position at the accepted ACK).
    released = sorted((round(d["lat"], 6), round(d["lon"], 6)) for d in run["drops"])
    assert sorted((round(lat, 6), round(lon, 6)) for lat, lon in drawn) == released
