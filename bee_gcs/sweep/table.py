"""The results table: one Parquet file per finished run under OUT/runs/, read as one table.

Each run is written the moment it finishes, to a temporary name renamed into
place, so a killed sweep loses only the runs in flight and never leaves half a
file; the file name is the run's key, so a run done twice is still one row.
`pyarrow.dataset`, pandas and DuckDB all read the folder as one table.

A run that failed or timed out is a row too (`status`, `error`), so a study
goes on past it and its report counts it; `--resume` runs it again.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Collection, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from bee_gcs.errors import InputError

log = logging.getLogger(__name__)

RUNS_DIR = "runs"
_SUFFIX = ".parquet"
_PARTIAL = ".tmp"
# A row's status: the run finished (whatever its metrics say), raised, or ran out of time.
OK = "ok"
FAILED = "failed"
TIMEOUT = "timeout"
# Every row has these; a file without them is not a row this bee-gcs wrote.
_REQUIRED = ("key", "study", "mission", "algorithm", "seed", "bee_gcs_version")


@dataclass(frozen=True)
class Audit:
    """What `--resume` may trust in a results folder, and what it cleared away."""

    trusted: frozenset[str]  # keys of finished runs whose files check out
    to_redo: frozenset[str]  # keys of failed or timed-out runs: run again
    removed_bad: int  # files that are not a row of their key (removed)
    removed_partial: int  # temporary files a killed sweep left (removed)


class ResultsTable:
    """The runs of one sweep's output folder."""

    def __init__(self, out_dir: Path) -> None:
        self.out_dir = out_dir
        self.runs_dir = out_dir / RUNS_DIR

    def done_keys(self) -> set[str]:
        """Keys of the rows written (from the file names alone)."""
        return {_key_of(p) for p in self._files()}

    def audit(self) -> Audit:
        """Check every row file against its name and the schema; remove the bad and partial."""
        trusted: set[str] = set()
        to_redo: set[str] = set()
        bad = partial = 0
        if self.runs_dir.is_dir():
            for leftover in self.runs_dir.glob(f".*{_SUFFIX}.*{_PARTIAL}"):
                leftover.unlink(missing_ok=True)
                partial += 1
        for path in self._files():
            key = _key_of(path)
            status = _status_of(path, key)
            if status is None:
                log.warning("%s: not a row of run %s (unreadable or foreign): removed", path, key)
                path.unlink(missing_ok=True)
                bad += 1
            elif status == OK:
                trusted.add(key)
            else:
                to_redo.add(key)
        return Audit(frozenset(trusted), frozenset(to_redo), bad, partial)

    def write(self, row: Mapping[str, Any]) -> None:
        """Write one run's row atomically; a 1-d numpy value becomes a list column."""
        self.runs_dir.mkdir(parents=True, exist_ok=True)
        final = self.runs_dir / f"{row['key']}{_SUFFIX}"
        partial = final.with_name(f".{final.name}.{os.getpid()}{_PARTIAL}")
        plain = {k: v for k, v in row.items() if not isinstance(v, np.ndarray)}
        table = pa.Table.from_pylist([plain])
        for name, value in row.items():
            if isinstance(value, np.ndarray):
                # From the buffer: a visit grid as a Python list costs 15x more.
                kind = pa.list_(pa.from_numpy_dtype(value.dtype))
                table = table.append_column(name, pa.array([value], type=kind))
        pq.write_table(table, partial)
        os.replace(partial, final)

    def read(self, keys: Collection[str] | None = None) -> pa.Table:
        """The runs (those of `keys`, if given) as one table, sorted by key.

        A file that cannot be read is skipped with a warning; InputError if no row is left.
        """
        files = self._files()
        if keys is not None:
            wanted = set(keys)
            files = [f for f in files if _key_of(f) in wanted]
        tables = []
        for f in files:
            try:
                tables.append(pq.read_table(f))
            except (OSError, pa.ArrowException) as exc:
                log.warning("%s: not a readable row, skipped (%s)", f, exc)
        if not tables:
            raise InputError(f"{self.out_dir}: no sweep results in {self.runs_dir}")
        table = pa.concat_tables(tables, promote_options="permissive")
        return table.sort_by("key")

    def _files(self) -> list[Path]:
        if not self.runs_dir.is_dir():
            return []
        return sorted(p for p in self.runs_dir.glob(f"*{_SUFFIX}") if not p.name.startswith("."))


def _key_of(path: Path) -> str:
    return path.name[: -len(_SUFFIX)]


def _status_of(path: Path, key: str) -> str | None:
    """The row's status if `path` holds exactly one row of run `key`, else None."""
    try:
        names = pq.read_schema(path).names
        if any(column not in names for column in _REQUIRED):
            return None
        columns = ["key", "status"] if "status" in names else ["key"]
        rows = pq.read_table(path, columns=columns).to_pylist()
    except (OSError, pa.ArrowException):
        return None
    if len(rows) != 1 or rows[0]["key"] != key:
        return None
    # Rows written before runs could fail have no status: they finished.
    return str(rows[0].get("status") or OK)
