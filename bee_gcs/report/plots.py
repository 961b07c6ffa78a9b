"""Heat maps and plots: matplotlib, headless (Agg), PNG or any format of IMAGE_SUFFIXES."""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib
import numpy as np

matplotlib.use("Agg")  # headless: reports are written on CI machines and field laptops alike

import matplotlib.pyplot as plt
from matplotlib.patches import Circle
from matplotlib.ticker import MaxNLocator
from numpy.typing import NDArray

from bee_gcs.coverage import BoolArray, CoverageState, FloatArray
from bee_gcs.metrics import covered_hotspots, search_tally
from bee_gcs.report.files import Track
from bee_gcs.search_state import SearchState

if TYPE_CHECKING:
    from matplotlib.axes import Axes

# File extensions the PNG writers accept (matplotlib's Agg formats that need no LaTeX).
IMAGE_SUFFIXES = frozenset(
    {".png", ".svg", ".svgz", ".pdf", ".jpg", ".jpeg", ".tif", ".tiff", ".webp", ".eps", ".ps"}
)
# What the tracks plot's line styles mean; the HTML reports use the same words.
TRACKS_CAPTION = (
    "tracks over the hotspots (solid: surveying, the part counted for coverage; "
    "dotted: take-off, return and any leg out of the plan, at whatever altitude)"
)


@contextmanager
def _figure(path: Path, *, size_in: tuple[float, float]) -> Iterator[Axes]:
    """One figure's axes; the PNG is written when the block ends without an error."""
    fig, ax = plt.subplots(figsize=size_in, dpi=110)
    try:
        yield ax
        fig.tight_layout()
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, metadata={"Software": None})
    finally:
        plt.close(fig)


def _grid_axes(ax: Axes, coverage: CoverageState, *, title: str | None) -> None:
    """Axes spanning the mission grid, in cells, east and north."""
    size_x, size_y = coverage.grid_shape
    ax.set_xlim(-0.5, size_x - 0.5)
    ax.set_ylim(-0.5, size_y - 0.5)
    ax.set_xlabel("x (cells, east)")
    ax.set_ylabel("y (cells, north)")
    if title:
        ax.set_title(title)


def plot_heatmap(
    ax: Axes,
    coverage: CoverageState,
    *,
    title: str | None = None,
    covered_runs: NDArray[np.int64] | None = None,
    n_runs: int = 1,
) -> None:
    """Draw per-cell visit counts with the hotspots over them (covered filled, missed hollow).

    Over several runs `covered_runs` counts, per hotspot, the runs that covered it:
    the legend then says covered in every run, in some, or in none.
    """
    size_x, size_y = coverage.grid_shape
    image = ax.imshow(
        coverage.visits,
        origin="lower",
        cmap="inferno",
        extent=(-0.5, size_x - 0.5, -0.5, size_y - 0.5),
        interpolation="nearest",
    )
    for xy, mask, style, label in _hotspot_classes(coverage, covered_runs, n_runs):
        if mask.any():  # no legend entry for a class nothing falls in
            ax.scatter(xy[mask, 0], xy[mask, 1], s=30, label=f"{label} ({mask.sum()})", **style)
    _grid_axes(ax, coverage, title=title)
    ax.figure.colorbar(image, ax=ax, fraction=0.046, pad=0.04, label="vehicle entries per cell")


_COVERED: dict[str, Any] = {"c": "#3ddc84", "edgecolors": "white", "linewidths": 0.6}
_SOME_RUNS: dict[str, Any] = {"c": "#ffd166", "edgecolors": "#00bfff", "linewidths": 1.0}
_RESOLVED: dict[str, Any] = {
    "c": "#aaaaaa",
    "edgecolors": "white",
    "linewidths": 0.6,
    "marker": "s",
}
_MISSED: dict[str, Any] = {"facecolors": "none", "edgecolors": "#00bfff", "linewidths": 1.2}


