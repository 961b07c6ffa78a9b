"""Report pictures and the index page: legends that say what is drawn, numbers alike."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.axes import Axes
from matplotlib.colors import to_rgba

from bee_gcs import coverage as cov
from bee_gcs import report


@pytest.fixture
def ax() -> Iterator[Axes]:
    fig, axes = plt.subplots()
    yield axes
    plt.close(fig)


def _covered() -> cov.CoverageState:
    """Five hotspots, covered in turn by vehicles 0, 4, 3, 1, 2 (not in index order)."""
    state = cov.initial(
        np.array([[float(2 + 3 * k), 5.0] for k in range(5)]),
        np.ones(5),
        grid_size=(20, 20),
        cover_radius=1.0,
        n_vehicles=5,
    )
    for t_s, (k, vehicle) in enumerate([(0, 0), (1, 4), (2, 3), (3, 1), (4, 2)], start=1):
        starts = np.full((5, 2), 19.0)
        starts[vehicle] = state.hotspots_xy[k]
        state = cov.advance(state, starts, starts.copy(), t_s=float(t_s), step=t_s)
    assert state.all_covered
    return state


def _labels(ax: Axes) -> list[str]:
    return ax.get_legend_handles_labels()[1]


def test_a_flight_that_missed_nothing_has_no_not_covered_entry(ax: Axes) -> None:
    report.plot_heatmap(ax, _covered())
    assert _labels(ax) == ["covered (5)"]


def test_a_flight_that_missed_some_says_how_many(ax: Axes) -> None:
    state = cov.initial(
        np.array([[3.0, 3.0], [9.0, 9.0]]),
        np.ones(2),
        grid_size=(20, 20),
        cover_radius=1.0,
        n_vehicles=1,
    )
    state = cov.advance(state, np.array([[3.0, 2.0]]), np.array([[3.0, 4.0]]), t_s=1, step=1)
    report.plot_heatmap(ax, state)
    assert _labels(ax) == ["covered (1)", "not covered (1)"]


def test_the_multi_run_map_says_in_how_many_runs(ax: Axes) -> None:
    state = _covered()
    report.plot_heatmap(ax, state, covered_runs=np.array([3, 3, 1, 0, 3]), n_runs=3)
    assert _labels(ax) == [
        "covered in all 3 runs (3)",
        "covered in some runs (1)",
        "covered in no run (1)",
    ]


def test_the_coverage_legend_is_in_vehicle_order_and_colours_are_unique(ax: Axes) -> None:
    report.plot_coverage(ax, _covered(), end_s=6.0, vehicle_ids=[1, 2, 3, 4, 5])
    legend = ax.figure.axes[1].get_legend()
    labels = [text.get_text() for text in legend.get_texts()]
    assert labels == [
        "hotspots covered",
        "weighted coverage (%, right axis)",
        *(f"by vehicle {v}" for v in (1, 2, 3, 4, 5)),
    ]
    colours = [to_rgba(h.get_color()) for h in legend.legend_handles]  # type: ignore[union-attr]
    assert len(set(colours)) == len(colours)  # no vehicle shares a line's colour


def test_a_return_at_survey_altitude_is_dotted_as_the_caption_says(ax: Axes) -> None:
    track = report.Track(
        vehicle_id=7,
        t_s=np.arange(4.0),
        xy=np.array([[10.0, 0.0], [10.0, 5.0], [2.0, 5.0], [10.0, 0.0]]),
        lat_deg=np.zeros(4),
        lon_deg=np.zeros(4),
        rel_alt_m=np.array([5.0, 30.0, 30.0, 30.0]),  # the return is at survey altitude
        surveying=np.array([False, True, True, False]),
    )
    report.plot_tracks(ax, _covered(), [track])
    solid = [line for line in ax.get_lines() if line.get_label() == "vehicle 7"]
    assert len(solid) == 1 and solid[0].get_linestyle() == "-"
    y = np.asarray(solid[0].get_ydata(), dtype=float)
    assert np.isnan(y[[0, 3]]).all() and not np.isnan(y[[1, 2]]).any()
    assert _labels(ax)[-2:] == ["surveying", "not surveying"]
    assert "solid: surveying" in report.TRACKS_CAPTION
    assert "dotted: take-off, return" in report.TRACKS_CAPTION


def test_the_index_page_rounds_every_number_alike(tmp_path: Path) -> None:
    page = tmp_path / "index.html"
    report.write_index(
        page,
        title="t",
        summary={"duration (s)": 186.0, "minimum separation (m)": 7.500487, "weight": 0.25},
        tables={"V": (("flight time (s)",), [(180.4999,), (3.0,)])},
        files=[],
    )
    text = page.read_text()
    for shown in ("<td>186.0</td>", "<td>7.5</td>", "<td>0.25</td>", "<td>180.5</td>"):
        assert shown in text
    assert "7.50049" not in text


def test_a_search_counts_estimates_and_detections_apart(ax: Axes) -> None:
    """Never their sum: each estimate resolved or not, each detection placed or not, as the
    closing line of `fly` counts them (metrics.search_tally)."""
    from bee_gcs.metrics import search_tally
    from bee_gcs.mission_file import load_mission

    mission = load_mission(Path(__file__).parents[2] / "missions" / "search-uncertain.yaml")
    state = cov.for_mission(mission)
    x, y = mission.hotspots[0].x, mission.hotspots[0].y
    state = cov.with_detection(state, x + 0.5, y)  # resolves estimate 0
    state = cov.with_detection(state, 50.0, 2.0)  # nobody listed it
    start, end = np.array([[x + 0.5, y - 1.0]]), np.array([[x + 0.5, y + 1.0]])
    state = cov.advance(state, start, end, t_s=1.0, step=1, active=np.ones(1, bool))
    report.plot_heatmap(ax, state)
    assert _labels(ax) == [
        "estimate resolved (1)",
        f"estimate unresolved ({len(mission.hotspots) - 1})",
        "detected, sensor placed (1)",
        "detected, no sensor (1)",
    ]
    tally = search_tally(state)
    assert tally.phrase() == (
        f"2 hotspots detected, 1 with a sensor; estimates: 1/{len(mission.hotspots)} resolved, "
        f"{len(mission.hotspots) - 1} remain"
    )
