"""`bee-gcs sweep`: the arguments, the progress bar and the report step. cli.py dispatches here."""

from __future__ import annotations

import argparse
import logging
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from bee_gcs.display import stderr_console
from bee_gcs.errors import EXIT_FAILED, EXIT_OK, InputError
from bee_gcs.output_paths import check_output_dir
from bee_gcs.sweep.engine import local_workers, plan, run_sweep
from bee_gcs.sweep.report import write_report
from bee_gcs.sweep.study import load_study
from bee_gcs.sweep.table import ResultsTable


def add_parser(sub: argparse._SubParsersAction[Any]) -> None:
    """The `sweep` subcommand's arguments."""
    sweep = sub.add_parser(
        "sweep",
        help="run a study: many seeded simulations on all cores or a Dask cluster",
        description=(
            "Run every (mission, algorithm, parameters, seed) of a study file on a local Dask"
            " cluster, or on an existing scheduler, into a Parquet results table and a report."
        ),
    )
    sweep.add_argument("study", type=Path, nargs="?", metavar="STUDY.yaml")
    sweep.add_argument("--out", type=Path, metavar="DIR", help="default: sweeps/<study name>")
    sweep.add_argument(
        "--workers", type=_positive, metavar="N", help="local worker processes (default: all cores)"
    )
    sweep.add_argument(
        "--scheduler", metavar="tcp://HOST:8786", help="an existing dask.distributed scheduler"
    )
    sweep.add_argument("--resume", action="store_true", help="skip runs already in DIR")
    sweep.add_argument(
        "--report", type=Path, metavar="DIR", help="only write the report of DIR's results"
    )


def _positive(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number (got {text!r})") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1 (got {value})")
    return value


def run(args: argparse.Namespace) -> int:
    """Validate the study, run what is left of it, write the report. Returns the exit code."""
    if args.out is not None:
        check_output_dir("--out", args.out)
    if args.report is not None:
        check_output_dir("--report", args.report)
        if args.study is not None:
            raise InputError("give STUDY.yaml to run a sweep, or --report DIR, not both")
        summary = write_report(ResultsTable(args.report).read(), args.report)
        print(f"report: {summary}")
        return 0
    if args.study is None:
        raise InputError("sweep: give STUDY.yaml (or --report DIR)")
    if args.workers is not None and args.scheduler is not None:
        raise InputError("--workers is for the local cluster; an external one has its own")
    study = load_study(args.study)
    _quiet_dask()
    out = args.out or Path("sweeps") / study.name
    if args.out is None:
        check_output_dir("--out (default)", out)
    table = ResultsTable(out)
    todo = plan(study, table, resume=args.resume)
    n = local_workers(args.workers)
    where = args.scheduler or f"a local cluster of {n} worker process{'es' if n > 1 else ''}"
    again = f" ({todo.redo_failed} failed before, run again)" if todo.redo_failed else ""
    print(
        f"study {study.name}: {todo.total} runs, {todo.done} done, {len(todo.todo)} to run{again}"
        f" on {where}",
        file=sys.stderr,
    )
    if todo.removed:
        print(
            f"{todo.removed} bad or partial files in {table.runs_dir} removed (their runs are"
            " run again)",
            file=sys.stderr,
        )
    with _progress(len(todo.todo)) as bar:
        result = run_sweep(
            todo.todo,
            table,
            workers=args.workers,
            scheduler=args.scheduler,
            on_ready=bar.start,
            on_row=bar.advance,
        )
    rate = result.written / result.running_s if result.running_s > 0 else 0.0
    print(
        f"ran {result.written} runs in {result.running_s:.1f} s ({rate:.2f} runs/s, the"
        f" cluster's start-up not counted); results in {table.runs_dir}"
    )
    for line in result.failed:
        print(f"run {line}", file=sys.stderr)
    if result.failed:
        print(
            f"{len(result.failed)} of {result.written} runs failed ({result.timed_out} timed"
            " out): each is a row with its error, listed in the report; --resume runs them again",
            file=sys.stderr,
        )
    keys = {spec.key for spec in study.runs}
    others = len(table.done_keys() - keys)
    if others:
        print(
            f"{others} rows in {table.runs_dir} are not runs of this study (an earlier version"
            " of it?): kept, and left out of the report",
            file=sys.stderr,
        )
    print(f"report: {write_report(table.read(keys), out)}")
    return EXIT_FAILED if result.failed else EXIT_OK


def _quiet_dask() -> None:
    """dask's own INFO lines (scheduler and worker start-up) would bury the progress.

    distributed gives its loggers their own levels when it is imported, so each
    is set, not just the parent.
    """
    import distributed  # noqa: F401  (creates and configures its loggers)

    for name in list(logging.root.manager.loggerDict):
        if name == "distributed" or name.startswith("distributed."):
            logging.getLogger(name).setLevel(logging.WARNING)


class _Progress:
    """Runs done, runs/s and ETA, counted from the cluster being ready, as the closing line."""

    def __init__(self, total: int, progress: Any, task: Any, console: Any) -> None:
        self._total = total
        self._progress = progress
        self._task = task
        self._console = console
        self._started = time.perf_counter()
        self._done = 0

    def start(self) -> None:
        self._started = time.perf_counter()
        self._progress.start_task(self._task)

    def advance(self) -> None:
        self._done += 1
        rate = self._done / max(time.perf_counter() - self._started, 1e-9)
        self._progress.update(self._task, advance=1, rate=f"{rate:.2f}")
        done, total = self._done, self._total
        if (
            not self._console.is_terminal
            and total
            and done * 10 // total > (done - 1) * 10 // total
        ):
            left = (total - done) / rate
            print(f"{done}/{total} runs, {rate:.2f} runs/s, ETA {left:.0f} s", file=sys.stderr)


@contextmanager
def _progress(total: int) -> Iterator[_Progress]:
    """A live bar on a terminal, a line per tenth otherwise."""
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TaskProgressColumn,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    console = stderr_console()  # the log handler's: log lines scroll above the bar
    with Progress(
        TextColumn("runs"),
        BarColumn(),
        MofNCompleteColumn(),
        TaskProgressColumn(),
        TextColumn("{task.fields[rate]} runs/s"),
        TimeElapsedColumn(),
        TextColumn("ETA"),
        TimeRemainingColumn(),
        console=console,
        disable=not console.is_terminal,
    ) as progress:
        # Not started until the cluster is: its start-up is no part of the rate.
        task = progress.add_task("runs", total=total, rate="-", start=False)
        yield _Progress(total, progress, task, console)
