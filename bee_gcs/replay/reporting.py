"""What a replay reports: the summary line, the metrics run and the report folder."""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bee_gcs import coverage as cov
from bee_gcs import found as fnd
from bee_gcs import metrics, report
from bee_gcs.drops import drop_fields
from bee_gcs.geo import wgs84_to_cell
from bee_gcs.map.frames import mission_doc
from bee_gcs.map.static_page import write_static_map
from bee_gcs.mission import Mission
from bee_gcs.replay.reading import LogReplay
from bee_gcs.replay.timeline import final_frame

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ReplaySummary:
    """The short human summary `bee-gcs replay` prints."""

    tlog: Path
    vehicles: tuple[int, ...]
    records: int
    bad_records: int
    covered: int
    n_hotspots: int
    survey_time_to_cover_all_s: float | None
    mission_time_to_cover_all_s: float | None
    duration_s: float
    mismatches: int = 0  # ways the log does not fit the mission (logged as warnings)
    truth: tuple[int, int, int] | None = None  # with --truth: found, placed, true hotspots
    # A searching log is counted as fly's closing line counts it, never estimates plus finds.
    search: metrics.SearchTally | None = None
    residual_p: float | None = None
    timeline: tuple[dict[str, Any], ...] | None = field(default=None, repr=False, compare=False)

    def __str__(self) -> str:
        ids = ", ".join(str(v) for v in self.vehicles) or "none"
        counted = metrics.counted_phrase(self)
        if self.search is None and self.truth is not None:
            counted += f"; truth: {self.truth[0]} found, {self.truth[1]} placed of {self.truth[2]}"
        return (
            f"{self.tlog.name}: {self.records} records ({self.bad_records} bad, skipped), "
            f"{self.duration_s:.1f} s; vehicles {ids}; {counted}"
            + (
                f"; does NOT fit the mission ({self.mismatches} problems, see the warnings)"
                if self.mismatches
                else ""
            )
        )


def tracks_for_report(state: LogReplay) -> list[report.Track]:
    """One track per vehicle, in sysid order."""
    out = []
    for v in state.by_sysid():
        lat = np.frombuffer(v.lat, dtype=np.float64) if len(v.lat) else np.zeros(0)
        lon = np.frombuffer(v.lon, dtype=np.float64) if len(v.lon) else np.zeros(0)
        xy = wgs84_to_cell(state.mission, lat, lon).reshape(-1, 2) if lat.size else None
        out.append(
            report.Track(
                vehicle_id=v.sysid,
                t_s=np.array(v.t_s, dtype=np.float64),
                xy=np.zeros((0, 2)) if xy is None else xy,
                lat_deg=lat.copy(),
                lon_deg=lon.copy(),
                rel_alt_m=np.array(v.alt, dtype=np.float64),
                surveying=np.array(v.surveying_at, dtype=np.bool_),
            )
        )
    return out


