"""One run of a sweep: its specification, its key, and `execute(spec) -> row` (run on a worker).

A run that raises or outlives its timeout is a row too: its identifiers, its
`status` and its `error`, and no metrics.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from bee_gcs import __version__
from bee_gcs.errors import RunTimeoutError
from bee_gcs.metrics import dumps
from bee_gcs.mission import Mission
from bee_gcs.simulate import run_once
from bee_gcs.sweep.table import FAILED, OK, TIMEOUT

PARAM_PREFIX = "param."


@dataclass(frozen=True)
class RunSpec:
    """Everything a worker needs: the mission value travels, not its file."""

    key: str
    study: str
    source: str  # the mission file as the study names it, or the family
    layout: int | None  # a generated mission's layout seed
    mission: Mission  # with the study's parameters applied
    algorithm: str
    parameters: tuple[tuple[str, Any], ...]  # (path, value), the study's `set` included
    seed: int
    keep_visits: bool = False
    timeout_s: float | None = None  # wall seconds the run may take on its worker

    def describe(self) -> str:
        return f"{self.mission.name}, {self.algorithm}, seed {self.seed}"


def mission_content(mission: Mission) -> dict[str, Any]:
    """The mission as plain values, without where it was read from."""
    return {
        f.name: _plain(getattr(mission, f.name))
        for f in dataclasses.fields(mission)
        if f.name not in ("path", "locations")
    }


def _plain(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    return value


def run_key(
    mission: Mission, algorithm: str, parameters: tuple[tuple[str, Any], ...], seed: int
) -> str:
    """sha256 of (mission content, algorithm, parameters, seed, bee-gcs version), 20 hex digits."""
    text = json.dumps(
        {
            "mission": mission_content(mission),
            "algorithm": algorithm,
            "parameters": [[k, v] for k, v in parameters],
            "seed": seed,
            "version": __version__,
        },
        sort_keys=True,
        separators=(",", ":"),
    )
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def execute(spec: RunSpec) -> dict[str, Any]:
    """Fly the run and return its row: identifiers, parameters, every metric, the run's JSON.

    A run that raises, or is still flying at its timeout (checked every planning
    step), returns its failure row instead.
    """
    started = time.perf_counter()
    stop_at = None if spec.timeout_s is None else time.monotonic() + spec.timeout_s
    try:
        run = run_once(spec.mission, seed=spec.seed, algorithm=spec.algorithm, stop_at=stop_at)
    except RunTimeoutError as exc:
        return failure_row(spec, TIMEOUT, str(exc), time.perf_counter() - started)
    except Exception as exc:  # a planner's bug fails its run, not the study
        return failure_row(
            spec, FAILED, f"{type(exc).__name__}: {exc}", time.perf_counter() - started
        )
    metrics = run.metrics.to_json()
    row = _identity(spec)
    row["status"] = OK
    for name, value in metrics.items():  # the contract's keys, then what a run adds
        if name != "seed":
            row[name] = json.dumps(value) if isinstance(value, dict) else value
    row["metrics_json"] = dumps(metrics)
    if spec.keep_visits:
        row["grid_x"], row["grid_y"] = run.coverage.grid_shape
        row["visits"] = np.asarray(run.coverage.visits, dtype=np.int32).ravel()
    row["run_s"] = time.perf_counter() - started
    return row


def failure_row(spec: RunSpec, status: str, error: str, run_s: float | None) -> dict[str, Any]:
    """The row of a run that failed (`status` FAILED or TIMEOUT): who it was and why."""
    row = _identity(spec)
    row["status"] = status
    row["error"] = error
    row["run_s"] = run_s
    return row


def _identity(spec: RunSpec) -> dict[str, Any]:
    row: dict[str, Any] = {
        "key": spec.key,
        "study": spec.study,
        "mission": spec.mission.name,
        "source": spec.source,
        "layout": spec.layout,
        "algorithm": spec.algorithm,
        "seed": spec.seed,
        "bee_gcs_version": __version__,
    }
    for path, value in spec.parameters:
        row[PARAM_PREFIX + path] = _column_value(value)
    return row


def _column_value(value: Any) -> Any:
    """Numbers as floats, so that 1 and 1.5 share a column; anything else as its JSON."""
    if isinstance(value, bool) or value is None:
        return json.dumps(value)
    if isinstance(value, int | float):
        return float(value)
    return value if isinstance(value, str) else json.dumps(value)
