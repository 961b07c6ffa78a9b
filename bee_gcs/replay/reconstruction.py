"""The swarm rebuilt from telemetry ticks: coverage and tracks accounted exactly as `fly` does.

Pure accounting through `coverage.advance` and `metrics.advance_tracks`: ticks
in (time, fresh positions, who is surveying); coverage, tracks and the
covered events out. docs/REPLAY.md states which samples count and why.

Given a truth (`replay --truth`), the same tracks also find and place the true
hotspots through `found.advance`, exactly as `simulate` does: a detection
becomes a row of the coverage (`coverage.with_detection`). A search's
accounting ends where fly's survey does: once its stopping rule holds
(`coverage.search_done`), whatever the truth.
"""

from __future__ import annotations

import math

import numpy as np

from bee_gcs import coverage as cov
from bee_gcs import found as fnd
from bee_gcs import metrics
from bee_gcs.drops import Drop
from bee_gcs.errors import present
from bee_gcs.geo import wgs84_to_cell
from bee_gcs.link.camera import SAME_M
from bee_gcs.mission import Mission
from bee_gcs.replay.releases import LoggedDrop
from bee_gcs.truth import Truth

# (vehicle index, lat, lon, horizontal accuracy m): a camera's report, taken at the next tick.
_Report = tuple[int, float, float, float]
_Tick = tuple[float, list[int], list[float], list[float], list[bool], list[_Report]]


