"""`bee-gcs truth`: the truth `simulate` draws for a seed, written as the file --truth reads."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from bee_gcs.cli import main
from bee_gcs.errors import MissionError
from bee_gcs.mission_file import load_mission
from bee_gcs.truth import draw_truth, load_truth, truth_rng

ROOT = Path(__file__).resolve().parents[2]
SEARCH = ROOT / "missions" / "search-uncertain.yaml"


def test_the_file_holds_the_truth_simulate_draws_for_the_seed(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "truth.geojson"
    assert main(["truth", str(SEARCH), "--seed", "3", "--out", str(out)]) == 0
    mission = load_mission(SEARCH)
    drawn, read = draw_truth(mission, truth_rng(3)), load_truth(out, mission)
    assert capsys.readouterr().out == (
        f"{out}: {drawn.count} true hotspots of 20 estimates, seed 3 "
        "(the truth `simulate --seed 3` draws)\n"
    )
    np.testing.assert_allclose(read.xy, drawn.xy, atol=1e-6)
    assert read.weight.tolist() == drawn.weight.tolist()
    assert read.estimate.tolist() == drawn.estimate.tolist()
    # So simulate given the file is simulate drawing it, byte for byte.
    given, own = tmp_path / "given.json", tmp_path / "own.json"
    # Whatever the run achieves (at confidence 0.95 a search may stop with a hotspot
    # left): the same run, the same exit.
    code = main(["simulate", str(SEARCH), "--seed", "3", "--truth", str(out), "--json", str(given)])
    assert main(["simulate", str(SEARCH), "--seed", "3", "--json", str(own)]) == code
    assert given.read_bytes() == own.read_bytes()


def test_the_readme_search_example_runs_as_pasted(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Its truth command, from a fresh clone's root (here a copy of the missions)."""
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    (command,) = [
        line.removeprefix(".venv/bin/bee-gcs ")
        for line in readme.splitlines()
        if line.startswith(".venv/bin/bee-gcs truth ")
    ]
    fly = [line for line in readme.splitlines() if line.startswith(".venv/bin/bee-gcs fly ")]
    assert any("--truth truth.geojson" in line and "search-uncertain" in line for line in fly)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "missions").symlink_to(ROOT / "missions")
    assert main(command.split()) == 0
    load_truth(tmp_path / "truth.geojson", load_mission(SEARCH))


def test_a_bad_out_is_refused_before_anything(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["truth", str(SEARCH), "--out", str(tmp_path)]) == 2
    assert capsys.readouterr().err == (
        f"bee-gcs: --out {tmp_path}: is a directory; a file name is wanted\n"
    )


def test_cells_that_disagree_with_their_point_are_refused(tmp_path: Path) -> None:
    mission = load_mission(SEARCH)
    out = tmp_path / "truth.geojson"
    assert main(["truth", str(SEARCH), "--seed", "3", "--out", str(out)]) == 0
    text = out.read_text()
    first_x = text.index('"x": ')
    moved = text[:first_x] + '"x": 1e3, "was_x": ' + text[first_x + len('"x": ') :]
    out.write_text(moved)
    with pytest.raises(MissionError, match=r"features\[0\]: properties.x, y: .* cells from"):
        load_truth(out, mission)
