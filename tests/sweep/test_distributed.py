"""A two-worker dask.distributed LocalCluster gives the rows a serial run gives."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import pytest

from bee_gcs.cli import main
from bee_gcs.sweep.engine import run_sweep
from bee_gcs.sweep.runs import execute
from bee_gcs.sweep.study import load_study
from bee_gcs.sweep.table import ResultsTable

from .conftest import PAPER, SMALL


def test_two_workers_give_the_serial_rows(
    tmp_path: Path, write_study: Callable[[str], Path]
) -> None:
    study = load_study(write_study(SMALL))
    assert len(study.runs) == 2 * 2 * 2 * 2  # missions x algorithms x levy weights x seeds
    table = ResultsTable(tmp_path / "out")
    assert run_sweep(study.runs, table, workers=2).written == len(study.runs)
    distributed = {row["key"]: row for row in table.read().to_pylist()}
    serial = {spec.key: execute(spec) for spec in study.runs}
    assert distributed.keys() == serial.keys()
    for key, row in serial.items():
        other = distributed[key]
        assert other["metrics_json"] == row["metrics_json"]  # byte-identical metrics
        for column, value in row.items():
            if column != "run_s":
                assert other[column] == value, column
        metrics = json.loads(row["metrics_json"])
        assert metrics["steps_to_cover_all"] == row["steps_to_cover_all"]
    assert {row["param.algorithm.levy_weight"] for row in serial.values()} == {2.0, 3.0}
    assert {row["param.limits.max_steps"] for row in serial.values()} == {80.0}


def test_a_row_is_the_run_simulate_writes(
    tmp_path: Path, write_study: Callable[[str], Path], capsys: pytest.CaptureFixture[str]
) -> None:
    spec = next(
        s
        for s in load_study(write_study(SMALL)).runs
        if s.algorithm == "abc-levy" and s.layout is None and s.seed == 1
    )
    weight = dict(spec.parameters)["algorithm.levy_weight"]
    out = tmp_path / "simulate.json"
    argv = ["simulate", str(PAPER), "--algorithm", "abc-levy", "--seed", "1", "--max-steps", "80"]
    assert main([*argv, "--levy-weight", str(weight), "--json", str(out)]) == 0
    capsys.readouterr()
    assert json.loads(execute(spec)["metrics_json"]) == json.loads(out.read_text())["runs"][0]