def _hotspot_classes(
    coverage: CoverageState, covered_runs: NDArray[np.int64] | None, n_runs: int
) -> list[tuple[FloatArray, BoolArray, dict[str, Any], str]]:
    """Points, which of them, their style and legend label."""
    xy = coverage.hotspots_xy
    if coverage.search is not None and (covered_runs is None or n_runs <= 1):
        # A search counts estimates and detections apart, as its closing line does.
        tally = search_tally(coverage)
        placed = coverage.covered & coverage.search.row_detection
        unplaced = ~coverage.covered & coverage.search.row_detection
        est = coverage.search.est_xy
        return [
            (est, tally.resolved, _RESOLVED, "estimate resolved"),
            (est, ~tally.resolved, _MISSED, "estimate unresolved"),
            (xy, placed, _COVERED, "detected, sensor placed"),
            (xy, unplaced, _SOME_RUNS, "detected, no sensor"),
        ]
    if covered_runs is None or n_runs <= 1:
        covered = coverage.covered
        return [(xy, covered, _COVERED, "covered"), (xy, ~covered, _MISSED, "not covered")]
    runs = np.asarray(covered_runs)
    return [
        (xy, runs >= n_runs, _COVERED, f"covered in all {n_runs} runs"),
        (xy, (runs > 0) & (runs < n_runs), _SOME_RUNS, "covered in some runs"),
        (xy, runs == 0, _MISSED, "covered in no run"),
    ]


def write_heatmap(
    path: Path,
    coverage: CoverageState,
    *,
    title: str | None = None,
    covered_runs: NDArray[np.int64] | None = None,
    n_runs: int = 1,
) -> None:
    """The coverage heat map as an image (format from the suffix: IMAGE_SUFFIXES)."""
    with _figure(path, size_in=(6.4, 5.6)) as ax:
        plot_heatmap(ax, coverage, title=title, covered_runs=covered_runs, n_runs=n_runs)
        ax.legend(loc="upper right", fontsize=7, framealpha=0.8)


def posterior_path(heatmap: Path) -> Path:
    """Where the posterior figure goes beside a heat map: `NAME.posterior.SUFFIX`."""
    return heatmap.with_name(f"{heatmap.stem}.posterior{heatmap.suffix}")


def write_posterior(
    path: Path,
    searches: Sequence[SearchState],
    *,
    step_period_s: float,
    title: str | None = None,
) -> None:
    """The posterior over time: probability a listed hotspot is in a cell and still unfound.

    Four snapshots (a quarter, half, three quarters of the run and its end) on
    one colour scale, the first's maximum, so the search draining it shows.
    """
    picks = sorted({max(0, math.ceil(len(searches) * q) - 1) for q in (0.25, 0.5, 0.75, 1.0)})
    frames = {k: searches[k].posterior_grid() for k in picks}
    fig, axes = plt.subplots(1, len(picks), figsize=(3.2 * len(picks), 3.4), dpi=110)
    axes_list = np.atleast_1d(axes).tolist()
    try:
        top = max(float(frames[picks[0]].max()), 1e-12)
        image = None
        for ax, k in zip(axes_list, picks, strict=True):
            size_y, size_x = frames[k].shape
            image = ax.imshow(
                frames[k],
                origin="lower",
                cmap="viridis",
                vmin=0.0,
                vmax=top,
                extent=(-0.5, size_x - 0.5, -0.5, size_y - 0.5),
                interpolation="nearest",
            )
            ax.set_title(f"step {k + 1} ({(k + 1) * step_period_s:.0f} s)", fontsize=9)
            ax.set_xlabel("x (cells)")
        axes_list[0].set_ylabel("y (cells)")
        if image is not None:
            fig.colorbar(image, ax=axes_list, fraction=0.02, pad=0.02, label="P(unfound hotspot)")
        if title:
            fig.suptitle(f"{title}: posterior still unfound", fontsize=10)
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, metadata={"Software": None})
    finally:
        plt.close(fig)


_COLOURS = plt.get_cmap("tab10")


def write_tracks_plot(
    path: Path, coverage: CoverageState, tracks: Sequence[Track], *, title: str | None = None
) -> None:
    """Every vehicle's track over the hotspots and their cover radius, as a PNG."""
    with _figure(path, size_in=(6.4, 6.0)) as ax:
        plot_tracks(ax, coverage, tracks, title=title)


