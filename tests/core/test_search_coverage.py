"""Searching: the detector, the posterior by Bayes, the truth, and exact missions unchanged."""

from __future__ import annotations

import json
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from bee_gcs import coverage as cov
from bee_gcs import found as fnd
from bee_gcs import posterior
from bee_gcs.errors import MissionError
from bee_gcs.geo import cell_to_wgs84
from bee_gcs.mission import Grid, Hotspot, Mission, SearchGoal, Sensing, Vehicles
from bee_gcs.search_state import is_uncertain
from bee_gcs.simulate import run_once
from bee_gcs.truth import Truth, draw_truth, listed_truth, load_truth, truth_rng


def _mission(
    *, sigma_m: float = 30.0, p_exists: float = 1.0, p_detect: float = 1.0, n: int = 1
) -> Mission:
    return Mission(
        name="search",
        path="<test>",
        grid=Grid(40, 40, cell_m=10.0),
        start=(20.0, 0.0),
        hotspots=(
            Hotspot(10.0, 20.0, 2.0, sigma_m=sigma_m, p_exists=p_exists),
            Hotspot(30.0, 30.0, 1.0, sigma_m=sigma_m, p_exists=p_exists),
        ),
        vehicles=Vehicles(count=n),
        cover_radius=3.0,
        sensing=Sensing(p_detect=p_detect),
    )


def test_a_pass_that_sees_nothing_lowers_the_posterior_under_the_footprint_by_bayes() -> None:
    mission = _mission(sigma_m=30.0, p_exists=0.8, p_detect=0.7)
    state = cov.for_mission(mission)
    search = state.search
    assert search is not None
    before = search.unfound.copy()
    np.testing.assert_allclose(before, [0.8, 0.8])
    # One pass straight over the first estimate's centre.
    after = cov.advance(state, np.array([[10.0, 14.0]]), np.array([[10.0, 26.0]]), t_s=1, step=1)
    s = after.search
    assert s is not None
    d = posterior.segment_distances(
        np.array([[10.0, 14.0]]), np.array([[10.0, 26.0]]), s.support_xy
    )[0]
    under = d <= s.support_reach
    assert np.any(under) and np.any(~under)
    np.testing.assert_allclose(s.support_left[under], 0.3 * search.support_left[under])
    np.testing.assert_allclose(s.support_left[~under], search.support_left[~under])
    # Bayes: P(real and unfound) = p S / (1 - p + p S), S the mass not ruled out.
    owner0 = s.support_owner == 0
    left = s.support_left[owner0].sum()
    assert s.unfound[0] == pytest.approx(0.8 * left / (0.2 + 0.8 * left))
    assert s.unfound[0] < before[0]
    assert s.unfound[1] == pytest.approx(before[1])
    # The posterior grid drops where the footprint passed.
    assert s.posterior_grid()[20, 10] < search.posterior_grid()[20, 10]


def test_staying_over_a_point_is_one_pass_not_one_per_segment() -> None:
    state = cov.for_mission(_mission(p_detect=0.5))
    here = np.array([[10.0, 20.0]])
    once = cov.advance(state, here, here, t_s=1, step=1)
    twice = cov.advance(once, here, here, t_s=2, step=2)
    assert once.search is not None and twice.search is not None
    np.testing.assert_allclose(twice.search.support_left, once.search.support_left)
    assert twice.search.passes[20, 10] == 1
    away = cov.advance(twice, here, np.array([[30.0, 5.0]]), t_s=3, step=3)
    back = cov.advance(
        cov.advance(away, np.array([[30.0, 5.0]]), np.array([[30.0, 5.0]]), t_s=4, step=4),
        np.array([[30.0, 5.0]]),
        here,
        t_s=5,
        step=5,
    )
    assert back.search is not None
    assert back.search.passes[20, 10] == 2


def test_the_detector_fires_with_p_detect_per_pass() -> None:
    truth = Truth(np.array([[10.0, 20.0]]), np.ones(1), np.zeros(1, dtype=np.int64))
    rng = np.random.default_rng(3)
    hits = 0
    trials = 4000
    for _ in range(trials):
        state = fnd.initial(truth, 1)
        state, new = fnd.advance(
            state,
            np.array([[10.0, 15.0]]),
            np.array([[10.0, 25.0]]),
            rng=rng,
            detect_radius=3.0,
            p_detect=0.7,
            cover_radius=3.0,
            t_s=1.0,
            step=1,
        )
        hits += int(new.size)
        assert state.placed[0] == state.found[0]
    assert hits / trials == pytest.approx(0.7, abs=0.03)


