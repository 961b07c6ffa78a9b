"""Sensors released: the drop records of a run and the metrics fields made of them.

`simulate`, `fly` and `replay` each collect a list of `Drop` and hand it to
`drop_fields`, so `runs[].sensors_placed`, `sorties`, `drops[]` and the time to
place all are counted one way in all three (docs/DESIGN.md). Written only for a
mission with `vehicles.payload` or `vehicles.battery`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from bee_gcs.geo import Framed, cell_to_wgs84

FloatArray = NDArray[np.float64]

_DECIMALS = 6


@dataclass(frozen=True)
class Drop:
    """One sensor released (a release the vehicle acknowledged, in `fly`)."""

    vehicle: int
    sortie: int  # the vehicle's sortie, from 1
    hotspot: int  # index in the mission's hotspots, or of the found hotspot when searching
    x: float  # cells: where the vehicle was at the release
    y: float
    t_s: float  # mission clock


def drop_fields(
    drops: Sequence[Drop],
    frame: Framed,
    *,
    hotspots_xy: FloatArray,
    to_place: int,
    survey_start_s: float | None,
    truth_xy: FloatArray | None = None,
) -> dict[str, Any]:
    """sensors_placed, sorties, drops[] and the time to place all on both clocks.

    `hotspots_xy`: the position of every `Drop.hotspot` (cells); `to_place`: how many
    hotspots the job has, so that "all" is known; `error_m` is the distance from
    the drop to its hotspot, or to the nearest of `truth_xy` when a truth is known.
    """
    placed = {d.hotspot for d in drops}
    out: list[dict[str, Any]] = []
    if drops:
        xy = np.array([[d.x, d.y] for d in drops], dtype=np.float64)
        lat, lon = cell_to_wgs84(frame, xy)
        if truth_xy is not None and len(truth_xy):
            gap = xy[:, None, :] - np.asarray(truth_xy, dtype=np.float64)[None, :, :]
            error = np.hypot(gap[..., 0], gap[..., 1]).min(axis=1)
        else:
            target = np.asarray(hotspots_xy, dtype=np.float64)[[d.hotspot for d in drops]]
            error = np.hypot(*(xy - target).T)
        for k, d in enumerate(drops):
            out.append(
                {
                    "vehicle": d.vehicle,
                    "sortie": d.sortie,
                    "hotspot": d.hotspot,
                    "lat": _round(float(lat[k])),
                    "lon": _round(float(lon[k])),
                    "error_m": _round(float(error[k]) * frame.grid.cell_m),
                    "time_s": _round(d.t_s),
                }
            )
    done = to_place > 0 and len(placed) >= to_place
    last = max((d.t_s for d in drops), default=0.0)
    return {
        "sensors_placed": len(drops),
        "sorties": len({(d.vehicle, d.sortie) for d in drops}),
        "drops": out,
        "survey_time_to_place_all_s": (
            _round(last - survey_start_s) if done and survey_start_s is not None else None
        ),
        "mission_time_to_place_all_s": _round(last) if done else None,
    }


def _round(value: float) -> float:
    return round(value, _DECIMALS)
