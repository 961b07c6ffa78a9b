"""`bee-gcs simulate`: the metrics JSON contract, determinism, the heat map."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import matplotlib.image
import pytest

from bee_gcs.cli import main
from bee_gcs.mission_file import load_mission
from bee_gcs.simulate import run_once

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "missions" / "paper-20-hotspots.yaml"

RUN_KEYS = {
    "seed": int,
    "covered": int,
    "n_hotspots": int,
    "steps_to_cover_all": (int, type(None)),
    "time_to_cover_all_s": (float, type(None)),
    "survey_time_to_cover_all_s": (float, type(None)),
    "mission_time_to_cover_all_s": (float, type(None)),
    "path_length_m": list,
    "min_separation_m": (float, type(None)),
}


def _simulate(tmp_path: Path, *args: str, exit_code: int = 0) -> dict[str, object]:
    out = tmp_path / "m.json"
    assert main(["simulate", str(PAPER), "--json", str(out), *args]) == exit_code
    return json.loads(out.read_text())


def test_json_follows_the_metrics_contract(tmp_path: Path) -> None:
    doc = _simulate(tmp_path, "--runs", "3", "--seed", "7")
    assert doc["mission"] == "paper-20-hotspots"
    assert doc["algorithm"] == "abc-levy-assign"
    runs = doc["runs"]
    assert isinstance(runs, list) and [r["seed"] for r in runs] == [7, 8, 9]
    for run in runs:
        for key, kind in RUN_KEYS.items():
            assert isinstance(run[key], kind), key
        assert len(run["path_length_m"]) == 5
        assert run["covered"] == run["n_hotspots"] == 20
    summary = doc["summary"]
    assert isinstance(summary, dict)
    assert set(summary) == {
        "completed",
        "median_steps",
        "median_time_s",
        "median_survey_time_s",
        "median_mission_time_s",
    }
    assert summary["completed"] == 3


def test_steps_and_seconds_agree_through_the_step_period(tmp_path: Path) -> None:
    (run,) = _simulate(tmp_path)["runs"]  # type: ignore[misc]
    assert run["survey_time_to_cover_all_s"] == pytest.approx(run["steps_to_cover_all"] * 6.25)
    # No connect or take-off in simulate: its mission starts with the first setpoint.
    assert run["mission_time_to_cover_all_s"] == run["survey_time_to_cover_all_s"]
    assert run["time_to_cover_all_s"] == run["mission_time_to_cover_all_s"]  # deprecated


def test_the_step_cap_gives_null_never_a_made_up_number(tmp_path: Path) -> None:
    doc = _simulate(tmp_path, "--max-steps", "3", exit_code=1)
    (run,) = doc["runs"]  # type: ignore[misc]
    assert run["covered"] < 20
    assert run["steps_to_cover_all"] is None and run["time_to_cover_all_s"] is None
    assert run["survey_time_to_cover_all_s"] is None
    assert run["mission_time_to_cover_all_s"] is None
    assert doc["summary"] == {
        "completed": 0,
        "median_steps": None,
        "median_time_s": None,
        "median_survey_time_s": None,
        "median_mission_time_s": None,
    }


@pytest.mark.parametrize("algorithm", ["abc-levy", "abc-levy-assign"])
def test_same_mission_and_seed_give_byte_identical_json(tmp_path: Path, algorithm: str) -> None:
    outputs = []
    for i in range(2):
        out = tmp_path / f"{i}.json"
        argv = ["simulate", str(PAPER), "--seed", "3", "--algorithm", algorithm, "--json", str(out)]
        assert main(argv) == 0
        outputs.append(out.read_bytes())
    assert outputs[0] == outputs[1]


def test_heatmap_png_is_written_and_decodes(tmp_path: Path) -> None:
    png = tmp_path / "heat.png"
    assert main(["simulate", str(PAPER), "--runs", "2", "--heatmap", str(png)]) == 0
    image = matplotlib.image.imread(png)
    assert image.shape[0] > 100 and image.shape[1] > 100


def test_simulated_vehicles_never_exceed_max_step() -> None:
    mission = load_mission(PAPER)
    run = run_once(mission, seed=0)
    moves = abs(run.tracks_xy[1:] - run.tracks_xy[:-1])
    assert (moves**2).sum(axis=2).max() ** 0.5 <= mission.max_step + 1e-9


def test_bad_flags_exit_2_with_a_clear_line() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "bee_gcs", "simulate", str(PAPER), "--runs", "0"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert done.returncode == 2
    assert "--runs: must be at least 1 (got 0)" in done.stderr


def test_no_run_completed_exits_1_after_writing_the_results(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    doc = _simulate(tmp_path, "--max-steps", "3", "--runs", "2", exit_code=1)
    assert doc["summary"]["completed"] == 0  # type: ignore[index]
    err = capsys.readouterr().err
    assert "bee-gcs: no run covered every hotspot within 3 steps" in err


def test_summary_table_is_printed(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", str(PAPER)]) == 0
    out = capsys.readouterr().out
    assert "paper-20-hotspots" in out and "completed 1/1" in out


PURE_SEARCH_SUMMARY = """\
mission pure-search  algorithm abc-search  runs 2
  seed    placed       stop  residual_p    path_m  min_sep_m
     0    4/4     confident      0.0096     12688       11.1
     1    2/2     confident      0.0096     12688       11.1
searching: every true hotspot placed in 2/2 runs, median 109.4 s; stopped: confident 2/2
"""


def test_a_pure_search_reports_true_hotspots_placed_and_the_stopping_rule(
    capsys: pytest.CaptureFixture[str],
) -> None:
    # Nothing is listed, so there is nothing to "complete": not "completed 0/2".
    assert main(["simulate", str(ROOT / "missions" / "pure-search.yaml"), "--runs", "2"]) == 0
    assert capsys.readouterr().out == PURE_SEARCH_SUMMARY


def _exact(path: Path) -> bool:
    """Estimates that are exact and real, seen on every pass: coverage is the whole task."""
    mission = load_mission(path)
    exact = all(h.sigma_m == 0 and h.p_exists == 1 for h in mission.hotspots)
    return exact and mission.sensing.p_detect == 1


EXACT = [p for p in sorted((ROOT / "missions").glob("*.yaml")) if _exact(p)]


@pytest.mark.parametrize("path", EXACT, ids=lambda p: p.stem)
def test_the_default_planner_covers_every_example_mission(path: Path) -> None:
    mission = load_mission(path)
    run = run_once(mission, seed=0)
    assert run.metrics.covered == len(mission.hotspots)
    assert run.metrics.steps_to_cover_all is not None