def run_metrics(state: LogReplay, source: dict[str, Any]) -> metrics.RunMetrics:
    """The metrics run, vehicles in sysid order (as fly orders them)."""
    ordered = state.by_sysid()
    perm = [v.index for v in ordered]
    tracks = metrics.TrackStats(
        last_xy=state.swarm.tracks.last_xy[perm],
        path_length_cells=state.swarm.tracks.path_length_cells[perm],
        min_separation_cells=state.swarm.tracks.min_separation_cells,
    )
    full = state.swarm.coverage
    c = cov.listed_only(full)  # the listed hotspots: detection rows are the truth's
    hotspots = [
        {
            "hotspot": k,
            "covered": bool(c.covered[k]),
            "t_s": round(float(c.covered_t_s[k]), 3) if c.covered[k] else None,
            "vehicle": state.order[int(c.covered_by[k])].sysid if c.covered[k] else None,
        }
        for k in range(c.n_hotspots)
    ]
    extra = {
        "source": source,
        "duration_s": round(state.t_s, 3),
        "vehicles": [
            {
                "sysid": v.sysid,
                "autopilot": v.autopilot.value,
                "flight_time_s": round(v.flight_time_s, 3),
                "first_armed_s": None if v.first_armed_s is None else round(v.first_armed_s, 3),
                "landed_state": v.landed.name.lower(),
                "armed": v.armed,
                "battery_pct": v.battery_pct,
                "position_samples": len(v.t_s),
                "mode_changes": [{"t_s": round(t, 3), "mode": m} for t, m in v.mode_changes],
                "failsafes": list(v.failsafes),
                "rejected_commands": list(v.rejected_commands),
                "statustexts": v.statustexts,
            }
            for v in ordered
        ],
        "hotspots": hotspots,
        "ignored_sysids": {str(k): n for k, n in sorted(state.ignored_sysids.items())},
    }
    found = state.swarm.found
    # Why the search ended: as fly logged it, else where these tracks met the stopping rule.
    stop = state.logged_stop_reason or state.swarm.stop_reason or "unknown"
    if found is not None:
        extra |= metrics.search_fields(found, full, stop)
        extra["true_hotspots"] = _true_hotspots(state, found)
    elif full.search is not None:
        extra |= metrics.stop_fields(full, stop)
    vehicles = state.mission.vehicles
    if vehicles.payload is not None or vehicles.battery is not None:
        extra |= _drop_fields(state, perm=[v.sysid for v in ordered])
    return metrics.run_metrics(
        c,
        tracks,
        seed=state.mission.seed,
        cell_m=state.mission.grid.cell_m,
        survey_start_s=state.swarm.first_survey_setpoint_s,
        extra=extra,
    )


def _drop_fields(state: LogReplay, *, perm: list[int]) -> dict[str, Any]:
    """The log's releases as fly counts them (drops.py): `vehicle` its index in sysid order."""
    rank = {sysid: k for k, sysid in enumerate(perm)}
    swarm = state.swarm
    drops = [dataclasses.replace(d, vehicle=rank[d.vehicle]) for d in swarm.drops]
    return drop_fields(
        drops,
        state.mission,
        hotspots_xy=swarm.coverage.hotspots_xy,
        to_place=cov.listed_only(swarm.coverage).n_hotspots,
        survey_start_s=swarm.first_survey_setpoint_s,
    )


def _true_hotspots(state: LogReplay, found: fnd.FoundState) -> list[dict[str, Any]]:
    """Per true hotspot: where, the estimate it is (None: unlisted), found and placed."""
    sysids = state.swarm.sysids

    def when(done: bool, t_s: float, by: int) -> tuple[float | None, int | None]:
        return (round(float(t_s), 3), sysids[int(by)]) if done else (None, None)

    out = []
    truth = found.truth
    for i in range(truth.count):
        found_t_s, found_by = when(found.found[i], found.found_t_s[i], found.found_by[i])
        placed_t_s, placed_by = when(found.placed[i], found.placed_t_s[i], found.placed_by[i])
        out.append(
            {
                "index": i,
                "x": round(float(truth.xy[i, 0]), 3),
                "y": round(float(truth.xy[i, 1]), 3),
                "weight": float(truth.weight[i]),
                "estimate": int(truth.estimate[i]) if truth.estimate[i] >= 0 else None,
                "found_t_s": found_t_s,
                "found_by": found_by,
                "placed_t_s": placed_t_s,
                "placed_by": placed_by,
            }
        )
    return out