def plot_tracks(
    ax: Axes, coverage: CoverageState, tracks: Sequence[Track], *, title: str | None = None
) -> None:
    """Draw the tracks: the part counted for coverage (surveying) solid, the rest dotted.

    A return flown at survey altitude is dotted, as it covers nothing: see TRACKS_CAPTION.
    """
    xy = coverage.hotspots_xy
    for k in range(coverage.n_hotspots):
        ax.add_patch(
            Circle(
                (xy[k, 0], xy[k, 1]),
                coverage.cover_radius,
                facecolor="#3ddc84" if coverage.covered[k] else "#dddddd",
                edgecolor="#2a9d5c" if coverage.covered[k] else "#888888",
                alpha=0.35,
                linewidth=0.8,
            )
        )
    ax.scatter(xy[:, 0], xy[:, 1], s=12, c="black", marker="x", linewidths=0.8, zorder=3)
    for j, track in enumerate(tracks):
        colour = _COLOURS(j % 10)
        if len(track) == 0:
            continue
        ax.plot(track.xy[:, 0], track.xy[:, 1], ":", color=colour, linewidth=0.8)
        survey = np.where(track.surveying, track.xy.T, np.nan).T
        ax.plot(
            survey[:, 0],
            survey[:, 1],
            "-",
            color=colour,
            linewidth=1.2,
            label=f"vehicle {track.vehicle_id}",
        )
        ax.plot(track.xy[0, 0], track.xy[0, 1], "o", color=colour, markersize=4)
    _grid_axes(ax, coverage, title=title)
    ax.set_aspect("equal")
    if tracks:
        ax.plot([], [], "-", color="#555555", linewidth=1.2, label="surveying")
        ax.plot([], [], ":", color="#555555", linewidth=0.8, label="not surveying")
        ax.legend(loc="upper right", fontsize=7, framealpha=0.8)


def write_coverage_plot(
    path: Path,
    coverage: CoverageState,
    *,
    end_s: float,
    vehicle_ids: Sequence[int] | None = None,
    title: str | None = None,
) -> None:
    """Hotspots covered (count and weighted share) against mission time, as a PNG."""
    with _figure(path, size_in=(6.4, 3.6)) as ax:
        plot_coverage(ax, coverage, end_s=end_s, vehicle_ids=vehicle_ids, title=title)


def plot_coverage(
    ax: Axes,
    coverage: CoverageState,
    *,
    end_s: float,
    vehicle_ids: Sequence[int] | None = None,
    title: str | None = None,
) -> None:
    """Draw hotspots covered over time, each marked in its vehicle's colour; legend by vehicle."""
    order = covered_hotspots(coverage)
    times = coverage.covered_t_s[order]
    total_weight = float(coverage.weights.sum()) or 1.0
    t = np.concatenate([[0.0], times, [max(end_s, float(times[-1]) if times.size else 0.0)]])
    count = np.concatenate([[0], np.arange(1, order.size + 1), [order.size]])
    weighted = np.concatenate(
        [[0.0], np.cumsum(coverage.weights[order]), [coverage.weights[order].sum()]]
    )
    ids = list(vehicle_ids) if vehicle_ids is not None else list(range(coverage.last_cell.shape[0]))
    colour_of = {v: _COLOURS(j % 10) for j, v in enumerate(sorted(ids))}  # as write_tracks_plot
    (count_line,) = ax.step(t, count, where="post", color="#444444", label="hotspots covered")
    by_vehicle = np.array([ids[int(coverage.covered_by[k])] for k in order], dtype=np.int64)
    markers = []
    for vehicle in sorted(set(by_vehicle.tolist())):  # legend in vehicle order
        mine = by_vehicle == vehicle
        (marker,) = ax.plot(
            times[mine],
            np.flatnonzero(mine) + 1,
            "o",
            color=colour_of[vehicle],
            markersize=5,
            label=f"by vehicle {vehicle}",
        )
        markers.append(marker)
    ax.set_xlabel("mission time (s)")
    ax.set_ylabel(f"covered (of {coverage.n_hotspots})")
    ax.set_ylim(0, max(coverage.n_hotspots, 1) * 1.05)
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    share = ax.twinx()
    # Black, a colour no vehicle has (vehicles take the tab10 colours).
    (share_line,) = share.step(
        t,
        100.0 * weighted / total_weight,
        "--",
        where="post",
        color="black",
        alpha=0.7,
        label="weighted coverage (%, right axis)",
    )
    share.set_ylabel("weighted coverage (%, dashed)")
    share.set_ylim(0, 105)
    if title:
        ax.set_title(title)
    handles = [count_line, share_line, *markers]
    # On the twin axes, drawn last, so the legend sits above both plots.
    share.legend(handles=handles, loc="lower right", fontsize=7, framealpha=0.8)
