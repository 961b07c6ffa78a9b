"""Where the hotspots really are, for simulation: drawn from the estimates or read from a file.

A `Truth` is given to `simulate` (and `fly`/`replay` with `--truth`) to decide
what the camera finds; it is never given to a planner.

`draw_truth(mission, rng)`: for each listed estimate, in list order, one
uniform draw decides existence (real with probability `p_exists`) and two
standard normals the offset (N(0, sigma^2) per axis, sigma = `sigma_m` in
cells); an offset that leaves the search area is drawn again (up to 100
times, then the point is projected into the area). Every estimate consumes its
draws whether or not it exists, so one estimate's prior does not shift the
others'. With `search.unlisted_expected` U > 0, a Poisson(U) count of
unlisted hotspots (weight 1) follows, each uniform over the search area
(uniform over the grid, drawn again until inside). `simulate` draws from
`numpy.random.default_rng([seed, TRUTH_STREAM])`, a stream of its own: the
planner's stream (`default_rng(seed)`) is the same as without uncertainty.
With every sigma 0 and p_exists 1 the truth is the list.

`truth_geojson(truth, mission)` writes what `load_truth` reads (`bee-gcs truth`).

`load_truth(path, mission)`: a GeoJSON FeatureCollection of Points
([lon, lat]) with an optional `weight` (default 1) and an optional `estimate`
(index of the listed hotspot it is, or null for one nobody listed). Without
`estimate`, a point belongs to the nearest listed estimate within
3 max(sigma, cover radius) that no nearer point took, else it is unlisted.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from bee_gcs.area import Area
from bee_gcs.errors import MissionError, Problem
from bee_gcs.geo import cell_to_wgs84, wgs84_to_cell
from bee_gcs.mission import Mission

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

TRUTH_STREAM = 1
_REDRAWS = 100
_MATCH_SIGMAS = 3.0


@dataclass(frozen=True)
class Truth:
    """True hotspots in cells, their weights and the estimate each is (-1: unlisted)."""

    xy: FloatArray  # (t, 2)
    weight: FloatArray  # (t,)
    estimate: IntArray  # (t,)

    @property
    def count(self) -> int:
        return int(self.xy.shape[0])


def listed_truth(mission: Mission) -> Truth:
    """The list itself, taken as true."""
    k = len(mission.hotspots)
    return Truth(
        xy=np.array([[h.x, h.y] for h in mission.hotspots], dtype=np.float64).reshape(-1, 2),
        weight=np.array([h.weight for h in mission.hotspots], dtype=np.float64),
        estimate=np.arange(k, dtype=np.int64),
    )


def truth_rng(seed: int) -> np.random.Generator:
    """The stream `simulate` draws a run's truth from."""
    return np.random.default_rng([seed, TRUTH_STREAM])


def draw_truth(mission: Mission, rng: np.random.Generator) -> Truth:
    """A truth drawn from the estimates' priors (see the module docstring)."""
    area = Area.for_mission(mission)
    cell_m = mission.grid.cell_m
    xy, weight, estimate = [], [], []
    for j, h in enumerate(mission.hotspots):
        exists = bool(rng.random() < h.p_exists)
        sigma = h.sigma_m / cell_m
        point = np.array([[h.x, h.y]])
        if sigma > 0.0:
            for _ in range(_REDRAWS):
                candidate = point + sigma * rng.standard_normal((1, 2))
                if area.contains(candidate)[0]:
                    point = candidate
                    break
            else:
                point = area.project(candidate)
        if exists:
            xy.append(point[0])
            weight.append(h.weight)
            estimate.append(j)
    u = mission.search.unlisted_expected
    grid_max = np.array([mission.grid.size_x - 1, mission.grid.size_y - 1], dtype=np.float64)
    for _ in range(int(rng.poisson(u)) if u > 0.0 else 0):
        for _ in range(_REDRAWS):
            candidate = rng.uniform(0.0, 1.0, (1, 2)) * grid_max
            if area.contains(candidate)[0]:
                break
        else:
            candidate = area.project(candidate)
        xy.append(candidate[0])
        weight.append(1.0)
        estimate.append(-1)
    return Truth(
        xy=np.asarray(xy, dtype=np.float64).reshape(-1, 2),
        weight=np.asarray(weight, dtype=np.float64),
        estimate=np.asarray(estimate, dtype=np.int64),
    )


# Cells a truth file's own `x`, `y` may lie from its Point (float32-rounded WGS84 writers).
_CELLS_AGREE = 0.01


def truth_geojson(truth: Truth, mission: Mission) -> str:
    """The truth as a GeoJSON FeatureCollection of Points [lon, lat], each with its
    `weight`, `estimate` (the listed hotspot it is, null for an unlisted one) and its
    cells `x`, `y` exactly: a search decides on edges finer than a WGS84 round trip."""
    lat, lon = cell_to_wgs84(mission, truth.xy)
    features = [
        {
            "type": "Feature",
            "properties": {
                "weight": float(w),
                "estimate": None if e < 0 else int(e),
                "x": float(x),
                "y": float(y),
            },
            "geometry": {"type": "Point", "coordinates": [float(b), float(a)]},
        }
        for a, b, w, e, (x, y) in zip(
            np.atleast_1d(lat),
            np.atleast_1d(lon),
            truth.weight,
            truth.estimate,
            truth.xy.tolist(),
            strict=True,
        )
    ]
    return json.dumps({"type": "FeatureCollection", "features": features}, indent=1) + "\n"