def test_a_wide_camera_finds_before_the_sensor_is_placed() -> None:
    truth = Truth(np.array([[10.0, 20.0]]), np.ones(1), np.zeros(1, dtype=np.int64))
    kw = {"rng": np.random.default_rng(0), "detect_radius": 6.0, "p_detect": 1.0}
    state, new = fnd.advance(
        fnd.initial(truth, 1),
        np.array([[5.0, 15.0]]),
        np.array([[15.0, 15.0]]),
        cover_radius=3.0,
        t_s=1.0,
        step=1,
        **kw,
    )
    assert new.tolist() == [0] and not state.placed[0]
    state, new = fnd.advance(
        state,
        np.array([[15.0, 15.0]]),
        np.array([[10.0, 19.0]]),
        cover_radius=3.0,
        t_s=2,
        step=2,
        **kw,
    )
    assert new.size == 0 and state.placed[0] and state.placed_step[0] == 2


def test_a_detection_resolves_the_estimate_it_most_probably_is() -> None:
    state = cov.for_mission(_mission())
    found = cov.with_detection(state, 12.0, 21.0)
    assert found.search is not None
    assert found.search.est_resolved.tolist() == [True, False]
    # No hotspot nobody listed is expected and estimate 1 is far: it is estimate 0's.
    assert found.search.unfound[0] == pytest.approx(0.0, abs=1e-9)
    assert found.search.unfound[1] == pytest.approx(1.0)
    assert found.n_hotspots == 3 and found.search.row_detection.tolist() == [False, False, True]
    assert found.weights[2] == 2.0
    far = cov.with_detection(found, 35.0, 2.0)
    assert far.search is not None and far.search.detections_estimate.tolist() == [0, -1]
    assert cov.listed_only(far).n_hotspots == 2


def test_a_detection_between_two_estimates_leaves_both_searched_by_bayes() -> None:
    # Two real estimates 6 cells apart and a find half-way: either may be it. The old rule
    # declared the likelier found, and the other's hotspot went unsearched if it was the other.
    mission = replace(
        _mission(),
        hotspots=(Hotspot(10.0, 20.0, sigma_m=30.0), Hotspot(16.0, 20.0, sigma_m=30.0)),
    )
    found = cov.with_detection(cov.for_mission(mission), 12.9, 20.0)
    assert found.search is not None
    unfound = found.search.unfound
    assert found.search.est_resolved.tolist() == [True, False]
    # w is 0.47 / 0.53 for the likelier: what remains of each is 1 - w, and one is surely left.
    assert unfound.sum() == pytest.approx(1.0, abs=1e-6)
    assert 0.4 < unfound[0] < 0.5 < unfound[1] < 0.6
    assert found.search.residual_p == pytest.approx(1.0 - np.prod(1.0 - unfound))


def test_truth_drawing_is_reproducible_by_seed_and_follows_the_prior() -> None:
    mission = _mission(sigma_m=30.0, p_exists=0.5)
    a = draw_truth(mission, truth_rng(7))
    b = draw_truth(mission, truth_rng(7))
    np.testing.assert_array_equal(a.xy, b.xy)
    np.testing.assert_array_equal(a.estimate, b.estimate)
    counts = [draw_truth(mission, truth_rng(s)).count for s in range(400)]
    assert np.mean(counts) == pytest.approx(1.0, abs=0.12)
    offsets = np.vstack(
        [
            draw_truth(replace(mission, hotspots=mission.hotspots[:1]), truth_rng(s)).xy
            for s in range(400)
        ]
    ) - np.array([10.0, 20.0])
    sigma_cells = 3.0
    assert np.std(offsets[:, 0]) == pytest.approx(sigma_cells, rel=0.15)


def test_an_exact_mission_draws_the_list_and_does_not_search() -> None:
    mission = _mission(sigma_m=0.0)
    assert not is_uncertain(mission)
    truth = draw_truth(mission, truth_rng(0))
    expected = listed_truth(mission)
    np.testing.assert_array_equal(truth.xy, expected.xy)
    assert cov.for_mission(mission).search is None


