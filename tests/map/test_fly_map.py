"""`bee-gcs fly --sitl --map`: the operator's page during a real flight, in a real browser."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import urllib.error
import urllib.request
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest
from pymavlink import mavutil
from selenium.webdriver.common.action_chains import ActionChains
from selenium.webdriver.common.by import By

from tests.map.browser import js, open_browser, screenshot, wait_until

ROOT = Path(__file__).resolve().parents[2]
MISSION = ROOT / "missions" / "small-sitl.yaml"
TOKEN = "field-day-token-0123456789"

pytestmark = pytest.mark.slow


@contextmanager
def flying_with_map(
    out_dir: Path, *, speedup: float, mission: Path = MISSION
) -> Iterator[tuple[str, subprocess.Popen[str]]]:
    """A real `bee-gcs fly --sitl` bound beyond loopback; yields the map's URL (no token)."""
    out_dir.mkdir(parents=True)
    log_path = out_dir.parent / "fly.stderr"
    with (
        open(log_path, "w+") as stderr,
        subprocess.Popen(
            [
                sys.executable,
                "-m",
                "bee_gcs",
                "fly",
                str(mission),
                "--sitl",
                "--speedup",
                str(speedup),
                "--map",
                "0.0.0.0:0",
                "--quiet",
                "--out",
                str(out_dir / "flight"),
            ],
            cwd=ROOT,
            stdout=subprocess.DEVNULL,
            stderr=stderr,
            text=True,
            env={**os.environ, "PYTHONPATH": str(ROOT), "BEE_GCS_MAP_TOKEN": TOKEN},
        ) as process,
    ):
        try:

            def served() -> str | None:
                found = re.search(r"map at (http://\S+)", log_path.read_text())
                assert process.poll() is None, log_path.read_text()
                return found.group(1) if found else None

            url = wait_until(served, timeout_s=60, what="the map to be served")
            yield url, process
        finally:
            if process.poll() is None:
                process.terminate()
            process.wait(timeout=120)


def logged_positions(tlog: Path) -> dict[int, set[tuple[int, int]]]:
    """Every GLOBAL_POSITION_INT (lat, lon in 1e-7 degrees) per sysid, read by mavutil."""
    seen: dict[int, set[tuple[int, int]]] = {}
    log = mavutil.mavlink_connection(str(tlog), dialect="ardupilotmega")
    try:
        while (m := log.recv_match(type="GLOBAL_POSITION_INT")) is not None:
            seen.setdefault(m.get_srcSystem(), set()).add((m.lat, m.lon))
    finally:
        log.close()
    return seen


def ack_of(page: Any, command: str) -> dict[str, Any]:
    """The page's answer to `command` once it has one: it must be accepted."""
    script = f"return window.beeMap.acks.find(a => a.command === '{command}')"
    ack: dict[str, Any] = wait_until(lambda: js(page, script), what=f"the {command} ack")
    assert ack["accepted"], ack
    return ack


def refused(url: str) -> int:
    try:
        with urllib.request.urlopen(url, timeout=10) as response:
            return int(response.status)
    except urllib.error.HTTPError as error:
        return int(error.code)


@pytest.mark.timeout(480)  # its own deadlines pass the suite's 120 s default
def test_operator_map_follows_the_flight_and_commands_it(tmp_path: Path) -> None:
    with flying_with_map(tmp_path / "out", speedup=4.0) as (url, process):
        # Bound to every interface: without the token, nothing at all.
        for path in ("", "static/app.js", "mission.json", "ws"):
            assert refused(url + path) == 401
        samples: list[dict[str, Any]] = []
        with open_browser() as page:
            page.get(url + f"?token={TOKEN}")
            wait_until(
                lambda: js(
                    page,
                    "return window.beeMap.role === 'operator' && window.beeMap.vehicles.size === 3",
                ),
                timeout_s=60,
                what="three vehicles on the page",
            )
            wait_until(
                lambda: js(page, "return window.beeMap.lastFrame.phase === 'survey'"),
                timeout_s=90,
                what="the survey",
            )
            # Hold the swarm at once (a pause is taken only during the survey, which at 4x on a
            # loaded machine may be over in a few wall seconds), then add a hotspot by clicking
            # on the map and send one vehicle home.
            page.find_element(By.ID, "cmd-pause").click()
            ack_of(page, "pause")
            screenshot(page, "fly-survey")

            def vehicle_points() -> list[dict[str, Any]]:
                points: list[dict[str, Any]] = js(
                    page, "return [...window.beeMap.vehicles.values()].map(e => e.view)"
                )
                samples.extend(points)
                return points

            total = js(page, "return window.beeMap.lastFrame.coverage.total")
            target = js(
                page,
                """
                // Cell (12, 28) of the 40 x 40 grid: no hotspot or vehicle there to take the click.
                const m = window.beeMap.map, c = window.beeMap.mission.corners;
                const lat = c[0][0] + 0.7 * (c[2][0] - c[0][0]);
                const lon = c[0][1] + 0.3 * (c[2][1] - c[0][1]);
                const p = m.latLngToContainerPoint([lat, lon]);
                const box = document.getElementById('map').getBoundingClientRect();
                return [p.x - box.width / 2, p.y - box.height / 2];
            """,
            )
            page.find_element(By.ID, "cmd-add-hotspot").click()
            ActionChains(page).move_to_element_with_offset(
                page.find_element(By.ID, "map"), int(target[0]), int(target[1])
            ).click().perform()
            ack_of(page, "add_hotspot")
            wait_until(
                lambda: js(page, "return window.beeMap.lastFrame.coverage.total") == total + 1,
                what="the new hotspot in the frames",
            )
            page.find_element(
                By.CSS_SELECTOR, '#vehicles tr[data-key="2"] button[data-command="rtl"]'
            ).click()
            ack_of(page, "rtl")
            start = {v["key"]: (v["lat"], v["lon"]) for v in vehicle_points()}
            page.find_element(By.ID, "cmd-resume").click()
            ack_of(page, "resume")
            # The resumed ones fly on. Vehicle 2 may be sent home from its own launch point
            # (the pause came as the survey began): its RTL climbs and lands in place.
            wait_until(
                lambda: all(
                    (v["lat"], v["lon"]) != start[v["key"]]
                    for v in vehicle_points()
                    if v["key"] != "2"
                ),
                what="every vehicle still in the plan to move",
            )
            screenshot(page, "fly-commanded")
            wait_until(
                lambda: (
                    js(page, "return window.beeMap.vehicles.get('2').view.role") in ("home", "down")
                ),
                timeout_s=90,
                what="vehicle 2 to come home",
            )
            acks = js(
                page, "return [...document.querySelectorAll('#acks li')].map(li => li.textContent)"
            )
            assert any(a.startswith("rtl: accepted") for a in acks), acks
            wait_until(
                lambda: vehicle_points() and process.poll() is not None,
                timeout_s=180,
                what="the flight to end",
            )
            screenshot(page, "fly-done")
            vehicle_points()
        assert process.returncode == 0
    metrics = json.loads((tmp_path / "out" / "flight" / "metrics.json").read_text())
    run = metrics["runs"][0]
    assert run["covered"] == run["n_hotspots"] == total + 1
    # What the page drew is what the vehicles reported: every position is a logged one.
    logged = logged_positions(tmp_path / "out" / "flight" / "flight.tlog")
    drawn = {(int(v["key"]), round(v["lat"] * 1e7), round(v["lon"] * 1e7)) for v in samples}
    assert len(drawn) > 10
    for sysid, lat, lon in drawn:
        assert (lat, lon) in logged[sysid], (sysid, lat, lon)
