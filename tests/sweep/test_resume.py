"""A sweep killed mid-way loses nothing: --resume runs only what is missing, once."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from distributed import Client, LocalCluster

from bee_gcs.cli import main
from bee_gcs.errors import InputError, SweepRunError
from bee_gcs.sweep import engine, runs
from bee_gcs.sweep.engine import run_sweep
from bee_gcs.sweep.runs import RunSpec
from bee_gcs.sweep.study import load_study
from bee_gcs.sweep.table import ResultsTable

from .conftest import PAPER

# pso never covers all 20 hotspots, so every run flies its whole step cap (~0.1 s).
SLOW = f"""\
name: slow
missions:
  - file: {PAPER}
algorithms: [pso]
set:
  limits.max_steps: 400
seeds: 10
"""


def _wait_for(condition: Callable[[], bool], timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.05)


def test_a_killed_sweep_resumes_with_no_run_lost_or_repeated(
    tmp_path: Path, write_study: Callable[[str], Path], capsys: pytest.CaptureFixture[str]
) -> None:
    study_path = write_study(SLOW)
    out = tmp_path / "out"
    table = ResultsTable(out)
    command = [sys.executable, "-m", "bee_gcs", "sweep", str(study_path), "--out", str(out)]
    # Its own session: the kill takes the client, the scheduler and the workers at once.
    sweep = subprocess.Popen(
        [*command, "--workers", "1"],
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        _wait_for(lambda: len(table.done_keys()) >= 3, timeout_s=60)
    finally:
        os.killpg(sweep.pid, signal.SIGKILL)
        sweep.wait(timeout=10)
    before = table.done_keys()
    assert 3 <= len(before) < 10, "the sweep must be killed mid-way"
    # Without --resume a folder with results is refused, before any cluster starts.
    assert main(["sweep", str(study_path), "--out", str(out)]) == 2
    assert "add --resume to continue" in capsys.readouterr().err
    resumed = subprocess.run(
        [*command, "--workers", "1", "--resume"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert resumed.returncode == 0, resumed.stderr
    assert f"10 runs, {len(before)} done, {10 - len(before)} to run" in resumed.stderr
    rows = table.read().to_pylist()
    keys = [row["key"] for row in rows]
    assert len(keys) == 10 == len(set(keys))
    assert set(keys) == {spec.key for spec in load_study(study_path).runs}


def test_a_killed_worker_loses_no_run(tmp_path: Path, write_study: Callable[[str], Path]) -> None:
    """Through --scheduler: the scheduler re-runs a dead worker's task on another worker."""
    study = load_study(write_study(SLOW))
    table = ResultsTable(tmp_path / "out")
    with (
        LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=":0") as cluster,
        Client(cluster) as client,
    ):
        pids = list(client.run(os.getpid).values())
        killed: list[int] = []

        def kill_one_worker() -> None:
            if not killed:
                os.kill(pids[0], signal.SIGKILL)
                killed.append(pids[0])

        result = run_sweep(
            study.runs, table, scheduler=cluster.scheduler_address, on_row=kill_one_worker
        )
    assert killed
    assert result.written == 10
    keys = [row["key"] for row in table.read().to_pylist()]
    assert len(keys) == 10 == len(set(keys))


def test_a_run_that_raises_stops_the_sweep_naming_it(
    tmp_path: Path, write_study: Callable[[str], Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    """In-process workers, so that the run can be made to fail; the others' rows stay."""
    study = load_study(write_study(SLOW.replace("seeds: 10", "seeds: 3")))
    bad = study.runs[1]

    def execute(spec: RunSpec) -> dict[str, Any]:
        if spec.key == bad.key:
            raise FloatingPointError("a planner bug")
        return runs.execute(spec)

    monkeypatch.setattr(engine, "execute", execute)
    table = ResultsTable(tmp_path / "out")
    with (
        LocalCluster(n_workers=1, processes=False, dashboard_address=":0") as cluster,
        pytest.raises(SweepRunError, match=f"run {bad.key} \\(paper-20-hotspots, pso, seed 1\\)"),
    ):
        run_sweep(study.runs, table, scheduler=cluster.scheduler_address)
    assert bad.key not in table.done_keys()


def test_workers_of_another_bee_gcs_are_refused(
    tmp_path: Path, write_study: Callable[[str], Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    """The run keys name this bee-gcs's version: rows from another one would be mislabelled."""
    study = load_study(write_study(SLOW))
    monkeypatch.setattr(engine, "worker_version", lambda: "0.0.1")
    table = ResultsTable(tmp_path / "out")
    with (
        LocalCluster(n_workers=1, processes=False, dashboard_address=":0") as cluster,
        pytest.raises(InputError, match=r"workers run another bee-gcs \(.* has 0\.0\.1, this is"),
    ):
        run_sweep(study.runs, table, scheduler=cluster.scheduler_address)
    assert not table.done_keys()