def write_report(folder: Path, state: LogReplay, doc: dict[str, Any]) -> None:
    """Every report file, then index.html, which shows only those that were written."""
    folder.mkdir(parents=True, exist_ok=True)
    mission = state.mission
    c = state.swarm.coverage
    ids = [v.sysid for v in state.order]  # by coverage index
    tracks = tracks_for_report(state)
    title = f"{mission.name}: replay of {Path(doc['runs'][0]['source']['tlog']).name}"
    writers: list[tuple[str, str, Callable[[Path], None]]] = [
        ("metrics.json", "the metrics JSON", lambda p: _write_text(p, metrics.dumps(doc))),
        (
            "heatmap.png",
            "vehicle entries per cell, hotspots covered (filled) and missed (hollow)",
            lambda p: report.write_heatmap(p, c, title=mission.name),
        ),
        (
            "tracks.png",
            report.TRACKS_CAPTION,
            lambda p: report.write_tracks_plot(p, c, tracks, title=mission.name),
        ),
        (
            "coverage.png",
            "hotspots covered over mission time",
            lambda p: report.write_coverage_plot(
                p, c, end_s=state.t_s, vehicle_ids=ids, title=mission.name
            ),
        ),
        (
            "placements.geojson",
            "sensor placements (GeoJSON)",
            lambda p: report.write_placements(p, c, mission, vehicle_ids=ids),
        ),
        ("tracks.csv", "every position sample", lambda p: report.write_tracks_csv(p, tracks)),
        (
            "map.html",
            "the final map (opens from disk, no internet needed)",
            lambda p: write_static_map(p, mission_doc(mission), final_frame(state)),
        ),
    ]
    files = []
    for name, caption, write in writers:
        try:
            write(folder / name)
        except (OSError, ValueError) as exc:
            log.error("could not write %s: %s", folder / name, exc)
            continue
        files.append((name, caption))
    run = doc["runs"][0]
    source = run["source"]
    summary = {
        "mission": mission.name,
        "log": source["tlog"],
        "records": source["records"],
        "bad records skipped": source["bad_records"],
        "timestamps going backwards": source["timestamps_backwards"],
        "mission clock": f"{source['clock']} (speedup {source['speedup']:g})",
        "duration (s)": run["duration_s"],
        "covered": f"{run['covered']}/{run['n_hotspots']}",
        "survey time to cover all (s)": run["survey_time_to_cover_all_s"],
        "mission time to cover all (s)": run["mission_time_to_cover_all_s"],
        "path length (m)": [round(v, 1) for v in run["path_length_m"]],
        "minimum separation (m)": run["min_separation_m"],
    }
    tables: dict[str, tuple[tuple[str, ...], list[tuple[Any, ...]]]] = {
        "Vehicles": (
            (
                "sysid",
                "autopilot",
                "flight time (s)",
                "samples",
                "track from",
                "modes",
                "failsafes",
            ),
            [
                (
                    v["sysid"],
                    v["autopilot"],
                    v["flight_time_s"],
                    v["position_samples"],
                    source.get("track_sources", {}).get(str(v["sysid"]), ""),
                    " > ".join(m["mode"] for m in v["mode_changes"]),
                    "; ".join(v["failsafes"]),
                )
                for v in run["vehicles"]
            ],
        ),
        "Hotspots": (
            ("hotspot", "x", "y", "weight", "covered at (s)", "by vehicle"),
            [
                (h["hotspot"], *_xy_weight(mission, h["hotspot"]), h["t_s"], h["vehicle"])
                for h in run["hotspots"]
            ],
        ),
    }
    if "true_hotspots" in run:
        summary["found / placed (truth)"] = f"{run['found']} / {run['placed']} of {run['n_true']}"
        summary["time to place all (s)"] = run["time_to_place_all_s"]
        tables["True hotspots"] = (
            ("true", "x", "y", "estimate", "found at (s)", "by", "placed at (s)", "by"),
            [
                (
                    h["index"],
                    h["x"],
                    h["y"],
                    "unlisted" if h["estimate"] is None else h["estimate"],
                    h["found_t_s"],
                    h["found_by"],
                    h["placed_t_s"],
                    h["placed_by"],
                )
                for h in run["true_hotspots"]
            ],
        )
    report.write_index(
        folder / "index.html", title=title, summary=summary, tables=tables, files=files
    )


def _write_text(path: Path, text: str) -> None:
    path.write_text(text, encoding="utf-8")


def _xy_weight(mission: Mission, k: int) -> Iterable[float]:
    h = mission.hotspots[k]
    return (h.x, h.y, h.weight)
