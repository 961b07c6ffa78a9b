"""Running a study on dask.distributed: a LocalCluster of this machine, or an existing scheduler.

Both go through the same client: runs are submitted as tasks, and each row is
written to the results table by this process as its task finishes. A worker
that dies has its task re-run elsewhere by the scheduler (up to its
`allowed-failures`); a sweep that dies is continued with `--resume`, which
skips every run whose row is written and checks out.

A run that fails is a row with its error and the sweep goes on. A run's
timeout is checked on its worker every planning step; one stuck inside a step
past twice its timeout (and a grace) is given up from here: its row says so and
its worker is restarted, since a running task cannot be interrupted.
"""

from __future__ import annotations

import logging
import math
import os
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

from bee_gcs import __version__
from bee_gcs.errors import InputError
from bee_gcs.sweep.runs import RunSpec, execute, failure_row
from bee_gcs.sweep.study import Study
from bee_gcs.sweep.table import FAILED, OK, TIMEOUT, ResultsTable

log = logging.getLogger(__name__)

# Seconds to wait for an external scheduler to answer.
_CONNECT_TIMEOUT_S = 30.0
# How often the sweep looks at what its workers are running, for stuck runs.
_POLL_S = 1.0
# A run stuck in one step is given up at 2 x its timeout plus this.
_STUCK_GRACE_S = 30.0


@dataclass(frozen=True)
class SweepPlan:
    """What a sweep will do: every run, the ones already written, the ones to run."""

    total: int
    done: int
    todo: tuple[RunSpec, ...]
    redo_failed: int = 0  # failed or timed-out rows run again
    removed: int = 0  # bad row files and leftover temporary files cleared


def plan(study: Study, table: ResultsTable, *, resume: bool) -> SweepPlan:
    """The runs left to do; InputError if the folder has results and `resume` is off.

    With `resume`, every row file is checked first (`ResultsTable.audit`).
    """
    if not resume:
        written = table.done_keys()
        if written:
            raise InputError(
                f"{table.out_dir}: holds {len(written)} runs already; add --resume to continue"
                " that sweep, or give another --out"
            )
    audit = table.audit()
    todo = tuple(spec for spec in study.runs if spec.key not in audit.trusted)
    return SweepPlan(
        total=len(study.runs),
        done=len(study.runs) - len(todo),
        todo=todo,
        redo_failed=sum(spec.key in audit.to_redo for spec in todo),
        removed=audit.removed_bad + audit.removed_partial,
    )


@dataclass(frozen=True)
class SweepResult:
    written: int  # rows written, failed runs included
    running_s: float  # from the cluster being ready to the last row
    failed: tuple[str, ...] = ()  # "key (what): error" of each run that failed or timed out
    timed_out: int = 0


def local_workers(workers: int | None) -> int:
    """Worker processes of a LocalCluster: as asked, else one per core."""
    return workers or os.cpu_count() or 1


@contextmanager
def open_client(*, workers: int | None, scheduler: str | None) -> Iterator[object]:
    """A dask client: on `scheduler` if given, else on a LocalCluster of `workers` processes."""
    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=_CONNECT_TIMEOUT_S)  # type: ignore[no-untyped-call]
        except OSError as exc:
            raise InputError(f"--scheduler {scheduler}: cannot connect ({exc})") from exc
        with client:
            _check_workers(client, scheduler)
            yield client
        return
    n = local_workers(workers)
    # One thread a worker: the planners are numpy on small arrays and hold the GIL.
    with (
        LocalCluster(  # type: ignore[no-untyped-call]
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            dashboard_address="127.0.0.1:0",  # loopback, any free port: sweeps must not collide
            silence_logs=logging.WARNING,
        ) as cluster,
        Client(cluster) as client,  # type: ignore[no-untyped-call]
    ):
        yield client


