"""A sweep killed mid-way loses nothing: --resume runs only what is missing, once."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
from distributed import Client, LocalCluster

from bee_gcs.cli import main
from bee_gcs.errors import InputError
from bee_gcs.sweep import engine, runs
from bee_gcs.sweep.engine import run_sweep
from bee_gcs.sweep.report import write_report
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


@pytest.mark.timeout(480)  # its own deadlines pass the suite's 120 s default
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


def test_a_run_that_raises_is_a_row_with_its_error_and_the_sweep_goes_on(
    tmp_path: Path, write_study: Callable[[str], Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    """In-process workers, so that the run can be made to fail; the others' rows are written."""
    study = load_study(write_study(SLOW.replace("seeds: 10", "seeds: 3")))
    bad = study.runs[1]

    def execute(spec: RunSpec) -> dict[str, Any]:
        if spec.key == bad.key:
            raise FloatingPointError("a planner bug")
        return runs.execute(spec)

    monkeypatch.setattr(engine, "execute", execute)
    table = ResultsTable(tmp_path / "out")
    with LocalCluster(n_workers=1, processes=False, dashboard_address=":0") as cluster:
        result = run_sweep(study.runs, table, scheduler=cluster.scheduler_address)
    assert result.written == 3
    assert result.failed == (
        f"{bad.key} (paper-20-hotspots, pso, seed 1): FloatingPointError: a planner bug",
    )
    rows = {row["key"]: row for row in table.read().to_pylist()}
    assert rows[bad.key]["status"] == "failed"
    assert rows[bad.key]["error"] == "FloatingPointError: a planner bug"
    assert rows[bad.key]["covered"] is None
    assert [rows[s.key]["status"] for s in study.runs if s.key != bad.key] == ["ok", "ok"]
    summary = write_report(table.read(), tmp_path / "out").read_text()
    assert "| failed |" in summary
    assert "## Failed runs (1, 0 timed out)" in summary
    assert f"| {bad.key} | paper-20-hotspots | pso | 1 | failed | FloatingPointError" in summary


def test_a_run_past_its_timeout_is_a_timeout_row_and_the_others_finish(
    tmp_path: Path, write_study: Callable[[str], Path], capsys: pytest.CaptureFixture[str]
) -> None:
    """A real run through the CLI: pso's 400 steps cannot fit in 1 ms, so every run times out."""
    study_path = write_study(
        SLOW.replace("seeds: 10", "seeds: 2").replace(
            "  limits.max_steps: 400\n", "  limits.max_steps: 400\nrun_timeout_s: 0.001\n"
        )
    )
    out = tmp_path / "out"
    assert main(["sweep", str(study_path), "--out", str(out), "--workers", "1"]) == 1
    err = capsys.readouterr().err
    assert "2 of 2 runs failed (2 timed out)" in err
    rows = ResultsTable(out).read().to_pylist()
    assert [r["status"] for r in rows] == ["timeout", "timeout"]
    assert all(r["error"].startswith("timed out after ") for r in rows)
    assert "## Failed runs (2, 2 timed out)" in (out / "report" / "summary.md").read_text()


def test_a_run_stuck_inside_one_step_is_given_up_and_its_worker_restarted(
    tmp_path: Path, write_study: Callable[[str], Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    """A step that never returns cannot check its own deadline: the sweep gives the run up."""
    study = load_study(write_study(SLOW.replace("seeds: 10", "seeds: 2")))
    stuck = replace(study.runs[0], timeout_s=0.5)
    stuck_key = stuck.key

    def execute(spec: RunSpec) -> dict[str, Any]:
        if spec.key == stuck_key:  # as a planner caught in an endless loop
            time.sleep(3600)
        return runs.execute(spec)

    monkeypatch.setattr(engine, "execute", execute)  # a closure: pickled to the worker by value
    monkeypatch.setattr(engine, "_STUCK_GRACE_S", 0.5)
    table = ResultsTable(tmp_path / "out")
    with LocalCluster(n_workers=1, threads_per_worker=1, dashboard_address=":0") as cluster:
        result = run_sweep([stuck, study.runs[1]], table, scheduler=cluster.scheduler_address)
    assert result.timed_out == 1
    rows = {row["key"]: row for row in table.read().to_pylist()}
    assert rows[stuck_key]["status"] == "timeout"
    assert rows[stuck_key]["error"] == "stuck in one planning step for over 2 s"
    assert rows[study.runs[1].key]["status"] == "ok"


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


def test_resume_redoes_bad_files_and_failed_runs_and_clears_leftovers(
    tmp_path: Path, write_study: Callable[[str], Path], capsys: pytest.CaptureFixture[str]
) -> None:
    study_path = write_study(SLOW.replace("seeds: 10", "seeds: 4").replace("400", "40"))
    study = load_study(study_path)
    out = tmp_path / "out"
    table = ResultsTable(out)
    first, second, third, fourth = study.runs
    table.write(runs.execute(first))  # trusted
    table.write(runs.failure_row(second, "failed", "RuntimeError: fixed since", 0.1))
    table.write(runs.execute(third))
    truncated = table.runs_dir / f"{third.key}.parquet"
    truncated.rename(table.runs_dir / f"{fourth.key}.parquet")  # run 3's row under run 4's name
    truncated.write_bytes((table.runs_dir / f"{first.key}.parquet").read_bytes()[:100])
    leftover = table.runs_dir / f".{third.key}.parquet.4242.tmp"
    leftover.write_bytes(b"half a file")

    command = ["sweep", str(study_path), "--out", str(out), "--workers", "1", "--resume"]
    assert main(command) == 0
    err = capsys.readouterr().err
    assert "4 runs, 1 done, 3 to run (1 failed before, run again)" in err
    assert "3 bad or partial files" in err
    assert not leftover.exists()
    rows = {row["key"]: row for row in table.read().to_pylist()}
    assert set(rows) == {spec.key for spec in study.runs}
    assert all(row["status"] == "ok" for row in rows.values())
    assert rows[fourth.key]["seed"] == fourth.seed


def test_report_skips_an_unreadable_row_file(
    tmp_path: Path, write_study: Callable[[str], Path], caplog: pytest.LogCaptureFixture
) -> None:
    study = load_study(write_study(SLOW.replace("seeds: 10", "seeds: 1").replace("400", "40")))
    table = ResultsTable(tmp_path / "out")
    table.write(runs.execute(study.runs[0]))
    (table.runs_dir / "0123456789abcdef0123.parquet").write_bytes(b"not parquet")
    assert len(table.read()) == 1
    assert "0123456789abcdef0123.parquet: not a readable row, skipped" in caplog.text


def test_progress_and_closing_line_count_runs_per_second_alike(
    tmp_path: Path, write_study: Callable[[str], Path], capsys: pytest.CaptureFixture[str]
) -> None:
    """Both from the cluster being ready: its start-up is in neither."""
    study_path = write_study(SLOW)
    assert main(["sweep", str(study_path), "--out", str(tmp_path / "out"), "--workers", "1"]) == 0
    captured = capsys.readouterr()
    last_progress = re.findall(r"10/10 runs, ([0-9.]+) runs/s", captured.err)
    closing = re.search(r"ran 10 runs in [0-9.]+ s \(([0-9.]+) runs/s", captured.out)
    assert last_progress and closing, (captured.err, captured.out)
    assert float(last_progress[-1]) == pytest.approx(float(closing.group(1)), rel=0.1)