def test_exact_missions_give_the_same_json_as_before(tmp_path: Path) -> None:
    mission = _mission(sigma_m=0.0, n=3)
    run = run_once(mission, seed=4, algorithm="abc-levy-assign")
    default = run_once(mission, seed=4, algorithm="abc-search")
    assert run.found is None
    assert set(run.metrics.to_json()) == {
        "seed",
        "covered",
        "n_hotspots",
        "steps_to_cover_all",
        "time_to_cover_all_s",
        "survey_time_to_cover_all_s",  # issue 11: the two clocks, named
        "mission_time_to_cover_all_s",
        "path_length_m",
        "min_separation_m",
    }
    assert default.metrics == run.metrics
    np.testing.assert_array_equal(default.tracks_xy, run.tracks_xy)


def test_a_search_run_reports_the_search_fields() -> None:
    run = run_once(_mission(sigma_m=20.0, n=2), seed=1, max_steps=300)
    out = run.metrics.to_json()
    assert out["n_true"] == 2 and out["placed"] == 2 and out["found"] == 2
    assert out["steps_to_place_all"] is not None and out["time_to_place_all_s"] > 0
    assert 0.0 < out["area_swept_fraction"] <= 1.0
    assert out["unlisted_found"] == 0


def _truth_file(path: Path, mission: Mission, features: list[dict[str, object]]) -> Path:
    path.write_text(json.dumps({"type": "FeatureCollection", "features": features}, indent=1))
    return path


def _point(mission: Mission, x: float, y: float, **props: object) -> dict[str, object]:
    lat, lon = cell_to_wgs84(mission, np.array([x, y]))
    return {
        "type": "Feature",
        "geometry": {"type": "Point", "coordinates": [float(lon), float(lat)]},
        "properties": props,
    }


def test_load_truth_reads_points_matches_estimates_and_keeps_unlisted(tmp_path: Path) -> None:
    mission = _mission()
    path = _truth_file(
        tmp_path / "t.geojson",
        mission,
        [_point(mission, 11.0, 21.0, weight=3.0), _point(mission, 2.0, 38.0)],
    )
    truth = load_truth(path, mission)
    np.testing.assert_allclose(truth.xy, [[11.0, 21.0], [2.0, 38.0]], atol=1e-6)
    assert truth.estimate.tolist() == [0, -1]
    assert truth.weight.tolist() == [3.0, 1.0]


def test_load_truth_names_file_line_and_field_for_every_bad_point(tmp_path: Path) -> None:
    mission = _mission()
    bad = _point(mission, 11.0, 21.0, weight=-1)
    outside = _point(mission, 100.0, 21.0)
    path = _truth_file(tmp_path / "t.geojson", mission, [bad, outside])
    with pytest.raises(MissionError) as err:
        load_truth(path, mission)
    lines = str(err.value).splitlines()
    assert len(lines) == 2
    assert lines[0].startswith(f"{path}:4:") and "features[0]" in lines[0] and "weight" in lines[0]
    assert "features[1]" in lines[1] and "outside" in lines[1]


def test_simulate_truth_flag_writes_the_search_fields_and_the_posterior(tmp_path: Path) -> None:
    from bee_gcs.cli import main
    from bee_gcs.mission_file import load_mission

    src = Path(__file__).resolve().parents[2] / "missions" / "paper-20-hotspots.yaml"
    text = re.sub(r"(\{x: [^}]*)weight: ", r"\1sigma_m: 20, weight: ", src.read_text("utf-8"))
    text += "search: {unlisted_expected: 1, confidence: 0.99}\n"
    mission_path = tmp_path / "m.yaml"
    mission_path.write_text(text, encoding="utf-8")
    mission = load_mission(mission_path)
    points = [_point(mission, h.x + 1.0, h.y, estimate=j) for j, h in enumerate(mission.hotspots)]
    truth = _truth_file(tmp_path / "truth.geojson", mission, [*points, _point(mission, 90.0, 95.0)])
    out, png = tmp_path / "out.json", tmp_path / "heat.png"
    argv = ["simulate", str(mission_path), "--truth", str(truth), "--json", str(out)]
    argv += ["--algorithm", "abc-search"]
    assert main([*argv, "--heatmap", str(png), "--max-steps", "400"]) == 0
    doc = json.loads(out.read_text())
    run = doc["runs"][0]
    assert run["n_true"] == 21 and run["placed"] == 21 and run["unlisted_found"] == 1
    assert run["n_hotspots"] == 20
    # The survey ended by its own posterior (an unlisted hotspot may remain), not by the truth.
    assert run["stop_reason"] == "confident" and run["true_abandoned"] == 0
    assert 0.0 < run["residual_p"] < 0.01
    assert doc["summary"]["placed_all"] == 1
    assert (tmp_path / "heat.posterior.png").read_bytes()[:4] == b"\x89PNG"