class Reconstruction:
    """Coverage, tracks and positions of the vehicles heard so far (mutable, owned by a replay)."""

    def __init__(
        self, mission: Mission, *, batch_ticks: int = 256, truth: Truth | None = None
    ) -> None:
        self.mission = mission
        # Ticks wait in `_pending` until this many, so that their positions are converted
        # to cells in one vectorised call (1 when streaming: positions are live).
        self._batch_ticks = batch_ticks
        self._pending: list[_Tick] = []
        self.coverage = cov.for_mission(
            mission, n_vehicles=0, searching=True if truth is not None else None
        )
        # With a truth: what the tracks found and placed of it. The detector's draws (only
        # when p_detect < 1) come from the mission seed's detector stream, as in simulate.
        self.found = None if truth is None else fnd.initial(truth, 0)
        self._detector = fnd.detector_rng(mission.seed)
        self.found_events: list[tuple[float, int, int]] = []  # (t_s, true hotspot, sysid)
        self.tracks = metrics.initial_tracks(0)
        self.sysids: list[int] = []  # by coverage index (order of appearance)
        self.positions = np.zeros((0, 2))  # (n, 2) cells at the last tick, nan before any
        self.survey_start_s: float | None = None
        self.all_surveying_s: float | None = None  # the first tick with every vehicle up
        self.covered_events: list[tuple[float, int, int]] = []  # (t_s, hotspot, sysid)
        self.stop_reason = ""  # searching: the stopping rule's reason once the log met it
        # The vehicles' cameras, as fly hears them: who has one, reports since the last tick,
        # and the hotspots they reported (cells), a report near one already seen not counted.
        self._cameras: set[int] = set()
        self._reports: list[_Report] = []
        self.camera_hotspots: list[tuple[float, float]] = []
        self.drops: list[Drop] = []  # a job of sorties: the releases, `vehicle` its sysid

    def add_vehicle(self, sysid: int) -> int:
        """A new vehicle, not yet placed; its coverage index."""
        self.sysids.append(sysid)
        self.positions = np.vstack([self.positions, [[np.nan, np.nan]]])
        t = self.tracks
        self.tracks = metrics.TrackStats(
            last_xy=np.vstack([t.last_xy, [[np.nan, np.nan]]]),
            path_length_cells=np.append(t.path_length_cells, 0.0),
            min_separation_cells=t.min_separation_cells,
        )
        return len(self.sysids) - 1

    def tick(
        self,
        t_s: float,
        *,
        index: list[int],
        lat_deg: list[float],
        lon_deg: list[float],
        surveying: list[bool],
    ) -> None:
        """One telemetry tick: the vehicles `index` are at new positions; who is surveying."""
        self._pending.append((t_s, index, lat_deg, lon_deg, surveying, self._reports))
        self._reports = []
        if len(self._pending) >= self._batch_ticks:
            self.flush()

    def flush(self) -> None:
        """Account the pending ticks, their positions converted to cells in one call."""
        if not self._pending:
            return
        lat = [x for tick in self._pending for x in tick[2]]
        lon = [x for tick in self._pending for x in tick[3]]
        xy = wgs84_to_cell(self.mission, lat, lon).reshape(-1, 2) if lat else np.zeros((0, 2))
        row = 0
        n = len(self.sysids)
        for t_s, index, _, _, surveying, reports in self._pending:
            ends = self.positions.copy()
            ends[index] = xy[row : row + len(index)]
            row += len(index)
            active = np.zeros(n, dtype=np.bool_)
            active[: len(surveying)] = surveying  # vehicles heard after the tick: not yet
            self._account(t_s, ends, active, reports)
        self._pending.clear()

    def camera_heard(self, index: int) -> None:
        """Vehicle `index` has a camera: its finds are its reports, not the ground's model."""
        self._cameras.add(index)

    def camera_report(self, index: int, lat_deg: float, lon_deg: float, h_acc_m: float) -> None:
        """A camera's CAMERA_TRACKING_GEO_STATUS, taken at the next tick as fly takes it."""
        self._reports.append((index, lat_deg, lon_deg, h_acc_m))

    def _take_camera(self, t_s: float, reports: list[_Report]) -> None:
        """fly's `detections.take_camera`: each new report is a detection (and, with a truth,
        finds the nearest true hotspot within the footprint)."""
        cell_m = self.mission.grid.cell_m
        for index, lat, lon, h_acc_m in reports:
            x, y = (float(v) for v in np.asarray(wgs84_to_cell(self.mission, lat, lon)))
            tolerance = max(SAME_M, h_acc_m) / cell_m
            if any(math.dist((x, y), seen) <= tolerance for seen in self.camera_hotspots):
                continue
            self.camera_hotspots.append((x, y))
            self.coverage = cov.with_detection(self.coverage, x, y)
            search = self.coverage.search
            if self.found is not None and search is not None:
                self.found, k = fnd.with_find(
                    self.found,
                    np.array([x, y]),
                    within=search.detect_radius + tolerance,
                    vehicle=index,
                    t_s=t_s,
                    step=self._step(t_s),
                )
                if k >= 0 and self.found.found_t_s[k] == t_s:
                    self.found_events.append((t_s, k, self.sysids[index]))

    def _account(
        self, t_s: float, ends: np.ndarray, surveying: np.ndarray, reports: list[_Report]
    ) -> None:
        """One tick of fly's `_account`: each vehicle's segment since the last tick.

        Once every hotspot is covered (searching: once the stopping rule holds)
        nothing more is accounted: there fly's survey ends.
        """
        finite = np.all(np.isfinite(ends), axis=1)
        if self._done():
            self.positions = np.where(finite[:, None], ends, self.positions)
            return
        start_ok = np.all(np.isfinite(self.positions), axis=1)
        surveying = surveying & finite
        if surveying.any():
            if self.survey_start_s is None:
                self.survey_start_s = t_s
            if self.all_surveying_s is None and surveying.all():
                self.all_surveying_s = t_s
            self._take_camera(t_s, reports)
            active = surveying & start_ok
            if active.any():
                starts = np.where(start_ok[:, None], self.positions, ends)
                if self.found is not None:
                    self._find(starts, ends, t_s=t_s, active=active)
                before = self.coverage.covered  # detection rows included
                self.coverage = cov.advance(
                    self.coverage, starts, ends, t_s=t_s, step=self._step(t_s), active=active
                )
                for k in np.flatnonzero(self.coverage.covered & ~before):
                    sysid = self.sysids[int(self.coverage.covered_by[k])]
                    self.covered_events.append((t_s, int(k), sysid))
            self.tracks = metrics.advance_tracks(self.tracks, ends, active=surveying)
        self.positions = np.where(finite[:, None], ends, self.positions)

    def release(self, drop: LoggedDrop) -> None:
        """A release the log acknowledged: a sensor at the nearest listed hotspot without one."""
        self.flush()  # the ticks before it first, in order
        xy = wgs84_to_cell(self.mission, drop.lat_deg, drop.lon_deg).reshape(2)
        c = self.coverage
        open_rows = np.flatnonzero(~c.covered & c.listed)
        if not open_rows.size or drop.sysid not in self.sysids:
            return
        row = int(open_rows[np.argmin(np.hypot(*(c.hotspots_xy[open_rows] - xy).T))])
        vehicle = self.sysids.index(drop.sysid)
        step = self._step(drop.t_s)
        self.coverage = cov.with_release(c, row, vehicle=vehicle, xy=xy, t_s=drop.t_s, step=step)
        self.covered_events.append((drop.t_s, row, drop.sysid))
        self.drops.append(Drop(drop.sysid, drop.sortie, row, float(xy[0]), float(xy[1]), drop.t_s))

    def _done(self) -> bool:
        if self.coverage.search is not None:
            # Before the first survey sample nothing was searched, whatever the prior says.
            if self.survey_start_s is not None and not self.stop_reason:
                self.stop_reason = cov.search_done(self.coverage)
            return bool(self.stop_reason)
        return self.coverage.all_covered and self.coverage.n_hotspots > 0

    def _find(
        self, starts: np.ndarray, ends: np.ndarray, *, t_s: float, active: np.ndarray
    ) -> None:
        """The true hotspots this tick's segments find (each a detection row) and place."""
        search = present(self.coverage.search, "the coverage's search state")
        self.found, new = fnd.advance(
            present(self.found, "the found state"),
            starts,
            ends,
            rng=self._detector,
            detect_radius=search.detect_radius,
            p_detect=search.p_detect,
            cover_radius=self.coverage.cover_radius,
            t_s=t_s,
            step=self._step(t_s),
            active=active,
            detecting=np.array([i not in self._cameras for i in range(len(self.sysids))]),
        )
        for i in new.tolist():
            self.coverage = cov.with_detection(self.coverage, *self.found.truth.xy[i].tolist())
            sysid = self.sysids[int(self.found.found_by[i])]
            self.found_events.append((t_s, i, sysid))

    @property
    def first_survey_setpoint_s(self) -> float | None:
        """When fly sent its first survey setpoint, as the log shows it.

        fly starts the survey once every vehicle has climbed to survey altitude, so:
        the first tick with all of them there, else (one never got up) the first with any.
        """
        return self.all_surveying_s if self.all_surveying_s is not None else self.survey_start_s

    def _step(self, t_s: float) -> int:
        """Planning steps of the mission's nominal period since the survey began."""
        start = self.survey_start_s if self.survey_start_s is not None else t_s
        return 1 + int((t_s - start) // self.mission.step_period_s)
