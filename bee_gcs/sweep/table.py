"""The results table: one Parquet file per finished run under OUT/runs/, read as one table.

Each run is written the moment it finishes, to a temporary name renamed into
place, so a killed sweep loses only the runs in flight and never leaves half a
file; the file name is the run's key, so a run done twice is still one row.
`pyarrow.dataset`, pandas and DuckDB all read the folder as one table.
"""

from __future__ import annotations

import os
from collections.abc import Collection, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from bee_gcs.errors import InputError

RUNS_DIR = "runs"
_SUFFIX = ".parquet"


class ResultsTable:
    """The runs of one sweep's output folder."""

    def __init__(self, out_dir: Path) -> None:
        self.out_dir = out_dir
        self.runs_dir = out_dir / RUNS_DIR

    def done_keys(self) -> set[str]:
        """Keys of the runs already written."""
        if not self.runs_dir.is_dir():
            return set()
        return {p.name[: -len(_SUFFIX)] for p in self.runs_dir.glob(f"*{_SUFFIX}")}

    def write(self, row: Mapping[str, Any]) -> None:
        """Write one run's row atomically; a 1-d numpy value becomes a list column."""
        self.runs_dir.mkdir(parents=True, exist_ok=True)
        final = self.runs_dir / f"{row['key']}{_SUFFIX}"
        partial = final.with_name(f".{final.name}.{os.getpid()}.tmp")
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

        InputError if there are none.
        """
        files = sorted(self.runs_dir.glob(f"*{_SUFFIX}")) if self.runs_dir.is_dir() else []
        if keys is not None:
            wanted = set(keys)
            files = [f for f in files if f.name[: -len(_SUFFIX)] in wanted]
        if not files:
            raise InputError(f"{self.out_dir}: no sweep results in {self.runs_dir}")
        tables = [pq.read_table(f) for f in files]
        table = pa.concat_tables(tables, promote_options="permissive")
        return table.sort_by("key")
