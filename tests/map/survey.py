"""A synthetic survey for the map: 250 vehicles anywhere on a widened paper grid, all moving
and covering cells every frame. Uses only what every version of the map has: the bench
(tools/bench_map.py) loads it by path to serve older checkouts' code the same frames."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from bee_gcs import coverage
from bee_gcs.geo import cell_to_wgs84
from bee_gcs.map.frames import Json, frame, mission_doc
from bee_gcs.mission import Grid
from bee_gcs.mission_file import load_mission
from bee_gcs.model import GlobalSetpoint
from bee_gcs.mqtt.payloads import SwarmSnapshot, VehicleSnapshot

ROOT = Path(__file__).resolve().parents[2]


class SurveySource:
    """The paper mission widened to 170 cells, `n` vehicles moving and covering cells: the
    heat layer changes in every frame."""

    def __init__(self, n: int = 250, *, root: Path = ROOT) -> None:
        paper = load_mission(root / "missions" / "paper-20-hotspots.yaml")
        self.m = replace(paper, grid=Grid(170, paper.grid.size_y, paper.grid.cell_m))
        self.cov = coverage.for_mission(self.m)
        rng = np.random.default_rng(7)
        self.xy = rng.uniform((0.0, 0.0), (self.m.grid.size_x, self.m.grid.size_y), (n, 2))
        self.n = n
        self.step = 0

    def mission(self) -> Json:
        return mission_doc(self.m)

    def frame(self) -> Json:
        self.step += 1
        top = np.array([self.m.grid.size_x, self.m.grid.size_y]) - 1.0
        moved = np.clip(self.xy + np.array([0.3, 0.2]), 0.0, top)
        self.cov = coverage.advance(self.cov, self.xy, moved, t_s=self.step / 2, step=self.step)
        self.xy = moved
        lat, lon = cell_to_wgs84(self.m, self.xy)
        ahead_lat, ahead_lon = cell_to_wgs84(self.m, self.xy + np.array([3.0, 2.0]))
        vehicles = tuple(
            VehicleSnapshot(
                sysid=i + 1,
                lat_deg=round(float(lat[i]), 7),
                lon_deg=round(float(lon[i]), 7),
                rel_alt_m=15.2,
                battery_pct=87.4,
                mode="GUIDED",
                armed=True,
                link_pct=99.6,
                role="plan",
                heading_deg=123.4,
                age_s=0.23,
                setpoint=GlobalSetpoint(float(ahead_lat[i]), float(ahead_lon[i]), 15.0),
            )
            for i in range(self.n)
        )
        swarm = SwarmSnapshot(t_s=self.step / 2, phase="survey", vehicles=vehicles)
        return frame(self.m, swarm, coverage=self.cov)

    def timeline(self) -> list[Json] | None:
        return None
