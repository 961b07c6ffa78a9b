"""Heat maps and plots (matplotlib, headless) and placements GeoJSON."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib

matplotlib.use("Agg")  # headless: reports are written on CI machines and field laptops alike

import matplotlib.pyplot as plt

from bee_gcs.coverage import CoverageState
from bee_gcs.geo import Framed, cell_to_wgs84
from bee_gcs.metrics import covered_hotspots

if TYPE_CHECKING:
    from matplotlib.axes import Axes


def plot_heatmap(ax: Axes, coverage: CoverageState, *, title: str | None = None) -> None:
    """Draw per-cell visit counts with the hotspots over them (covered filled, missed hollow)."""
    size_x, size_y = coverage.grid_shape
    image = ax.imshow(
        coverage.visits,
        origin="lower",
        cmap="inferno",
        extent=(-0.5, size_x - 0.5, -0.5, size_y - 0.5),
        interpolation="nearest",
    )
    xy = coverage.hotspots_xy
    ax.scatter(
        xy[coverage.covered, 0],
        xy[coverage.covered, 1],
        s=30,
        c="#3ddc84",
        edgecolors="white",
        linewidths=0.6,
        label="covered",
    )
    ax.scatter(
        xy[~coverage.covered, 0],
        xy[~coverage.covered, 1],
        s=30,
        facecolors="none",
        edgecolors="#00bfff",
        linewidths=1.2,
        label="not covered",
    )
    ax.set_xlim(-0.5, size_x - 0.5)
    ax.set_ylim(-0.5, size_y - 0.5)
    ax.set_xlabel("x (cells, east)")
    ax.set_ylabel("y (cells, north)")
    if title:
        ax.set_title(title)
    ax.figure.colorbar(image, ax=ax, fraction=0.046, pad=0.04, label="vehicle entries per cell")


def write_heatmap(path: Path, coverage: CoverageState, *, title: str | None = None) -> None:
    """The coverage heat map as a PNG."""
    fig, ax = plt.subplots(figsize=(6.4, 5.6), dpi=110)
    try:
        plot_heatmap(ax, coverage, title=title)
        ax.legend(loc="upper right", fontsize=7, framealpha=0.8)
        fig.tight_layout()
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, metadata={"Software": None})
    finally:
        plt.close(fig)


def placements_geojson(
    coverage: CoverageState, frame: Framed, *, vehicle_ids: Sequence[int] | None = None
) -> dict[str, Any]:
    """One Point per covered hotspot, where the covering vehicle came closest to it."""
    features = []
    order = covered_hotspots(coverage)
    if order.size:
        lat, lon = cell_to_wgs84(frame, coverage.closest_xy[order])
        h_lat, h_lon = cell_to_wgs84(frame, coverage.hotspots_xy[order])
    for j, k in enumerate(order):
        vehicle = int(coverage.covered_by[k])
        features.append(
            {
                "type": "Feature",
                "geometry": {
                    "type": "Point",
                    "coordinates": [round(float(lon[j]), 8), round(float(lat[j]), 8)],
                },
                "properties": {
                    "hotspot": int(k),
                    "weight": float(coverage.weights[k]),
                    "vehicle": vehicle_ids[vehicle] if vehicle_ids is not None else vehicle,
                    "t_s": round(float(coverage.covered_t_s[k]), 3),
                    "step": int(coverage.covered_step[k]),
                    "hotspot_lat": round(float(h_lat[j]), 8),
                    "hotspot_lon": round(float(h_lon[j]), 8),
                    "hotspot_xy": [float(v) for v in coverage.hotspots_xy[k]],
                },
            }
        )
    return {"type": "FeatureCollection", "features": features}


def write_placements(
    path: Path,
    coverage: CoverageState,
    frame: Framed,
    *,
    vehicle_ids: Sequence[int] | None = None,
) -> None:
    """Placements GeoJSON (RFC 7946: lon, lat)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    doc = placements_geojson(coverage, frame, vehicle_ids=vehicle_ids)
    path.write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
