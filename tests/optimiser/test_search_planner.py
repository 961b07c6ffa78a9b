"""Planners never read the truth (structurally), and the default searches well."""

from __future__ import annotations

import ast
import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import bee_gcs.optimiser
from bee_gcs.coverage import CoverageState
from bee_gcs.found import FoundState
from bee_gcs.mission import Grid, Hotspot, Mission, Sensing, Vehicles
from bee_gcs.optimiser import ALGORITHMS, DEFAULT_ALGORITHM, Planner, make_planner
from bee_gcs.simulate import run_once
from bee_gcs.truth import Truth


def _mission(sigma_m: float = 30.0, p_detect: float = 1.0) -> Mission:
    spots = [(8.0, 30.0), (25.0, 12.0), (40.0, 40.0), (15.0, 45.0), (44.0, 8.0)]
    return Mission(
        name="search",
        path="<test>",
        grid=Grid(50, 50, cell_m=10.0),
        start=(25.0, 0.0),
        hotspots=tuple(Hotspot(x, y, sigma_m=sigma_m) for x, y in spots),
        vehicles=Vehicles(count=3),
        cover_radius=3.0,
        sensing=Sensing(p_detect=p_detect),
    )


def _reachable(obj: Any, seen: set[int] | None = None, depth: int = 0) -> list[Any]:
    """Every object reachable from `obj` through attributes, dataclass fields and containers."""
    seen = set() if seen is None else seen
    if id(obj) in seen or depth > 12:
        return []
    seen.add(id(obj))
    out = [obj]
    if isinstance(obj, np.ndarray | str | bytes | int | float | bool | type(None)):
        return out
    if isinstance(obj, dict):
        children: list[Any] = [*obj.keys(), *obj.values()]
    elif isinstance(obj, list | tuple | set | frozenset):
        children = list(obj)
    elif dataclasses.is_dataclass(obj):
        children = [getattr(obj, f.name) for f in dataclasses.fields(obj)]
    elif hasattr(obj, "__dict__") and not isinstance(obj, type):
        children = list(vars(obj).values())
    else:
        children = []
    for child in children:
        out.extend(_reachable(child, seen, depth + 1))
    return out


class _Spy:
    """Wraps a planner and records everything it is handed and holds."""

    def __init__(self, inner: Planner) -> None:
        self.inner = inner
        self.name = inner.name
        self.handed: list[Any] = []

    def step(self, positions: Any, coverage: CoverageState, active: Any) -> Any:
        self.handed.extend(_reachable((positions, coverage, active)))
        self.handed.extend(_reachable(self.inner))
        return self.inner.step(positions, coverage, active)


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_no_planner_is_ever_handed_or_holds_the_truth(algorithm: str) -> None:
    mission = _mission()
    spy = _Spy(make_planner(algorithm, mission, np.random.default_rng(0)))
    run = run_once(mission, seed=0, planner=spy, max_steps=40)
    assert run.found is not None
    leaked = [o for o in spy.handed if isinstance(o, Truth | FoundState)]
    assert not leaked
    truth_xy = run.found.truth.xy
    arrays = [o for o in spy.handed if isinstance(o, np.ndarray) and o.shape == truth_xy.shape]
    assert not any(np.array_equal(a, truth_xy) for a in arrays)


def test_no_optimiser_module_imports_the_truth() -> None:
    root = Path(bee_gcs.optimiser.__file__).parent
    for path in root.glob("*.py"):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            names = (
                [a.name for a in node.names]
                if isinstance(node, ast.Import)
                else [node.module or ""]
                if isinstance(node, ast.ImportFrom)
                else []
            )
            for name in names:
                assert name not in {"bee_gcs.truth", "bee_gcs.found", "bee_gcs.simulate"}, path


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_until_the_first_detection_the_truth_changes_nothing(algorithm: str) -> None:
    mission = _mission()
    listed = np.array([[h.x, h.y] for h in mission.hotspots])
    truths = [
        Truth(listed + offset, np.ones(5), np.arange(5, dtype=np.int64))
        for offset in (np.array([4.0, 4.0]), np.array([-4.0, 3.0]))
    ]
    runs = [run_once(mission, seed=3, algorithm=algorithm, truth=t, max_steps=60) for t in truths]
    firsts = [
        int(r.found.found_step[r.found.found].min())
        for r in runs
        if r.found is not None and r.found.found.any()
    ]
    first = min(firsts, default=60)
    np.testing.assert_array_equal(runs[0].tracks_xy[: first + 1], runs[1].tracks_xy[: first + 1])


@pytest.mark.parametrize("sigma_m", [10.0, 30.0])
def test_the_default_places_every_true_hotspot(sigma_m: float) -> None:
    for seed in range(3):
        run = run_once(_mission(sigma_m, p_detect=0.8), seed=seed, max_steps=400)
        assert run.found is not None and run.found.all_placed, seed


def test_abc_search_is_the_default_and_is_abc_levy_assign_on_exact_missions() -> None:
    assert DEFAULT_ALGORITHM == "abc-search"
    mission = _mission(sigma_m=0.0)
    a = run_once(mission, seed=2, algorithm="abc-search")
    b = run_once(mission, seed=2, algorithm="abc-levy-assign")
    assert a.found is None and a.metrics == b.metrics
    np.testing.assert_array_equal(a.tracks_xy, b.tracks_xy)
