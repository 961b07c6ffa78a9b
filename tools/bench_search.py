"""Benchmark the search planners on uncertain estimates -> docs/BENCHMARKS_SEARCH.md.

The paper's setting (100 x 100 cells of 10 m, 20 hotspots, 5 vehicles from
(50, 0), cover radius 3, max step 5) on 10 seeded layouts x 10 seeds per
family. Layouts: uniform over the grid, weights 1-3, drawn from seeds 5000+
by this file only (the default planner was written against the paper mission
and the tests' 50 x 50 missions, never against these). Families:

  sigma0    exact estimates (no search: the default is abc-levy-assign)
  sigma10/30/60   every estimate off by N(0, sigma^2) per axis
  unlisted  sigma 30 m; 4 of the 20 true hotspots (20 %) are not in the list
  false     sigma 30 m; 20 estimates with p_exists 0.8 (about 4 are not real)
  noisy     sigma 30 m; p_detect 0.7

Each run stops when every true hotspot has a sensor or at the step cap.
Use `--family NAME` runs (each well under 3 minutes on 2 cores) and then
`--table` to merge them into the page; `--all` does both.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import multiprocessing
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bee_gcs import coverage as cov
from bee_gcs.coverage import CoverageState
from bee_gcs.mission import Grid, Hotspot, Mission, Sensing, Vehicles
from bee_gcs.optimiser import make_planner
from bee_gcs.optimiser.assign import AssignParams, AssignPlanner
from bee_gcs.simulate import run_once
from bee_gcs.truth import Truth, draw_truth, truth_rng

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "build" / "bench_search"
LAYOUT_SEED = 5000
LAYOUTS = 10
SEEDS = 10
CAP = 300
K = 20
FAMILIES = ("sigma0", "sigma10", "sigma30", "sigma60", "unlisted", "false", "noisy")
PLANNERS = ("abc-search", "colony-off", "greedy", "lawnmower", "abc-levy", "clairvoyant")


def _layout(i: int) -> tuple[FloatArray, FloatArray]:
    rng = np.random.default_rng(LAYOUT_SEED + i)
    return rng.uniform(0, 99, (K, 2)), rng.uniform(1.0, 3.0, K)


def _mission(hotspots: tuple[Hotspot, ...], p_detect: float = 1.0) -> Mission:
    return Mission(
        name="bench",
        path="<bench>",
        grid=Grid(100, 100, cell_m=10.0),
        start=(50.0, 0.0),
        hotspots=hotspots,
        vehicles=Vehicles(count=5),
        cover_radius=3.0,
        max_step=5.0,
        sensing=Sensing(p_detect=p_detect),
    )


def case(family: str, layout: int, seed: int) -> tuple[Mission, Truth | None]:
    """The mission and (for searching families) the truth of one run."""
    xy, w = _layout(layout)
    sigma = {"sigma0": 0.0, "sigma10": 10.0, "sigma60": 60.0}.get(family, 30.0)
    p_exists = 0.8 if family == "false" else 1.0
    listed = K - 4 if family == "unlisted" else K
    spots = tuple(
        Hotspot(float(x), float(y), float(wt), sigma_m=sigma, p_exists=p_exists)
        for (x, y), wt in zip(xy[:listed], w[:listed], strict=True)
    )
    mission = _mission(spots, p_detect=0.7 if family == "noisy" else 1.0)
    if family == "sigma0":
        return mission, None
    truth = draw_truth(mission, truth_rng(seed))
    if family == "unlisted":
        truth = Truth(
            np.vstack([truth.xy, xy[listed:]]),
            np.concatenate([truth.weight, w[listed:]]),
            np.concatenate([truth.estimate, np.full(K - listed, -1, dtype=np.int64)]),
        )
    return mission, truth


class Clairvoyant:
    """Bench-only bound: `abc-levy-assign` routed over the true positions (it holds the truth)."""

    name = "clairvoyant"

    def __init__(self, mission: Mission, truth: Truth, rng: np.random.Generator) -> None:
        true_mission = replace(
            mission, hotspots=tuple(Hotspot(float(x), float(y)) for x, y in truth.xy)
        )
        self._truth = truth
        self._inner = AssignPlanner(true_mission, rng, levy_weight=3.0, p=AssignParams())
        self._state = cov.for_mission(true_mission, searching=False)

    def step(self, positions: FloatArray, coverage: CoverageState, active: BoolArray) -> FloatArray:
        placed = np.zeros(self._truth.count, dtype=np.bool_)
        if coverage.search is not None:
            rows = coverage.search.row_detection & coverage.covered
            done = coverage.hotspots_xy[rows]
            if done.size:
                d = np.linalg.norm(self._truth.xy[:, None, :] - done[None, :, :], axis=2)
                placed = np.any(d < 1e-9, axis=1)
        return self._inner.step(positions, replace(self._state, covered=placed), active)


def one(job: tuple[str, str, int, int]) -> dict[str, Any]:
    family, planner, layout, seed = job
    mission, truth = case(family, layout, seed)
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    if planner == "clairvoyant":
        chosen = Clairvoyant(mission, truth if truth is not None else _listed(mission), rng)
    else:
        name = "abc-search" if planner == "colony-off" else planner
        params = {"colony": 0.0} if planner == "colony-off" else None
        chosen = make_planner(name, mission, rng, params=params)
    run = run_once(mission, seed=seed, truth=truth, planner=chosen, max_steps=CAP)
    out: dict[str, Any] = {"family": family, "planner": planner, "layout": layout, "seed": seed}
    out["wall_s"] = time.perf_counter() - t0
    period = mission.step_period_s
    if run.found is None:
        steps = run.metrics.steps_to_cover_all
        out.update(n_true=K, placed=run.metrics.covered, t_listed=_t(steps, period), found_at=[])
        return out
    f = run.found
    listed = f.truth.estimate >= 0
    all_listed = bool(np.all(f.placed[listed]))
    t_listed = float(np.max(f.placed_step[listed], initial=0)) * period if all_listed else None
    out.update(
        n_true=f.truth.count,
        placed=int(f.placed.sum()),
        t_listed=t_listed,
        found_at=[int(s) if ok else None for s, ok in zip(f.found_step, f.found, strict=True)],
        unlisted=[bool(e < 0) for e in f.truth.estimate],
    )
    return out


def _listed(mission: Mission) -> Truth:
    k = len(mission.hotspots)
    xy = np.array([[h.x, h.y] for h in mission.hotspots])
    return Truth(xy, np.ones(k), np.arange(k, dtype=np.int64))


def _t(steps: int | None, period: float) -> float | None:
    return None if steps is None else steps * period


def sweep_steps() -> int:
    """Steps the lawnmower takes to sweep 99 % of the area in this setting."""
    mission = _mission(tuple(Hotspot(float(x), 50.0, sigma_m=30.0) for x in (10, 90)))
    planner = make_planner("lawnmower", mission, np.random.default_rng(0))
    state = cov.for_mission(mission, searching=True)
    positions = np.tile(np.asarray(mission.start), (5, 1))
    active = np.ones(5, dtype=np.bool_)
    for step in range(1, CAP + 1):
        setpoints = planner.step(positions, state, active)
        state = cov.advance(state, positions, setpoints, t_s=step, step=step)
        positions = setpoints
        assert state.search is not None
        if state.search.swept_fraction >= 0.99:
            return step
    return CAP


def run_family(family: str, workers: int) -> None:
    jobs = [
        (family, p, layout, seed)
        for p in PLANNERS
        for layout in range(LAYOUTS)
        for seed in range(SEEDS)
    ]
    t0 = time.perf_counter()
    with multiprocessing.get_context("fork").Pool(workers) as pool:
        rows = pool.map(one, jobs, chunksize=4)
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / f"{family}.json").write_text(json.dumps(rows))
    print(f"{family}: {len(rows)} runs in {time.perf_counter() - t0:.0f} s")


def _median(values: list[float]) -> float:
    return statistics.median(values) if values else float("inf")


def summarise(rows: list[dict[str, Any]], sweep: int) -> dict[str, dict[str, Any]]:
    by_run = {(r["planner"], r["layout"], r["seed"]): r for r in rows}
    out: dict[str, dict[str, Any]] = {}
    for p in PLANNERS:
        mine = [r for r in rows if r["planner"] == p]
        if not mine:
            continue
        times = [r["t_listed"] if r["t_listed"] is not None else float("inf") for r in mine]
        ratios = []
        for r in mine:
            c = by_run.get(("clairvoyant", r["layout"], r["seed"]))
            if c is None:
                continue
            a = r["t_listed"] if r["t_listed"] is not None else float("inf")
            b = c["t_listed"] if c["t_listed"] is not None else float("inf")
            ratios.append(a / b if b > 0 else float("inf"))
        found_by_sweep = [
            sum(1 for s in r["found_at"] if s is not None and s <= sweep) for r in mine
        ]
        unlisted_by_sweep = [
            sum(
                1
                for s, u in zip(r["found_at"], r.get("unlisted", []), strict=False)
                if u and s is not None and s <= sweep
            )
            for r in mine
        ]
        out[p] = {
            "placed": sum(r["placed"] for r in mine) / max(1, sum(r["n_true"] for r in mine)),
            "all_listed": sum(1 for t in times if t != float("inf")),
            "runs": len(mine),
            "median_t": _median(times),
            "ratio": _median(ratios),
            "found_by_sweep": statistics.mean(found_by_sweep) if mine[0]["found_at"] else None,
            "unlisted_by_sweep": statistics.mean(unlisted_by_sweep),
            "wall_s": statistics.mean(r["wall_s"] for r in mine),
        }
    return out


def _fmt(v: float) -> str:
    return "-" if v == float("inf") else f"{v:.0f}"


def write_table(command: str) -> None:
    sweep = sweep_steps()
    period = 5.0 * 10.0 / 8.0
    lines = [
        "# Search benchmark: rough estimates, real detections",
        "",
        f"Made by `{command}` on {dt.datetime.now(dt.UTC):%Y-%m-%d %H:%M} UTC"
        " (2 worker processes). Setting, families and planners: the docstring of"
        " `tools/bench_search.py`; every figure below is over 10 layouts x 10 seeds.",
        "",
        f"Step cap {CAP} steps ({CAP * period:.0f} s). The lawnmower sweeps 99 % of the area"
        f" in {sweep} steps ({sweep * period:.0f} s): *found by sweep* counts true hotspots"
        " (all, and the unlisted) found by then. *ratio* is the median over runs of the time"
        " to place a sensor at every listed true hotspot over the clairvoyant bound's time on"
        " the same run (abc-levy-assign routed over the true positions, bench-only); a run"
        " that never places them all counts as infinitely slow (`-`).",
        "",
        "| family | planner | placed | runs placing all listed | median time (s) | ratio"
        " | found by sweep | unlisted by sweep | wall s/run |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    summaries = {}
    for family in FAMILIES:
        path = OUT / f"{family}.json"
        if not path.exists():
            continue
        s = summarise(json.loads(path.read_text()), sweep)
        summaries[family] = s
        for p, v in s.items():
            fb = "-" if v["found_by_sweep"] is None else f"{v['found_by_sweep']:.1f}"
            lines.append(
                f"| {family} | {p} | {100 * v['placed']:.1f} % | {v['all_listed']}/{v['runs']}"
                f" | {_fmt(v['median_t'])} | "
                + ("-" if v["ratio"] == float("inf") else f"{v['ratio']:.2f}")
                + f" | {fb} | {v['unlisted_by_sweep']:.1f} | {v['wall_s']:.2f} |"
            )
    (OUT / "summary.json").write_text(json.dumps(summaries, default=str))
    (ROOT / "docs" / "BENCHMARKS_SEARCH_TABLE.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--family", choices=FAMILIES, action="append", default=[])
    parser.add_argument("--all", action="store_true")
    parser.add_argument("--table", action="store_true")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    families = list(FAMILIES) if args.all else args.family
    for family in families:
        run_family(family, min(2, args.workers))
    if args.table or args.all:
        write_table("tools/bench_search.py " + " ".join(sys.argv[1:]))


if __name__ == "__main__":
    main()
