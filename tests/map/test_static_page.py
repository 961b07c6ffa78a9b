"""The report's map: one HTML file that opens from disk and draws the final state."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from bee_gcs import coverage
from bee_gcs.geo import cell_to_wgs84
from bee_gcs.map.frames import frame, mission_doc
from bee_gcs.map.static_page import write_static_map
from bee_gcs.mission_file import load_mission
from bee_gcs.model import GlobalSetpoint
from bee_gcs.mqtt.payloads import SwarmSnapshot, VehicleSnapshot
from tests.map.browser import js, open_browser, screenshot, wait_until

ROOT = Path(__file__).resolve().parents[2]
ROLES = ("plan", "returning", "lost", "pilot", "autopilot failsafe: SMART_RTL")


def test_report_map_opens_from_disk_with_every_vehicle_and_no_commands(tmp_path: Path) -> None:
    mission = load_mission(ROOT / "missions" / "paper-20-hotspots.yaml")
    cov = coverage.for_mission(mission)
    vehicles: list[VehicleSnapshot] = []
    for i, role in enumerate(ROLES):
        lat, lon = cell_to_wgs84(mission, np.array([[20.0 + 15 * i, 30.0 + 5 * i]]))
        vehicles.append(
            VehicleSnapshot(
                sysid=i + 1,
                lat_deg=float(lat[0]),
                lon_deg=float(lon[0]),
                heading_deg=45.0 * i,
                rel_alt_m=30.0,
                battery_pct=80.0,
                mode="GUIDED",
                armed=True,
                role=role,
                age_s=0.2,
                setpoint=GlobalSetpoint(float(lat[0]) + 1e-4, float(lon[0]) + 1e-4, 30.0),
            )
        )
    page = tmp_path / "map.html"
    write_static_map(
        page,
        mission_doc(mission),
        frame(mission, SwarmSnapshot(123.4, "done", tuple(vehicles)), coverage=cov),
    )
    # Nothing is fetched from anywhere: a field laptop has no internet.
    text = page.read_text()
    assert "<script src=" not in text
    assert '<link rel="stylesheet"' not in text
    assert not re.search(r"url\((https?:)?//", text)
    with open_browser() as page_view:
        page_view.get(page.as_uri())
        wait_until(lambda: js(page_view, "return window.beeMap.frames"), what="the frame drawn")
        drawn = js(page_view, "return [...window.beeMap.vehicles.keys()]")
        assert drawn == ["1", "2", "3", "4", "5"]
        roles = js(
            page_view,
            "return [...document.querySelectorAll('#vehicles td.role')].map(td => td.textContent)",
        )
        assert tuple(roles) == ROLES
        assert js(page_view, "return document.getElementById('clock').textContent") == "t 2:03"
        assert (
            js(page_view, "return getComputedStyle(document.getElementById('commands')).display")
            == "none"
        )
        setpoints = js(
            page_view, "return [...window.beeMap.vehicles.values()].filter(e => e.setpoint).length"
        )
        assert setpoints == len(ROLES)
        screenshot(page_view, "report-static-map")