def test_simulate_names_the_bad_point_of_a_truth_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from bee_gcs.cli import main

    src = Path(__file__).resolve().parents[2] / "missions" / "paper-20-hotspots.yaml"
    bad = tmp_path / "truth.geojson"
    bad.write_text(
        '{"type": "FeatureCollection", "features": [\n'
        '{"type": "Feature", "geometry": {"type": "Point"}}]}'
    )
    assert main(["simulate", str(src), "--truth", str(bad)]) == 2
    err = capsys.readouterr().err
    assert f"{bad}:2:1: features[0]: geometry" in err


def test_a_vehicle_with_a_camera_finds_by_its_reports_not_by_the_model() -> None:
    truth = Truth(np.array([[10.0, 20.0], [30.0, 20.0]]), np.ones(2), np.arange(2))
    kw = {"rng": np.random.default_rng(0), "detect_radius": 3.0, "p_detect": 1.0}
    # Vehicle 0 has a camera, vehicle 1 not: both fly over a true hotspot.
    state, new = fnd.advance(
        fnd.initial(truth, 2),
        np.array([[10.0, 15.0], [30.0, 15.0]]),
        np.array([[10.0, 25.0], [30.0, 25.0]]),
        cover_radius=3.0,
        t_s=1.0,
        step=1,
        detecting=np.array([False, True]),
        **kw,
    )
    assert new.tolist() == [1] and state.found.tolist() == [False, True]
    state, k = fnd.with_find(state, np.array([10.5, 20.0]), within=3.0, vehicle=0, t_s=2.0, step=2)
    assert k == 0 and state.found.tolist() == [True, True] and state.found_by[0] == 0
    assert not state.placed[0]  # placed on its next pass within the cover radius
    again, k = fnd.with_find(state, np.array([10.0, 20.0]), within=3.0, vehicle=1, t_s=3.0, step=3)
    assert k == 0 and again.found_by[0] == 0 and again.found_t_s[0] == 2.0
    far, k = fnd.with_find(state, np.array([20.0, 20.0]), within=3.0, vehicle=0, t_s=3.0, step=3)
    assert k == -1 and far is state


def test_a_pass_rules_out_a_cell_only_when_the_footprint_covers_all_of_it() -> None:
    # A segment along y = 20 with a 3-cell footprint: rows 18..22 have their far corners 2.5
    # away and are passed; rows 17 and 23 have their centres 3 away, in the footprint, but
    # their far corners 3.5 away: a hotspot there could be unseen, so they are not passed.
    state = cov.for_mission(_mission())
    moved = cov.advance(state, np.array([[5.0, 20.0]]), np.array([[35.0, 20.0]]), t_s=1, step=1)
    assert moved.search is not None
    passes = moved.search.passes[:, 20]
    assert passes[18:23].tolist() == [1, 1, 1, 1, 1]
    assert passes[17] == passes[23] == 0  # centres 3 away: in the footprint, corners not


def test_an_unlisted_hotspot_is_expected_where_the_camera_has_not_covered_a_cell() -> None:
    mission = replace(_mission(), search=SearchGoal(unlisted_expected=2.0, confidence=0.9))
    state = cov.for_mission(mission)
    assert state.search is not None
    assert state.search.unlisted_left == pytest.approx(2.0)
    # Nothing found yet and two real estimates: a hotspot surely remains.
    assert state.search.residual_p == pytest.approx(1.0)
    moved = cov.advance(state, np.array([[0.0, 2.0]]), np.array([[39.0, 2.0]]), t_s=1, step=1)
    assert moved.search is not None
    # Rows 0..4 of 40 are covered with a perfect camera: an eighth of the prior is gone.
    assert moved.search.unlisted_left == pytest.approx(2.0 * 35.0 / 40.0)
