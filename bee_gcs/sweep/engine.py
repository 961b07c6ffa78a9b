"""Running a study on dask.distributed: a LocalCluster of this machine, or an existing scheduler.

Both go through the same client: runs are submitted as tasks, and each row is
written to the results table by this process as its task finishes. A worker
that dies has its task re-run elsewhere by the scheduler (up to its
`allowed-failures`); a sweep that dies is continued with `--resume`, which
skips every run whose row is written.
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

from bee_gcs import __version__
from bee_gcs.errors import InputError, SweepRunError
from bee_gcs.sweep.runs import RunSpec, execute
from bee_gcs.sweep.study import Study
from bee_gcs.sweep.table import ResultsTable

log = logging.getLogger(__name__)

# Seconds to wait for an external scheduler to answer.
_CONNECT_TIMEOUT_S = 30.0


@dataclass(frozen=True)
class SweepPlan:
    """What a sweep will do: every run, the ones already written, the ones to run."""

    total: int
    done: int
    todo: tuple[RunSpec, ...]


def plan(study: Study, table: ResultsTable, *, resume: bool) -> SweepPlan:
    """The runs left to do; InputError if the folder has results and `resume` is off."""
    written = table.done_keys()
    if written and not resume:
        raise InputError(
            f"{table.out_dir}: holds {len(written)} runs already; add --resume to continue"
            " that sweep, or give another --out"
        )
    todo = tuple(spec for spec in study.runs if spec.key not in written)
    return SweepPlan(total=len(study.runs), done=len(study.runs) - len(todo), todo=todo)


@dataclass(frozen=True)
class SweepResult:
    written: int  # rows written
    running_s: float  # from the cluster being ready to the last row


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
    on_row: Callable[[], None] = lambda: None,
) -> SweepResult:
    """Run `todo` and write each row as it finishes."""
    if not todo:
        return SweepResult(0, 0.0)
    from distributed import as_completed

    written = 0
    with open_client(workers=workers, scheduler=scheduler) as client:
        started = time.perf_counter()
        futures = client.map(  # type: ignore[attr-defined]
            execute, list(todo), key=[_task_key(spec) for spec in todo]
        )
        by_key = {_task_key(spec): spec for spec in todo}
        for future in as_completed(futures):  # type: ignore[no-untyped-call]
            try:
                row = future.result()
            except Exception as exc:  # anything a worker raised, or its import failing there
                spec = by_key[future.key]
                what = f"{spec.mission.name}, {spec.algorithm}, seed {spec.seed}"
                raise SweepRunError(spec.key, what, f"{type(exc).__name__}: {exc}") from exc
            table.write(row)
            future.release()
            written += 1
            on_row()
        return SweepResult(written, time.perf_counter() - started)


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