def load_truth(path: Path, mission: Mission) -> Truth:
    """Read a truth file; every problem at once as `MissionError` (`FILE:LINE:COL: FIELD: ...`)."""
    name = str(path)
    try:
        text = path.read_text(encoding="utf-8")
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise MissionError(
            [Problem(name, exc.lineno, exc.colno, "", f"not JSON: {exc.msg}")]
        ) from exc
    except (OSError, UnicodeDecodeError) as exc:
        raise MissionError(
            [Problem(name, 0, 0, "", f"cannot read the truth file ({exc})")]
        ) from exc
    features = data.get("features") if isinstance(data, dict) else None
    if not isinstance(features, list):
        raise MissionError(
            [Problem(name, 1, 1, "features", "a GeoJSON FeatureCollection is needed")]
        )
    starts = [m.start() for m in re.finditer(r"\{\s*\"type\"\s*:\s*\"Feature\"", text)]
    area = Area.for_mission(mission)
    problems: list[Problem] = []
    xy, weight, given = [], [], []
    for i, feature in enumerate(features):
        offset = starts[i] if i < len(starts) else 0
        line = text.count("\n", 0, offset) + 1
        column = offset - (text.rfind("\n", 0, offset) + 1) + 1
        where = f"features[{i}]"
        parsed = _feature(feature, mission, where)
        if isinstance(parsed, str):
            problems.append(Problem(name, line, column, where, parsed))
            continue
        point, w, est = parsed
        if not area.contains(point.reshape(1, 2))[0]:
            problems.append(Problem(name, line, column, where, "lies outside the search area"))
            continue
        xy.append(point)
        weight.append(w)
        given.append(est)
    if problems:
        raise MissionError(problems)
    points = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    return Truth(points, np.asarray(weight, dtype=np.float64), _match(points, given, mission))


def _feature(
    feature: Any, mission: Mission, where: str
) -> tuple[FloatArray, float, int | None] | str:
    """(cells, weight, estimate or None when not given), or the problem with it."""
    if not isinstance(feature, dict) or not isinstance(feature.get("geometry"), dict):
        return "a Feature with a Point geometry is needed"
    geometry = feature["geometry"]
    coords = geometry.get("coordinates")
    if geometry.get("type") != "Point" or not _numbers(coords, 2):
        return f"geometry: a Point [lon, lat] is needed (got {json.dumps(geometry)[:60]})"
    props = feature.get("properties") or {}
    if not isinstance(props, dict):
        return "properties: must be an object"
    w = props.get("weight", 1.0)
    if not _numbers([w], 1) or not w > 0:
        return f"properties.weight: must be a number > 0 (got {w!r})"
    est = props.get("estimate", "absent")
    k = len(mission.hotspots)
    if est is None:
        est_index = -1
    elif est == "absent":
        est_index = None
    elif isinstance(est, int) and not isinstance(est, bool) and 0 <= est < k:
        est_index = est
    else:
        return (
            f"properties.estimate: an index 0..{k - 1} of the listed hotspots or null (got {est!r})"
        )
    lon, lat = float(coords[0]), float(coords[1])
    point = np.asarray(wgs84_to_cell(mission, lat, lon), dtype=np.float64).reshape(2)
    cells = [props.get("x"), props.get("y")]
    if cells != [None, None]:
        # Written by bee-gcs with the cells exact; they must be where the Point is.
        if not _numbers(cells, 2):
            return f"properties.x, y: cells as two numbers, or neither (got {cells!r})"
        off = float(np.hypot(*(np.asarray(cells, dtype=np.float64) - point)))
        if off > _CELLS_AGREE:
            return f"properties.x, y: {off:.3g} cells from the Point's [lon, lat] (got {cells!r})"
        point = np.asarray(cells, dtype=np.float64)
    return point, float(w), est_index


def _numbers(values: Any, count: int) -> bool:
    return (
        isinstance(values, list)
        and len(values) >= count
        and all(
            isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
            for v in values[:count]
        )
    )


def _match(points: FloatArray, given: list[int | None], mission: Mission) -> IntArray:
    """The estimate of each point: as given, else the nearest free one within reach."""
    out = np.array([-1 if g is None else g for g in given], dtype=np.int64)
    taken = {int(g) for g in given if g is not None and g >= 0}
    cell_m = mission.grid.cell_m
    reach = [
        _MATCH_SIGMAS * max(h.sigma_m / cell_m, mission.cover_radius) for h in mission.hotspots
    ]
    pairs = []
    for i, g in enumerate(given):
        if g is not None:
            continue
        for j, h in enumerate(mission.hotspots):
            d = math.hypot(points[i, 0] - h.x, points[i, 1] - h.y)
            if d <= reach[j]:
                pairs.append((d / reach[j], i, j))
    done: set[int] = set()
    for _, i, j in sorted(pairs):
        if i not in done and j not in taken:
            out[i] = j
            done.add(i)
            taken.add(j)
    return out
