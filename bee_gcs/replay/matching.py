"""Does the log fit the mission it is replayed against? A wrong pairing is otherwise silent.

A log replayed with another field's mission gives "covered 0/6" and exit 0.
These checks say why, each located at the mission field that disagrees with
the log: `replay` logs them as warnings, and with `--strict` refuses the log
(a MissionMismatchError, exit 2). docs/REPLAY.md lists them.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

from bee_gcs.errors import Problem
from bee_gcs.geo import wgs84_to_cell
from bee_gcs.mission import Mission
from bee_gcs.replay.reading import LogReplay, VehicleRecord

# Above this height (m, relative to home) a sample is in the air: on the ground a vehicle
# may stand outside the grid (a launch point by the road) without anything being wrong.
AIRBORNE_M = 2.0
# A flown track may overshoot the grid's edge cells a little (position control): samples
# within this many cells of the grid are inside.
EDGE_CELLS = 1.0


def mismatches(state: LogReplay) -> list[Problem]:
    """Every way the log disagrees with `state.mission`, located at the mission's fields."""
    mission = state.mission
    vehicles = state.by_sysid()
    problems = []
    if len(vehicles) != mission.vehicles.count:
        problems.append(
            mission.problem(
                "vehicles.count",
                f"the mission has {mission.vehicles.count} vehicles, the log "
                f"{len(vehicles)} (sysids {_ids(v.sysid for v in vehicles)})",
            )
        )
    far = _far_homes(mission, vehicles)
    if far:
        problems.append(
            mission.problem(
                "origin",
                "the log's vehicles start far from the mission's grid: "
                + ", ".join(f"vehicle {sysid} {d_m / 1000:.1f} km" for sysid, d_m in far)
                + f" (origin {mission.origin.lat_deg:.6f}, {mission.origin.lon_deg:.6f})",
            )
        )
    outside = _outside_grid(mission, vehicles)
    if outside is not None:
        problems.append(mission.problem("grid", outside))
    highest_m = max((max(v.alt) for v in vehicles if v.alt), default=math.nan)
    if math.isfinite(highest_m) and AIRBORNE_M < highest_m < state.alt_min_m:
        problems.append(
            mission.problem(
                "survey_altitude_m",
                f"the vehicles flew, but none reached {state.alt_min_m:g} m (the survey "
                f"floor of the mission's {mission.survey_altitude_m:g} m; the highest "
                f"{highest_m:.1f} m): "
                "no sample counted for coverage",
            )
        )
    return problems


def _cells(mission: Mission, v: VehicleRecord) -> np.ndarray:
    lat = np.frombuffer(v.lat, dtype=np.float64)
    lon = np.frombuffer(v.lon, dtype=np.float64)
    return wgs84_to_cell(mission, lat, lon).reshape(-1, 2)


def _distance_outside_cells(mission: Mission, xy: np.ndarray) -> np.ndarray:
    """How far each point lies outside the grid's rectangle of cells (0 inside)."""
    top = np.array([mission.grid.size_x - 1, mission.grid.size_y - 1], dtype=np.float64)
    beyond = np.maximum(np.maximum(-xy, xy - top), 0.0)
    return np.asarray(np.hypot(beyond[:, 0], beyond[:, 1]))


def _far_homes(mission: Mission, vehicles: list[VehicleRecord]) -> list[tuple[int, float]]:
    """Vehicles whose first position lies farther from the grid than the grid is wide."""
    grid = mission.grid
    limit_cells = max(grid.size_x, grid.size_y)
    far = []
    for v in vehicles:
        if not v.lat:
            continue
        home = _cells(mission, v)[:1]
        d_cells = float(_distance_outside_cells(mission, home)[0])
        if d_cells > limit_cells:
            far.append((v.sysid, d_cells * grid.cell_m))
    return far


def _outside_grid(mission: Mission, vehicles: list[VehicleRecord]) -> str | None:
    """What share of the airborne samples lies outside the grid, if any does."""
    flown = [
        _cells(mission, v)[np.frombuffer(v.alt, dtype=np.float64) > AIRBORNE_M]
        for v in vehicles
        if v.lat
    ]
    xy = np.concatenate(flown) if flown else np.zeros((0, 2))
    if not len(xy):
        return None
    out = _distance_outside_cells(mission, xy) > EDGE_CELLS
    n_out = int(out.sum())
    if not n_out:
        return None
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    grid = mission.grid
    return (
        f"{n_out} of {len(xy)} airborne position samples ({100 * n_out / len(xy):.0f} %) lie "
        f"outside the mission's {grid.size_x} x {grid.size_y} cells; the tracks span "
        f"x {round(lo[0])}..{round(hi[0])}, y {round(lo[1])}..{round(hi[1])}"
    )


def _ids(sysids: Iterable[int]) -> str:
    return ", ".join(str(s) for s in sysids)
