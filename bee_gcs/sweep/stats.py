"""Summaries of a results table: runs grouped by what was varied, medians with their spread.

Pure and deterministic: the bootstrap draws from a fixed seed, so the same
table gives the same report.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from bee_gcs.sweep.runs import PARAM_PREFIX

BOOTSTRAP_RESAMPLES = 2000
BOOTSTRAP_SEED = 0
CI_LEVEL = 0.95


@dataclass(frozen=True)
class Spread:
    """Median of the completed runs' steps, its inter-quartile range and bootstrap CI."""

    median: float
    q1: float
    q3: float
    ci_low: float
    ci_high: float


@dataclass(frozen=True)
class Group:
    """The runs of one (missions, algorithm, parameter values); *completed*: reached the metric."""

    source: str  # the family, or the mission's name
    algorithm: str
    values: tuple[tuple[str, Any], ...]  # (parameter path, value), in table order
    runs: int
    steps: tuple[int, ...]  # of the completed runs, sorted
    times_s: tuple[float, ...]  # of the completed runs
    spread: Spread | None  # None when no run completed
    failed: int = 0  # runs that raised or timed out (rows without metrics)

    @property
    def completed(self) -> int:
        return len(self.steps)

    def value(self, path: str) -> Any:
        return dict(self.values).get(path)


def spread(steps: Sequence[float]) -> Spread | None:
    """Median, quartiles and a percentile-bootstrap CI of the median."""
    if not steps:
        return None
    data = np.asarray(steps, dtype=np.float64)
    q1, med, q3 = np.percentile(data, [25, 50, 75])
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    draws = rng.choice(data, size=(BOOTSTRAP_RESAMPLES, data.size), replace=True)
    medians = np.median(draws, axis=1)
    tail = (1.0 - CI_LEVEL) / 2.0 * 100.0
    low, high = np.percentile(medians, [tail, 100.0 - tail])
    return Spread(float(med), float(q1), float(q3), float(low), float(high))


def source_of(row: Mapping[str, Any]) -> str:
    """A generated mission belongs to its family; a mission file is its mission's name."""
    return str(row["source"]) if row.get("layout") is not None else str(row["mission"])


def parameter_paths(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """The parameter paths that take more than one value in `rows`, in column order."""
    paths: dict[str, set[str]] = {}
    for row in rows:
        for column, value in row.items():
            if column.startswith(PARAM_PREFIX):
                paths.setdefault(column[len(PARAM_PREFIX) :], set()).add(repr(value))
    return [p for p, seen in paths.items() if len(seen) > 1]


COVER = "steps_to_cover_all"
# When hotspots are uncertain, covering the estimates is not the goal: placing a
# sensor at every real hotspot is (bee_gcs.found).
PLACE = "steps_to_place_all"


def metric_of(rows: Sequence[Mapping[str, Any]]) -> str:
    """The steps metric a table is summarised by: placing all, if any run searched."""
    return PLACE if any(r.get(PLACE) is not None for r in rows) else COVER


def groups(rows: Sequence[Mapping[str, Any]], metric: str = COVER) -> list[Group]:
    """One group per (source, algorithm, values of the varied parameters), in sorted order.

    `metric` is a `steps_to_X` column; its time is `time_to_X_s`.
    """
    varied = parameter_paths(rows)
    buckets: dict[tuple[Any, ...], list[Mapping[str, Any]]] = {}
    for row in rows:
        values = tuple((p, row.get(PARAM_PREFIX + p)) for p in varied)
        buckets.setdefault((source_of(row), row["algorithm"], values), []).append(row)
    ordered = sorted(buckets.items(), key=lambda item: _order(item[0]))
    out = []
    for (source, algorithm, values), members in ordered:
        ran = [r for r in members if not is_failure(r)]
        reached = [_reached(r, metric) for r in ran]
        done = [(s, t) for s, t in reached if s is not None]
        steps = tuple(sorted(int(s) for s, _ in done))
        out.append(
            Group(
                source=source,
                algorithm=algorithm,
                values=values,
                runs=len(members),
                steps=steps,
                times_s=tuple(float(t) for _, t in done),
                spread=spread(steps),
                failed=len(members) - len(ran),
            )
        )
    return out


def is_failure(row: Mapping[str, Any]) -> bool:
    """A row of a run that raised or timed out (rows from before statuses finished)."""
    return row.get("status") not in (None, "ok")


def _reached(row: Mapping[str, Any], metric: str) -> tuple[Any, Any]:
    """(steps, seconds) to `metric` in this run; a run that did not search placed by covering."""
    if metric == PLACE and PLACE not in json.loads(row["metrics_json"]):
        metric = COVER
    return row.get(metric), row.get("time" + metric[len("steps") :] + "_s")


def _order(key: tuple[Any, ...]) -> tuple[Any, ...]:
    source, algorithm, values = key
    return (source, algorithm, tuple(_sortable(v) for _, v in values))


def _sortable(value: Any) -> tuple[int, float, str]:
    if isinstance(value, float) and math.isfinite(value):
        return (0, value, "")
    return (1, 0.0, str(value))


def median_or_nan(values: Sequence[float]) -> float:
    return float(np.median(values)) if values else math.nan
