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
  pd06/pd08 sigma 30 m; p_detect 0.6 / 0.8                               (issue 19)
  unl10/unl30/unl100  sigma 30 m; 2 / 6 / 20 of the 20 true hotspots unlisted
            (unl100: nothing is listed, a pure search of the area)          (issue 19)
  false05   sigma 30 m; 20 estimates with p_exists 0.5 (about 10 are real)  (issue 19)

Every searching mission says `search: {unlisted_expected: U, confidence: 0.99}`,
U the number of true hotspots left out of the list (the experts know how many
they may have missed, not where). Each run stops by the mission's stopping rule
(the posterior probability that a hotspot remains undetected below 0.01), when
no vehicle has moved for 10 steps (the planner holds: it has nothing left to
do), or at the step cap; never because the truth is placed.
Use `--family NAME` runs (each a few minutes at most on 2 cores) and then
`--table` to merge them into docs/BENCHMARKS_SEARCH.md; `--all` does both.
sigma0 also flies the OR-tools oracle (tools/oracle.py) over each layout.
"""

from __future__ import annotations

import argparse
import datetime as dt
import functools
import json
import math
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
sys.path.insert(0, str(Path(__file__).resolve().parent))

import oracle  # tools/oracle.py: OR-tools routing, bench-only

from bee_gcs import coverage as cov
from bee_gcs.coverage import CoverageState
from bee_gcs.mission import Grid, Hotspot, Mission, SearchGoal, Sensing, Vehicles
from bee_gcs.optimiser import make_planner
from bee_gcs.optimiser.abc_levy_assign import AssignParams, AssignPlanner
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
# A run in which no vehicle moved for this many steps has ended (the planner holds: nothing left).
IDLE_STOP = 10
K = 20
FAMILIES = (
    "sigma0",
    "sigma10",
    "sigma30",
    "sigma60",
    "unlisted",
    "false",
    "noisy",
    "pd06",
    "pd08",
    "unl10",
    "unl30",
    "unl100",
    "false05",
)
PLANNERS = ("abc-search", "colony-off", "greedy", "lawnmower", "abc-levy", "clairvoyant")
# The issue-19 families: the default, its ablation and the two references only (shared machine).
NEW_FAMILIES = ("pd06", "pd08", "unl10", "unl30", "unl100", "false05")
NEW_PLANNERS = ("abc-search", "colony-off", "lawnmower", "clairvoyant")
CONFIDENCE = 0.99
_SIGMA_M = {"sigma0": 0.0, "sigma10": 10.0, "sigma60": 60.0}
_P_DETECT = {"noisy": 0.7, "pd06": 0.6, "pd08": 0.8}
_P_EXISTS = {"false": 0.8, "false05": 0.5}
_UNLISTED = {"unlisted": 4, "unl10": 2, "unl30": 6, "unl100": K}


def _layout(i: int) -> tuple[FloatArray, FloatArray]:
    rng = np.random.default_rng(LAYOUT_SEED + i)
    return rng.uniform(0, 99, (K, 2)), rng.uniform(1.0, 3.0, K)


def _mission(hotspots: tuple[Hotspot, ...], p_detect: float = 1.0, unlisted: int = 0) -> Mission:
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
        search=SearchGoal(unlisted_expected=float(unlisted), confidence=CONFIDENCE),
    )


def case(family: str, layout: int, seed: int) -> tuple[Mission, Truth | None]:
    """The mission and (for searching families) the truth of one run."""
    xy, w = _layout(layout)
    sigma = _SIGMA_M.get(family, 30.0)
    p_exists = _P_EXISTS.get(family, 1.0)
    unlisted = _UNLISTED.get(family, 0)
    listed = K - unlisted
    spots = tuple(
        Hotspot(float(x), float(y), float(wt), sigma_m=sigma, p_exists=p_exists)
        for (x, y), wt in zip(xy[:listed], w[:listed], strict=True)
    )
    mission = _mission(spots, p_detect=_P_DETECT.get(family, 1.0), unlisted=unlisted)
    if family == "sigma0":
        return mission, None
    # The truth is drawn from the list alone: the unlisted ones are the layout's, not a draw.
    truth = draw_truth(replace(mission, search=SearchGoal()), truth_rng(seed))
    if unlisted:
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
        self._held: list[int] = []

    def step(self, positions: FloatArray, coverage: CoverageState, active: BoolArray) -> FloatArray:
        done = np.zeros(self._truth.count, dtype=np.bool_)
        search = coverage.search
        held, self._held = self._held, []
        if search is not None:
            found = self._matching(coverage.hotspots_xy[search.row_detection])
            placed = self._matching(coverage.hotspots_xy[search.row_detection & coverage.covered])
            # Staying over an unfound hotspot is no new pass (bee_gcs.posterior): leave it for
            # now and come back, as a pilot who knew it was there would.
            d = np.linalg.norm(self._truth.xy[:, None, :] - positions[None, :, :], axis=2)
            in_view = np.any(d <= search.detect_radius, axis=1)
            done = placed | (in_view & ~found)
            if np.all(done) and not np.all(placed):
                # Only hotspots in view are left: whoever sees one steps out and holds there a
                # step (a segment wholly outside ends the pass), then comes back to pass again.
                out = positions.copy()
                for h in np.flatnonzero(~placed).tolist():
                    i = int(np.argmin(d[h]))
                    away = positions[i] - self._truth.xy[h]
                    norm = max(float(np.linalg.norm(away)), 1e-9)
                    out[i] = self._truth.xy[h] + (search.detect_radius + 0.5) * away / norm
                    self._held.append(i)
                return out
        out = self._inner.step(positions, replace(self._state, covered=done), active)
        out[held] = positions[held]
        return out

    def _matching(self, xy: FloatArray) -> BoolArray:
        if xy.size == 0:
            return np.zeros(self._truth.count, dtype=np.bool_)
        d = np.linalg.norm(self._truth.xy[:, None, :] - xy[None, :, :], axis=2)
        result: BoolArray = np.any(d < 1e-9, axis=1)
        return result


def one(job: tuple[str, str, int, int]) -> dict[str, Any]:
    family, planner, layout, seed = job
    mission, truth = case(family, layout, seed)
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    if planner == "oracle":
        chosen = oracle.RoutePlanner(mission, _oracle_routes(layout))
    elif planner == "clairvoyant" and truth is None:
        # Exact estimates: the true positions are the list, and the bound is the router itself.
        chosen = make_planner("abc-levy-assign", mission, rng)
    elif planner == "clairvoyant":
        chosen = Clairvoyant(mission, truth, rng)
    else:
        # The colony on and off, whatever the default (0 since issue 19's measurement).
        name = "abc-search" if planner == "colony-off" else planner
        params = {"colony": float(planner == "abc-search")} if name == "abc-search" else None
        chosen = make_planner(name, mission, rng, params=params)
    run = run_once(
        mission, seed=seed, truth=truth, planner=chosen, max_steps=CAP, idle_stop=IDLE_STOP
    )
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
    extra = run.metrics.extra
    out.update(
        n_true=f.truth.count,
        placed=int(f.placed.sum()),
        t_listed=t_listed,
        t_all=_t(extra["steps_to_place_all"], period),
        true_abandoned=extra["true_abandoned"],
        stop_reason=run.stop_reason,
        residual_p=extra["residual_p"],
        steps=len(run.tracks_xy) - 1,
        found_at=[int(s) if ok else None for s, ok in zip(f.found_step, f.found, strict=True)],
        unlisted=[bool(e < 0) for e in f.truth.estimate],
    )
    return out


@functools.lru_cache(maxsize=LAYOUTS)
def _oracle_routes(layout: int) -> tuple[tuple[int, ...], ...]:
    """The oracle's routes over a layout's listed positions (the same for every seed)."""
    mission, _ = case("sigma0", layout, 0)
    xy = _listed(mission).xy
    return oracle.solve(mission.start, xy, n_vehicles=5, cover_radius=3.0).routes


def _listed(mission: Mission) -> Truth:
    k = len(mission.hotspots)
    xy = np.array([[h.x, h.y] for h in mission.hotspots])
    return Truth(xy, np.ones(k), np.arange(k, dtype=np.int64))


def _t(steps: int | None, period: float) -> float | None:
    return None if steps is None else steps * period


def sweep_steps() -> int:
    """Steps the lawnmower takes to sweep the area once in this setting (to its final share)."""
    mission = _mission(tuple(Hotspot(float(x), 50.0, sigma_m=30.0) for x in (10, 90)))
    planner = make_planner("lawnmower", mission, np.random.default_rng(0))
    state = cov.for_mission(mission, searching=True)
    positions = np.tile(np.asarray(mission.start), (5, 1))
    active = np.ones(5, dtype=np.bool_)
    swept = []
    for step in range(1, CAP + 1):
        setpoints = planner.step(positions, state, active)
        state = cov.advance(state, positions, setpoints, t_s=step, step=step)
        positions = setpoints
        assert state.search is not None
        swept.append(state.search.swept_fraction)
    return int(np.argmax(np.asarray(swept) >= max(swept) - 1e-12)) + 1


def run_family(family: str, workers: int) -> None:
    planners = (*PLANNERS, "oracle") if family == "sigma0" else PLANNERS
    jobs = [
        (family, p, layout, seed)
        for p in planners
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
    for p in (*PLANNERS, "oracle"):
        mine = [r for r in rows if r["planner"] == p]
        if not mine:
            continue
        times = [r["t_listed"] if r["t_listed"] is not None else float("inf") for r in mine]
        ratios = []
        for r in mine:
            c = by_run.get(("clairvoyant", r["layout"], r["seed"]))
            if c is None:
                continue
            if c["t_listed"] is None or c["t_listed"] <= 0:
                continue  # the bound itself did not finish: no ratio for this run
            a = r["t_listed"] if r["t_listed"] is not None else float("inf")
            ratios.append(a / c["t_listed"])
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


def _ratio(v: float) -> str:
    return f"{v:.2f}" if math.isfinite(v) else "-"


def paired(rows: list[dict[str, Any]], a: str, b: str) -> tuple[int, int, int, float]:
    """Runs where `a` placed every listed true hotspot sooner / as soon / later than `b`,
    and the median of a's time over b's."""
    times = {(r["planner"], r["layout"], r["seed"]): r["t_listed"] for r in rows}
    wins = ties = losses = 0
    ratios = []
    for (p, layout, seed), ta in times.items():
        if p != a or (b, layout, seed) not in times:
            continue
        x = float("inf") if ta is None else ta
        tb = times[(b, layout, seed)]
        y = float("inf") if tb is None else tb
        wins, ties, losses = wins + (x < y), ties + (x == y), losses + (x > y)
        ratios.append(x / y if y not in (0.0, float("inf")) else 1.0)
    return wins, ties, losses, _median(ratios)


def _oracle_ratio(rows: list[dict[str, Any]], planner: str) -> float:
    by = {(r["planner"], r["layout"], r["seed"]): r["t_listed"] for r in rows}
    out = [
        t / by[("oracle", layout, seed)]
        for (p, layout, seed), t in by.items()
        if p == planner and t is not None and by.get(("oracle", layout, seed))
    ]
    return _median(out)


def write_table(command: str) -> None:
    sweep = sweep_steps()
    period = 5.0 * 10.0 / 8.0
    lines = [
        "| family | planner | placed | runs placing all listed | median time (s) | ratio"
        " | found by sweep | unlisted by sweep | wall s/run |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    colony = [
        "| family | abc-search sooner / same / later than colony-off | median time ratio |",
        "|---|---|---|",
    ]
    verdicts: list[str] = []
    summaries = {}
    for family in FAMILIES:
        path = OUT / f"{family}.json"
        if not path.exists():
            continue
        rows = json.loads(path.read_text())
        s = summarise(rows, sweep)
        summaries[family] = s
        for p, v in s.items():
            fb = "-" if v["found_by_sweep"] is None else f"{v['found_by_sweep']:.2f}"
            ub = "-" if v["found_by_sweep"] is None else f"{v['unlisted_by_sweep']:.2f}"
            lines.append(
                f"| {family} | {p} | {100 * v['placed']:.1f} % | {v['all_listed']}/{v['runs']}"
                f" | {_fmt(v['median_t'])} | {_ratio(v['ratio'])} | {fb} | {ub}"
                f" | {v['wall_s']:.2f} |"
            )
        w, t, lo, r = paired(rows, "abc-search", "colony-off")
        colony.append(f"| {family} | {w} / {t} / {lo} | {_ratio(r)} |")
        verdicts.extend(_verdicts(family, s, rows))
    page = [
        "# Search benchmark: rough estimates, real detections",
        "",
        "Made by `tools/bench_search.py --family F` for each family F, then"
        f" `{command}` (2 worker processes; table written"
        f" {dt.datetime.now(dt.UTC):%Y-%m-%d %H:%M} UTC). Setting, families, planners: the"
        " docstring of `tools/bench_search.py`. Every figure is over 10 layouts x 10 seeds;"
        " the layouts were drawn for this bench only and nothing was tuned on them.",
        "",
        f"Step cap {CAP} steps ({CAP * period:.0f} s at 6.25 s a step). *placed*: share of"
        " all true hotspots given a sensor. *median time*: to place a sensor at every"
        " *listed* true hotspot (a run that never does counts as infinitely slow, `-`)."
        " *ratio*: median over runs of that time over the clairvoyant bound's on the same"
        " run (abc-levy-assign routed over the true positions; bench-only), over the runs"
        " in which the bound placed them all (with the noisy camera it often does not: it"
        " re-passes a hotspot only once nothing else is left). The lawnmower"
        f" sweeps the whole area in {sweep} steps ({sweep * period:.0f} s): *found by sweep*"
        " is the mean number of true hotspots (and of unlisted ones) found by then.",
        "",
        *lines,
        "",
        "## The colony against colony-off (paired by layout and seed)",
        "",
        "colony-off is `abc-search` with `colony = 0`: no ABC cycles in the routing, idle"
        " vehicles join the nearest source instead of being recruited by nectar and nearby"
        " finds, scouts consider no Levy flights.",
        "",
        *colony,
        "",
        "## Targets",
        "",
        *verdicts,
    ]
    (OUT / "summary.json").write_text(json.dumps(summaries, default=str))
    (ROOT / "docs" / "BENCHMARKS_SEARCH.md").write_text("\n".join(page) + "\n")
    print("\n".join(page))


def _verdicts(family: str, s: dict[str, dict[str, Any]], rows: list[dict[str, Any]]) -> list[str]:
    """Each target of issue 10 on this family, met or missed, with the figure."""
    d = s["abc-search"]
    out = []

    def say(ok: bool, text: str) -> None:
        out.append(f"- {family}: {'met' if ok else 'MISSED'}: {text}")

    if family == "sigma0":
        r = _oracle_ratio(rows, "abc-search")
        say(r <= 1.05, f"median time x{r:.2f} of the OR-tools oracle (target <= 1.05)")
    if family == "sigma10":
        say(d["placed"] == 1.0, f"{100 * d['placed']:.1f} % placed (target 100 %)")
        say(d["ratio"] <= 1.3, f"x{d['ratio']:.2f} of clairvoyant (target <= 1.3)")
    if family == "sigma30":
        say(d["placed"] == 1.0, f"{100 * d['placed']:.1f} % placed (target 100 %)")
        say(d["ratio"] <= 2.0, f"x{d['ratio']:.2f} of clairvoyant (target <= 2)")
    for p in ("greedy", "lawnmower", "abc-levy"):
        if p in s:
            b = s[p]
            ahead = (d["median_t"], -d["placed"]) <= (b["median_t"], -b["placed"])
            say(
                ahead,
                f"ahead of {p}: median {_fmt(d['median_t'])} s vs {_fmt(b['median_t'])} s,"
                f" placed {100 * d['placed']:.1f} % vs {100 * b['placed']:.1f} %",
            )
    if d["found_by_sweep"] is not None and "lawnmower" in s:
        lm = s["lawnmower"]["found_by_sweep"]
        say(
            d["found_by_sweep"] >= lm,
            f"true hotspots found within the lawnmower's sweep: {d['found_by_sweep']:.2f}"
            f" vs the lawnmower's {lm:.2f}",
        )
    return out


# Issue 19: every searching family at confidence 0.99, the default against its ablation and the
# two references; fewer runs than above (a shared 2-core machine): LAYOUTS_19 x SEEDS_19 a cell.
LAYOUTS_19 = 3
SEEDS_19 = 2
# The issue's new families first, then the old ones (each family is written as it is done).
FAMILIES_19 = (*NEW_FAMILIES, "sigma10", "sigma30", "noisy", "unlisted", "false", "sigma60")
OUT_19 = OUT / "issue19"


def run_issue19(families: list[str], workers: int) -> None:
    OUT_19.mkdir(parents=True, exist_ok=True)
    with multiprocessing.get_context("fork").Pool(workers) as pool:
        for family in families:
            t0 = time.perf_counter()
            jobs = [
                (family, p, layout, seed)
                for p in NEW_PLANNERS
                for layout in range(LAYOUTS_19)
                for seed in range(SEEDS_19)
            ]
            rows = pool.map(one, jobs, chunksize=1)
            (OUT_19 / f"{family}.json").write_text(json.dumps(rows))
            print(f"{family}: {len(rows)} runs in {time.perf_counter() - t0:.0f} s", flush=True)


def _t_all(r: dict[str, Any]) -> float:
    return float("inf") if r.get("t_all") is None else float(r["t_all"])


def _paired_all(rows: list[dict[str, Any]], a: str, b: str) -> tuple[int, int, int, float]:
    """Runs where `a` placed every true hotspot sooner / as soon / later than `b`, and the
    median of a's time over b's (paired by layout and seed; both unfinished count as 1)."""
    by = {(r["planner"], r["layout"], r["seed"]): _t_all(r) for r in rows}
    wins = ties = losses = 0
    ratios = []
    for (p, layout, seed), x in by.items():
        if p != a or (b, layout, seed) not in by:
            continue
        y = by[(b, layout, seed)]
        wins, ties, losses = wins + (x < y), ties + (x == y), losses + (x > y)
        ratios.append(1.0 if x == y else x / y if math.isfinite(y) else 0.0)
    return wins, ties, losses, _median(ratios)


def table_issue19() -> list[str]:
    """The issue-19 section of docs/BENCHMARKS_SEARCH.md: figures, colony, targets."""
    lines = [
        "| family | planner | runs placing every true hotspot | true_abandoned (runs) |"
        " median time to place all (s) | x clairvoyant | stop: confident / all_found /"
        " budget / stalled | median residual_p | wall s/run |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    colony = [
        "| family | abc-search sooner / same / later | median paired ratio |",
        "|---|---|---|",
    ]
    targets: list[str] = []
    colony_ratios: dict[str, float] = {}
    for family in FAMILIES_19:
        path = OUT_19 / f"{family}.json"
        if not path.exists():
            continue
        rows = json.loads(path.read_text())
        stats: dict[str, dict[str, Any]] = {}
        for p in NEW_PLANNERS:
            mine = [r for r in rows if r["planner"] == p]
            if not mine:
                continue
            done = sum(1 for r in mine if math.isfinite(_t_all(r)))
            abandoned = sum(1 for r in mine if r.get("true_abandoned", 0) > 0)
            clair = {
                (r["layout"], r["seed"]): _t_all(r) for r in rows if r["planner"] == "clairvoyant"
            }
            ratios = [
                _t_all(r) / clair[(r["layout"], r["seed"])]
                for r in mine
                if math.isfinite(clair.get((r["layout"], r["seed"]), float("inf")))
            ]
            ratio = _median(ratios)
            reasons = [r.get("stop_reason", "") for r in mine]
            counts = " / ".join(
                str(reasons.count(k)) for k in ("confident", "all_found", "budget", "stalled")
            )
            stats[p] = {
                "done": done,
                "runs": len(mine),
                "median": _median([_t_all(r) for r in mine]),
            }
            lines.append(
                f"| {family} | {p} | {done}/{len(mine)} | {abandoned} |"
                f" {_fmt(stats[p]['median'])} | {_ratio(ratio)} | {counts} |"
                f" {statistics.median(r.get('residual_p', 1.0) for r in mine):.4f} |"
                f" {statistics.mean(r['wall_s'] for r in mine):.1f} |"
            )
            stats[p]["ratio"] = ratio
            stats[p]["abandoned"] = abandoned
        w, t, lo, r = _paired_all(rows, "abc-search", "colony-off")
        colony_ratios[family] = r
        colony.append(f"| {family} | {w} / {t} / {lo} | {_ratio(r)} |")
        d = stats["abc-search"]

        def say(ok: bool, text: str, fam: str = family) -> None:
            targets.append(f"- {fam}: {'met' if ok else 'MISSED'}: {text}")

        share = d["done"] / d["runs"]
        say(share >= 0.99, f"every true hotspot placed in {d['done']}/{d['runs']} runs (>= 99 %)")
        say(d["abandoned"] == 0, f"true_abandoned > 0 in {d['abandoned']} runs (target 0)")
        lm = stats["lawnmower"]["median"]
        if family == "unl100":
            ok = d["median"] <= 1.1 * lm
            say(ok, f"median {_fmt(d['median'])} s vs lawnmower {_fmt(lm)} s (target <= x1.1)")
        else:
            say(d["median"] < lm, f"median {_fmt(d['median'])} s vs lawnmower {_fmt(lm)} s (below)")
        if family in ("sigma10", "sigma30"):
            bound = 1.2 if family == "sigma10" else 1.6
            say(d["ratio"] <= bound, f"x{d['ratio']:.2f} of clairvoyant (target <= {bound})")
    better = [f for f, r in colony_ratios.items() if r <= 0.97]
    worse = [f for f, r in colony_ratios.items() if r > 1.0]
    keep = bool(better) and not worse
    verdict = (
        f"- colony: {'KEPT' if keep else 'NOT EARNED'}: paired median <= 0.97 on"
        f" {', '.join(better) or 'no family'}; worse (> 1.00) on {', '.join(worse) or 'none'}"
    )
    return [
        *lines,
        "",
        "### The colony against colony-off (issue 19's rule: kept only if a paired median"
        " <= 0.97 on some family and > 1.00 on none)",
        "",
        *colony,
        "",
        verdict,
        "",
        "### Targets at confidence 0.99",
        "",
        *targets,
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--family", choices=FAMILIES, action="append", default=[])
    parser.add_argument("--all", action="store_true")
    parser.add_argument("--table", action="store_true")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--issue19", action="store_true", help="run the issue-19 families")
    parser.add_argument("--issue19-table", action="store_true", help="print the issue-19 table")
    args = parser.parse_args()
    if args.issue19:
        run_issue19(args.family or list(FAMILIES_19), min(2, args.workers))
    if args.issue19_table:
        print("\n".join(table_issue19()))
    if args.issue19 or args.issue19_table:
        return
    families = list(FAMILIES) if args.all else args.family
    for family in families:
        run_family(family, min(2, args.workers))
    if args.table or args.all:
        write_table("tools/bench_search.py " + " ".join(sys.argv[1:]))


if __name__ == "__main__":
    main()