def run_sweep(
    todo: Sequence[RunSpec],
    table: ResultsTable,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    on_ready: Callable[[], None] = lambda: None,
    on_row: Callable[[], None] = lambda: None,
) -> SweepResult:
    """Run `todo` and write each row as it finishes; a failed run's row records why."""
    if not todo:
        return SweepResult(0, 0.0)
    from distributed import wait

    with open_client(workers=workers, scheduler=scheduler) as client:
        on_ready()
        started = time.perf_counter()
        futures = client.map(  # type: ignore[attr-defined]
            execute, list(todo), key=[_task_key(spec) for spec in todo]
        )
        by_key = {_task_key(spec): spec for spec in todo}
        pending = set(futures)
        watch = _StuckRuns(client)
        failed: list[str] = []
        timed_out = 0
        while pending:
            try:
                done, _ = wait(  # type: ignore[no-untyped-call]
                    list(pending), timeout=_POLL_S, return_when="FIRST_COMPLETED"
                )
            except TimeoutError:
                done = set()
            for future in done:
                row = _row_of(future, by_key[future.key])
                pending.discard(future)
                table.write(row)
                future.release()
                if row["status"] != OK:
                    failed.append(f"{row['key']} ({by_key[future.key].describe()}): {row['error']}")
                    timed_out += row["status"] == TIMEOUT
                on_row()
            for future in watch.stuck(pending, by_key):
                spec = by_key[future.key]
                limit = _stuck_limit_s(spec)
                row = failure_row(
                    spec, TIMEOUT, f"stuck in one planning step for over {limit:.0f} s", limit
                )
                pending.discard(future)
                table.write(row)
                failed.append(f"{row['key']} ({spec.describe()}): {row['error']}")
                timed_out += 1
                on_row()
        return SweepResult(
            written=len(futures),
            running_s=time.perf_counter() - started,
            failed=tuple(failed),
            timed_out=timed_out,
        )


def _row_of(future: Any, spec: RunSpec) -> dict[str, Any]:
    """The future's row, or a failure row for what raised outside the run itself."""
    try:
        row: dict[str, Any] = future.result()
    except Exception as exc:  # the task could not run there: import, unpickling, a killed worker
        return failure_row(spec, FAILED, f"{type(exc).__name__}: {exc}", None)
    return row


def _stuck_limit_s(spec: RunSpec) -> float:
    return math.inf if spec.timeout_s is None else 2.0 * spec.timeout_s + _STUCK_GRACE_S


class _StuckRuns:
    """Runs that have been processing on a worker past their limit (seen from the scheduler)."""

    def __init__(self, client: Any) -> None:
        self._client = client
        self._since: dict[str, float] = {}  # task key -> when first seen processing

    def stuck(self, pending: set[Any], by_key: Mapping[str, RunSpec]) -> list[Any]:
        """Give up every stuck run: cancel it and restart its worker; returns their futures."""
        now = time.monotonic()
        where = {key: worker for worker, keys in self._client.processing().items() for key in keys}
        out = []
        for future in pending:
            worker = where.get(future.key)
            if worker is None:
                continue
            since = self._since.setdefault(future.key, now)
            if now - since > _stuck_limit_s(by_key[future.key]):
                log.warning("run %s: stuck on %s, restarting that worker", future.key, worker)
                future.cancel()
                self._client.restart_workers([worker], raise_for_error=False)
                out.append(future)
        return out


def worker_version() -> str:
    """The bee-gcs a worker runs (called there by `_check_workers`)."""
    return __version__


def _check_workers(client: Any, scheduler: str) -> None:
    """Every worker of an external cluster runs this bee-gcs: the run keys name its version."""
    try:
        versions: dict[str, str] = client.run(worker_version)
    except Exception as exc:  # a worker without bee_gcs cannot even unpickle the call
        raise InputError(
            f"--scheduler {scheduler}: a worker cannot run bee-gcs ({type(exc).__name__}: {exc});"
            " install the same bee-gcs in every worker's Python"
        ) from exc
    other = {address: v for address, v in versions.items() if v != __version__}
    if other:
        shown = ", ".join(f"{a} has {v}" for a, v in sorted(other.items()))
        raise InputError(
            f"--scheduler {scheduler}: workers run another bee-gcs ({shown}, this is {__version__})"
        )


def _task_key(spec: RunSpec) -> str:
    """The dask task of a run, named by the run's key: a resubmitted run is the same task."""
    return f"bee-gcs-run-{spec.key}"
