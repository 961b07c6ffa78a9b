"""`replay --truth FILE`: found and placed recomputed from the log's tracks (issue 10)."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from bee_gcs.cli import main
from bee_gcs.geo import cell_to_wgs84
from bee_gcs.mission import Mission, SearchGoal
from bee_gcs.replay import ReplayOptions, replay

from .logs import two_vehicle_flight


def write_truth(path: Path, mission: Mission, points: list[dict[str, Any]]) -> Path:
    """A GeoJSON truth file: each point's x, y in cells, with `weight` and `estimate` if given."""
    features = []
    for p in points:
        lat, lon = cell_to_wgs84(mission, np.array([p["x"], p["y"]], dtype=np.float64))
        properties = {k: v for k, v in p.items() if k not in ("x", "y")}
        features.append(
            {
                "type": "Feature",
                "geometry": {"type": "Point", "coordinates": [float(lon), float(lat)]},
                "properties": properties,
            }
        )
    path.write_text(json.dumps({"type": "FeatureCollection", "features": features}))
    return path


async def _run(tmp_path: Path, mission: Mission, truth: Path) -> dict[str, Any]:
    tlog = two_vehicle_flight(mission).write(tmp_path / "hand.tlog")
    out = tmp_path / "m.json"
    report = tmp_path / "report"
    summary = await replay(
        tlog, mission, ReplayOptions(json_path=out, truth=truth, report_dir=report)
    )
    page = (report / "index.html").read_text()
    assert "True hotspots" in page and "found / placed (truth)" in page
    run: dict[str, Any] = json.loads(out.read_text())["runs"][0]
    # Counted as fly's closing line counts a search: true hotspots, then the estimates apart.
    tally = f"; placed {run['placed']}/{run['n_true']} true hotspots ({run['found']} found);"
    assert tally in str(summary)
    assert "covered " not in str(summary)
    return run


async def test_the_listed_hotspots_as_truth_are_found_and_placed_where_they_are_covered(
    tmp_path: Path, hand_mission: Mission
) -> None:
    points = [{"x": h.x, "y": h.y, "weight": h.weight} for h in hand_mission.hotspots]
    run = await _run(
        tmp_path, hand_mission, write_truth(tmp_path / "t.geojson", hand_mission, points)
    )
    assert (run["n_true"], run["found"], run["placed"], run["unlisted_found"]) == (3, 3, 3, 0)
    # The camera's footprint is the cover radius (1.5 cells): found and placed on one pass,
    # at the ticks that cover them (test_replay's hand computation).
    assert [(h["found_t_s"], h["found_by"], h["placed_t_s"]) for h in run["true_hotspots"]] == [
        (5.0, 1, 5.0),
        (10.0, 1, 10.0),
        (4.0, 2, 4.0),
    ]
    assert [h["estimate"] for h in run["true_hotspots"]] == [0, 1, 2]
    assert run["time_to_place_all_s"] == pytest.approx(10.0)
    # The listed hotspots keep their meaning beside it.
    assert run["covered"] == 3 and run["n_hotspots"] == 3
    assert run["source"]["truth"] == str(tmp_path / "t.geojson")


async def test_a_moved_an_unlisted_and_an_unflown_true_hotspot(
    tmp_path: Path, hand_mission: Mission
) -> None:
    points = [
        {"x": 5, "y": 5, "estimate": 0},
        {"x": 12, "y": 6, "estimate": 1},  # 2 cells from its estimate, on vehicle 1's line
        {"x": 8, "y": 15, "estimate": None},  # nobody listed it; vehicle 2 flies over it
        {"x": 3, "y": 10, "estimate": None},  # 5 cells from both lines: never seen
    ]
    # The experts say they may have missed one: the short flight never becomes sure.
    mission = replace(hand_mission, search=SearchGoal(unlisted_expected=1.0, confidence=0.99))
    run = await _run(tmp_path, mission, write_truth(tmp_path / "t.geojson", mission, points))
    assert (run["n_true"], run["found"], run["placed"], run["unlisted_found"]) == (4, 3, 3, 1)
    found = [(h["found_by"], h["placed_by"]) for h in run["true_hotspots"]]
    assert found == [(1, 1), (1, 1), (2, 2), (None, None)]
    # Vehicle 1 reaches x = 11 (within 1.5 cells of (12, 6)) at the sample of t = 11.5.
    assert run["true_hotspots"][1]["found_t_s"] == pytest.approx(12.0)
    assert run["time_to_place_all_s"] is None and run["steps_to_place_all"] is None
    # Accounting did not stop when the listed hotspots were covered: the search was not done.
    assert run["path_length_m"] == pytest.approx([190.0, 190.0], abs=0.05)
    assert run["stop_reason"] == "unknown" and run["residual_p"] > 0.01


async def test_the_accounting_ends_where_the_stopping_rule_holds_whatever_the_truth(
    tmp_path: Path, hand_mission: Mission
) -> None:
    # The list says exact and real; the truth has estimate 1 two cells off, beyond a perfect
    # camera's footprint. Once every exact position was passed the mission's own model says
    # nothing can remain, and fly's survey would have ended there: so does replay's accounting.
    points = [{"x": 5, "y": 5, "estimate": 0}, {"x": 12, "y": 6, "estimate": 1}]
    run = await _run(
        tmp_path, hand_mission, write_truth(tmp_path / "t.geojson", hand_mission, points)
    )
    assert run["stop_reason"] == "all_found" and run["residual_p"] == 0.0
    assert run["found"] < run["n_true"] and run["true_abandoned"] == run["n_true"] - run["found"]


async def test_without_truth_nothing_of_it_appears(tmp_path: Path, hand_mission: Mission) -> None:
    tlog = two_vehicle_flight(hand_mission).write(tmp_path / "hand.tlog")
    out = tmp_path / "m.json"
    await replay(tlog, hand_mission, ReplayOptions(json_path=out))
    run = json.loads(out.read_text())["runs"][0]
    assert "n_true" not in run and "true_hotspots" not in run
    assert run["source"]["truth"] is None


def test_a_bad_truth_file_is_refused_before_the_log_is_read(
    tmp_path: Path, hand_mission: Mission, capsys: pytest.CaptureFixture[str]
) -> None:
    tlog = two_vehicle_flight(hand_mission).write(tmp_path / "hand.tlog")
    bad = tmp_path / "t.geojson"
    bad.write_text('{"type": "FeatureCollection", "features": [')
    code = main(["replay", str(tlog), "--mission", hand_mission.path, "--truth", str(bad)])
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"{bad}:1:") and "not JSON" in err, err
    assert "\n" not in err
