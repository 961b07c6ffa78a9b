"""Headless runs of a planner with ideal kinematics: a vehicle reaches its setpoint each step."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from bee_gcs import coverage as cov
from bee_gcs.metrics import RunMetrics, advance_tracks, initial_tracks, run_metrics
from bee_gcs.mission import Mission
from bee_gcs.optimiser import make_planner


@dataclass(frozen=True)
class SimulatedRun:
    metrics: RunMetrics
    coverage: cov.CoverageState
    tracks_xy: np.ndarray  # (steps + 1, n, 2) cells, the start included


def run_once(
    mission: Mission,
    *,
    seed: int,
    algorithm: str | None = None,
    levy_weight: float | None = None,
    params: Mapping[str, float] | None = None,
    max_steps: int | None = None,
) -> SimulatedRun:
    """Fly one seeded run until every hotspot is covered or the step cap is hit."""
    rng = np.random.default_rng(seed)
    planner = make_planner(
        algorithm or mission.algorithm.name, mission, rng, levy_weight=levy_weight, params=params
    )
    n = mission.vehicles.count
    positions = np.tile(np.asarray(mission.start, dtype=np.float64), (n, 1))
    active = np.ones(n, dtype=np.bool_)
    coverage = cov.for_mission(mission)
    # The launch point is shared in simulate, so separation is measured from the first step on.
    tracks = initial_tracks(n, positions)
    history = [positions]
    cap = max_steps if max_steps is not None else mission.limits.max_steps
    for step in range(1, cap + 1):
        setpoints = planner.step(positions, coverage, active)
        coverage = cov.advance(
            coverage, positions, setpoints, t_s=step * mission.step_period_s, step=step
        )
        tracks = advance_tracks(tracks, setpoints)
        positions = setpoints
        history.append(positions)
        if coverage.all_covered:
            break
    metrics = run_metrics(coverage, tracks, seed=seed, cell_m=mission.grid.cell_m)
    return SimulatedRun(metrics=metrics, coverage=coverage, tracks_xy=np.stack(history))


def run_many(
    mission: Mission,
    seeds: list[int],
    *,
    algorithm: str | None = None,
    levy_weight: float | None = None,
    on_run: Callable[[SimulatedRun], None] | None = None,
) -> list[SimulatedRun]:
    """Run every seed in turn."""
    runs = []
    for seed in seeds:
        run = run_once(mission, seed=seed, algorithm=algorithm, levy_weight=levy_weight)
        runs.append(run)
        if on_run is not None:
            on_run(run)
    return runs
