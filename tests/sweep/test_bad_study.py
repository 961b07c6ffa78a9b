"""A bad study stops with every problem, FILE:LINE:COL: FIELD:, exit 2, before anything runs."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from bee_gcs.cli import main
from bee_gcs.optimiser import ALGORITHMS
from bee_gcs.sweep import engine

from .conftest import PAPER, ROOT

BAD_MISSION = ROOT / "missions" / "invalid" / "hotspot-outside-grid.yaml"


@pytest.fixture(autouse=True)
def nothing_runs(monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*args: object, **kwargs: object) -> int:
        raise AssertionError("a bad study must not reach the cluster")

    # The command first: importing it after engine is patched would take the patch as its
    # original, and the undo would leave it there for the tests that follow.
    monkeypatch.setattr("bee_gcs.sweep.command.run_sweep", refuse)
    monkeypatch.setattr(engine, "run_sweep", refuse)


def _sweep(study: Path, out: Path, capsys: pytest.CaptureFixture[str]) -> list[str]:
    assert main(["sweep", str(study), "--out", str(out)]) == 2
    assert not out.exists()
    return capsys.readouterr().err.splitlines()


def test_every_problem_is_located_at_once(
    tmp_path: Path, write_study: Callable[[str], Path], capsys: pytest.CaptureFixture[str]
) -> None:
    study = write_study(
        f"""\
name: bad
missions:
  - file: {PAPER}
  - family: spiral
algorithms: [abc-levy, abc-levi]
grid:
  algorithm.levy_wieght: [1, 2]
  hotspots.sigma: [1]
seeds: 0
"""
    )
    assert _sweep(study, tmp_path / "out", capsys) == [
        f"{study}:4:13: missions[1].family: unknown family, expected one of uniform,"
        " clusters, adversarial, far, line (got 'spiral')",
        f"{study}:5:24: algorithms[1]: unknown algorithm, expected one of"
        f" {', '.join(ALGORITHMS)} (got 'abc-levi')",
        f"{study}:7:3: grid.algorithm.levy_wieght: unknown parameter: algorithm has no key"
        " 'levy_wieght', expected one of name, levy_weight, params",
        f"{study}:8:3: grid.hotspots.sigma: unknown parameter: hotspots has no key 'sigma',"
        " expected one of x, y, weight, sigma_m, p_exists",
        f"{study}:9:8: seeds: a count of seeds is at least 1 (got 0)",
    ]


def test_a_bad_mission_reports_the_missions_own_lines(
    tmp_path: Path, write_study: Callable[[str], Path], capsys: pytest.CaptureFixture[str]
) -> None:
    study = write_study(f"name: bad\nmissions:\n  - file: {BAD_MISSION}\n")
    expected = BAD_MISSION.with_suffix(".expected").read_text().splitlines()
    shown = [line.replace("missions/invalid/", f"{BAD_MISSION.parent}/") for line in expected]
    assert _sweep(study, tmp_path / "out", capsys) == shown


def test_a_bad_planner_knob_and_value(
    tmp_path: Path, write_study: Callable[[str], Path], capsys: pytest.CaptureFixture[str]
) -> None:
    study = write_study(
        f"""\
name: bad
missions:
  - file: {PAPER}
algorithms: [abc-levy]
cases:
  - {{algorithm.params.zone_rdius: 4}}
  - {{algorithm.levy_weight: -1, cover_radius: big}}
"""
    )
    lines = _sweep(study, tmp_path / "out", capsys)
    assert lines[0].startswith(
        f"{study}:6:6: cases[0].algorithm.params.zone_rdius: abc-levy: unknown knob, expected"
        " one of "
    )
    assert lines[1:] == [
        f"{study}:7:29: cases[1].algorithm.levy_weight: input should be greater than 0 (got -1)",
        f"{study}:7:47: cases[1].cover_radius: input should be a valid number (got 'big')",
    ]


def test_a_run_timeout_that_is_not_positive(
    tmp_path: Path, write_study: Callable[[str], Path], capsys: pytest.CaptureFixture[str]
) -> None:
    study = write_study(f"name: bad\nmissions:\n  - file: {PAPER}\nrun_timeout_s: 0\n")
    assert _sweep(study, tmp_path / "out", capsys) == [
        f"{study}:4:16: run_timeout_s: input should be greater than 0 (got 0)"
    ]
