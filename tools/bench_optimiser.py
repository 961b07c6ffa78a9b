"""Benchmark every planner: families of hotspot layouts, the paper's LevyWeight study, throughput.

Writes docs/BENCHMARKS_OPTIMISER.md (with the command and the date) and the
LevyWeight heat maps (docs/levy_weight_heatmaps.png). Needs OR-tools for the
oracle (tools/oracle.py). Uses at most 2 worker processes.

The layouts are drawn from this file's own generators with seeds 1000 and up;
the default planner was developed against other generators and seeds 0-9 of
three families only (uniform, clusters, adversarial), never against these.
"""

from __future__ import annotations

import argparse
import datetime as dt
import math
import multiprocessing
import platform
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from queue import Empty
from typing import Any

import numpy as np
from numpy.typing import NDArray

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bee_gcs import coverage as cov
from bee_gcs.coverage import for_mission
from bee_gcs.mission import Grid, Hotspot, Limits, Mission, Vehicles
from bee_gcs.mission_file import load_mission
from bee_gcs.optimiser import ALGORITHMS, avoidance, make_planner
from bee_gcs.optimiser.planner import Planner
from bee_gcs.simulate import run_once
from bee_gcs.sweep import families
from bee_gcs.sweep.families import FAMILIES

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
ROOT = Path(__file__).resolve().parents[1]
SEED_BASE = 1000  # held out: development never used these seeds or these generators
LEVY_WEIGHTS = (1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 8.0)
HEATMAP_WEIGHTS = (1.5, 2.0, 2.5, 3.0)
# Seconds past the planning budget a large-case child may take to finish its last step.
_LARGE_GRACE_S = 25.0
SIZE = 100
# The default planner with its LevyWeight left as given: the adaptive weight's ablation.
FIXED_LAMBDA = "abc-levy-assign, fixed LevyWeight"


# -- hotspot layouts --------------------------------------------------------------------------


def family_mission(family: str, seed: int, *, max_steps: int) -> Mission:
    """Layout SEED_BASE + `seed` of `family` (bee_gcs.sweep.families), capped at `max_steps`."""
    return replace(families.family_mission(family, SEED_BASE + seed), limits=Limits(max_steps))


def lower_bound(mission: Mission) -> int:
    """ceil(max_k(|h_k - start| - r) / max_step): no vehicle can reach the farthest disk sooner."""
    xy = np.array([[h.x, h.y] for h in mission.hotspots])
    far = (
        float(np.max(np.linalg.norm(xy - np.asarray(mission.start), axis=1))) - mission.cover_radius
    )
    return max(1, math.ceil(far / mission.max_step - 1e-9))


# -- runs --------------------------------------------------------------------------------------


def fly(mission: Mission, planner: Planner) -> int | None:
    """simulate's loop for a planner outside the registry: steps to cover all, None at the cap."""
    n = mission.vehicles.count
    positions = np.tile(np.asarray(mission.start, dtype=np.float64), (n, 1))
    active = np.ones(n, dtype=np.bool_)
    coverage = for_mission(mission)
    for step in range(1, mission.limits.max_steps + 1):
        setpoints = planner.step(positions, coverage, active)
        coverage = cov.advance(
            coverage, positions, setpoints, t_s=step * mission.step_period_s, step=step
        )
        positions = setpoints
        if coverage.all_covered:
            return step
    return None


@dataclass(frozen=True)
class Task:
    family: str
    seed: int
    algorithm: str  # a registry name, "oracle" or FIXED_LAMBDA
    max_steps: int
    oracle_s: float


def run_task(task: Task) -> tuple[Task, int | None, float]:
    mission = family_mission(task.family, task.seed, max_steps=task.max_steps)
    if task.algorithm == "oracle":
        import oracle

        xy = np.array([[h.x, h.y] for h in mission.hotspots])
        sol = oracle.solve(
            mission.start,
            xy,
            n_vehicles=mission.vehicles.count,
            cover_radius=mission.cover_radius,
            time_limit_s=task.oracle_s,
        )
        return (
            task,
            fly(mission, oracle.RoutePlanner(mission, sol.routes)),
            float(oracle.model_steps(sol, mission.max_step)),
        )
    if task.algorithm == FIXED_LAMBDA:
        run = run_once(
            mission, seed=task.seed, algorithm=ALGORITHMS[0], params={"adaptive_levy": 0}
        )
    else:
        run = run_once(mission, seed=task.seed, algorithm=task.algorithm)
    return task, run.metrics.steps_to_cover_all, math.nan


def levy_task(args: tuple[str, float, int, int]) -> tuple[float, int, int | None, IntArray]:
    path, weight, seed, max_steps = args
    mission = replace(load_mission(path), limits=Limits(max_steps=max_steps))
    run = run_once(mission, seed=seed, algorithm="abc-levy", levy_weight=weight)
    return weight, seed, run.metrics.steps_to_cover_all, run.coverage.visits


CLAIM_MISSIONS = ("paper-20-hotspots", "paper-adversarial")
CLAIM_ALGORITHMS = ("abc-levy", "abc", "pso", "pso-levy", "abc-levy-assign")


def claim_task(args: tuple[str, str, int, int]) -> tuple[str, str, int, int | None]:
    name, algorithm, seed, max_steps = args
    mission = load_mission(ROOT / "missions" / f"{name}.yaml")
    mission = replace(mission, limits=Limits(max_steps=max_steps))
    return (
        name,
        algorithm,
        seed,
        run_once(mission, seed=seed, algorithm=algorithm).metrics.steps_to_cover_all,
    )


# -- throughput --------------------------------------------------------------------------------


@dataclass(frozen=True)
class Timing:
    step_s: tuple[float, ...]  # planner.step wall time of every step, in order
    final_s: float  # of which in the shared final stage (avoidance.FinalStage)

    def rate(self, first: int = 0, last: int | None = None) -> float:
        window = self.step_s[first:last]
        return len(window) / sum(window) if window else math.nan

    def rate_without_final(self) -> float:
        """Steps per second of the planner's own work, the final stage left out."""
        return len(self.step_s) / max(sum(self.step_s) - self.final_s, 1e-9)


def _timed_final_stage(final_s: list[float], calls: list[int]) -> Callable[[], None]:
    """Wrap `FinalStage.__call__` to add its wall time to `final_s`; returns the undo.

    Raises RuntimeError if the hook is gone: a bench that silently timed
    nothing once reported 0 s in the final stage.
    """
    original = vars(avoidance.FinalStage).get("__call__")
    if original is None:
        raise RuntimeError("avoidance.FinalStage.__call__ not found: nothing to time")

    def timed(self: avoidance.FinalStage, *a: Any, **k: Any) -> Any:
        t0 = time.perf_counter()
        out = original(self, *a, **k)
        final_s[0] += time.perf_counter() - t0
        calls[0] += 1
        return out

    avoidance.FinalStage.__call__ = timed  # type: ignore[method-assign]

    def undo() -> None:
        avoidance.FinalStage.__call__ = original  # type: ignore[method-assign]

    return undo


def throughput(
    algorithm: str, mission: Mission, *, steps: int, runs: int, budget_s: float
) -> Timing:
    """Time `planner.step` alone over flights from the co-located start (until all covered).

    Stops early once `budget_s` of planning time is spent, so a slow planner ends the bench.
    Raises RuntimeError if the planner's steps did not all go through the timed final stage.
    """
    step_s: list[float] = []
    final_s, calls = [0.0], [0]
    undo = _timed_final_stage(final_s, calls)
    try:
        for seed in range(runs):
            planner = make_planner(algorithm, mission, np.random.default_rng(seed))
            n = mission.vehicles.count
            positions = np.tile(np.asarray(mission.start, dtype=np.float64), (n, 1))
            active = np.ones(n, dtype=np.bool_)
            coverage = for_mission(mission)
            for step in range(1, steps + 1):
                t0 = time.perf_counter()
                setpoints = planner.step(positions, coverage, active)
                step_s.append(time.perf_counter() - t0)
                coverage = cov.advance(coverage, positions, setpoints, t_s=0.0, step=step)
                positions = setpoints
                if coverage.all_covered or sum(step_s) > budget_s:
                    break
    finally:
        undo()
    if calls[0] != len(step_s):
        raise RuntimeError(
            f"{algorithm}: {calls[0]} final-stage calls in {len(step_s)} steps; the bench"
            " times avoidance.FinalStage.__call__ and the planner no longer goes through it"
        )
    return Timing(tuple(step_s), final_s[0])


def _large_worker(algorithm: str, steps: int, budget_s: float, out: Any) -> None:
    out.put(throughput(algorithm, large_mission(0), steps=steps, runs=1, budget_s=budget_s))


def large_throughput(algorithm: str, *, steps: int, budget_s: float) -> Timing | None:
    """`throughput` on the large case in a child process, killed if one step outlasts the budget."""
    ctx = multiprocessing.get_context("spawn")
    queue = ctx.Queue()
    child = ctx.Process(target=_large_worker, args=(algorithm, steps, budget_s, queue))
    child.start()
    result: Timing | None
    try:
        result = queue.get(timeout=budget_s + _LARGE_GRACE_S)
    except Empty:  # the child is stuck in one huge step
        result = None
    child.join(timeout=5)
    if child.is_alive():
        child.terminate()
        child.join()
    return result


def _large_cells(big: Timing | None, steps: int, budget_s: float) -> str:
    if big is None:
        return f" no step within {budget_s + _LARGE_GRACE_S:.0f} s | — | — |"
    short = "" if len(big.step_s) == steps else f" ({len(big.step_s)} steps in {budget_s:g} s)"
    cruise = f"{big.rate(20):,.1f}" if len(big.step_s) > 20 else "—"
    return f" {big.rate(0, 20):,.1f}{short} | {cruise} | {big.rate_without_final():,.1f} |"


def large_mission(seed: int) -> Mission:
    rng = np.random.default_rng(seed)
    xy = np.unique(np.round(rng.uniform(0, 999, (1000, 2)), 2), axis=0)
    return Mission(
        name="large",
        path="<bench>",
        grid=Grid(1000, 1000),
        start=(500.0, 0.0),
        hotspots=tuple(Hotspot(float(x), float(y)) for x, y in xy),
        vehicles=Vehicles(1000),
    )


# -- report ------------------------------------------------------------------------------------


def _median(values: Sequence[float]) -> float:
    return statistics.median(values) if values else math.nan


def _fmt(x: float | None, digits: int = 1) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "—"
    return f"{x:.{digits}f}"


def family_section(results: list[tuple[Task, int | None, float]], seeds: int) -> list[str]:
    oracle = {(t.family, t.seed): (s, m) for t, s, m in results if t.algorithm == "oracle"}
    flown = {key: s for key, (s, _) in oracle.items() if s is not None}
    algorithms = ["oracle", ALGORITHMS[0], FIXED_LAMBDA, *ALGORITHMS[1:]]
    lines = [
        "## Families",
        "",
        f"{seeds} seeded layouts per family (seeds {SEED_BASE}..{SEED_BASE + seeds - 1}; 3, 5 or 8"
        " vehicles; 10, 20 or 40 hotspots; start (50, 0); cover radius 3; max step 5). One run"
        " per layout and algorithm, the algorithm seeded with the layout's seed. *steps*: median"
        " steps to cover every hotspot over the completed runs; *LB*: median of steps / the lower"
        " bound ceil(max_k(|h_k - start| - r) / max_step); *oracle*: median of steps / the"
        " oracle's flown steps on the same layout (OR-tools min-max routes flown with the same"
        " disk-aware flight; tools/oracle.py). *oracle (model)* is the oracle's route model alone,"
        " ceil(makespan / max_step), which does not pay for turning or for the step granularity."
        f" *{FIXED_LAMBDA}* is the default with `adaptive_levy: 0` (the mission's LevyWeight"
        " as given), the ablation of the adaptive LevyWeight.",
        "",
        "| family | algorithm | completed | steps | x LB | x oracle |",
        "|---|---|---|---|---|---|",
    ]
    for family in FAMILIES:
        for algorithm in algorithms:
            rows = [
                (t, s) for t, s, _ in results if t.family == family and t.algorithm == algorithm
            ]
            done = [s for _, s in rows if s is not None]
            lb = [
                s / lower_bound(family_mission(family, t.seed, max_steps=1)) for t, s in rows if s
            ]
            orc = [
                s / flown[(family, t.seed)]
                for t, s in rows
                if s is not None and (family, t.seed) in flown
            ]
            name = f"**{algorithm}**" if algorithm == ALGORITHMS[0] else algorithm
            lines.append(
                f"| {family} | {name} | {len(done)}/{len(rows)} | {_fmt(_median(done))} |"
                f" {_fmt(_median(lb), 2)} | {_fmt(_median(orc), 2)} |"
            )
        model = [m for (f, _), (_, m) in oracle.items() if f == family]
        lines.append(f"| {family} | oracle (model) | — | {_fmt(_median(model))} | | |")
    return lines


def verdict_section(results: list[tuple[Task, int | None, float]]) -> list[str]:
    oracle = {(t.family, t.seed): s for t, s, _ in results if t.algorithm == "oracle"}
    lines = ["## The default planner against its targets", ""]
    for family in FAMILIES:
        mine = {
            t.seed: s for t, s, _ in results if t.family == family and t.algorithm == ALGORITHMS[0]
        }
        greedy = {
            t.seed: s for t, s, _ in results if t.family == family and t.algorithm == "greedy"
        }
        done = sum(s is not None for s in mine.values())
        med = _median([s for s in mine.values() if s is not None])
        med_oracle = _median([s for (f, _), s in oracle.items() if f == family and s is not None])
        med_greedy = _median([s for s in greedy.values() if s is not None])
        ratio = med / med_oracle
        lines.append(
            f"- {family}: {done}/{len(mine)} covered all; median {med:g} steps against the"
            f" oracle's {med_oracle:g} (x{ratio:.2f}, target <= 1.25: "
            f"{'met' if ratio <= 1.25 and done == len(mine) else 'MISSED'}); greedy {med_greedy:g}"
            f" ({'ahead' if med < med_greedy else 'NOT ahead'})."
        )
    return lines


def levy_section(
    results: list[tuple[float, int, int | None, IntArray]], mission: Mission, seeds: int
) -> list[str]:
    lines = [
        "## The paper's LevyWeight study (`abc-levy`, the paper's mission)",
        "",
        f"`{mission.path}`, {seeds} seeds per LevyWeight, step cap {mission.limits.max_steps}."
        " Steps to cover all 20 hotspots (the step period is"
        f" {mission.step_period_s:g} s); spread is the inter-quartile range over completed runs.",
        "",
        "| LevyWeight | completed | median steps | median s | IQR steps | min..max |",
        "|---|---|---|---|---|---|",
    ]
    medians: dict[float, float] = {}
    for weight in LEVY_WEIGHTS:
        steps = sorted(s for w, _, s, _ in results if w == weight and s is not None)
        total = sum(1 for w, *_ in results if w == weight)
        if steps:
            q1, q3 = np.percentile(steps, [25, 75])
            medians[weight] = float(np.median(steps))
            lines.append(
                f"| {weight:g} | {len(steps)}/{total} | {medians[weight]:g} |"
                f" {medians[weight] * mission.step_period_s:.1f} | {q1:g}..{q3:g} |"
                f" {steps[0]}..{steps[-1]} |"
            )
        else:
            lines.append(f"| {weight:g} | 0/{total} | — | — | — | — |")
    best = min(medians, key=lambda w: medians[w]) if medians else math.nan
    lines += ["", f"Best median: LevyWeight {best:g}.", ""]
    lines.append("![heat maps](levy_weight_heatmaps.png)")
    return lines


def claims_section(
    levy: list[tuple[float, int, int | None, IntArray]],
    claims: list[tuple[str, str, int, int | None]],
    seeds: int,
    max_steps: int,
) -> list[str]:
    """The paper's claims, each checked against the runs above and below."""
    lines = [
        "### The paper's claims",
        "",
        f"The baselines on the paper's two missions ({seeds} seeds each, step cap {max_steps}):",
        "",
        "| mission | algorithm | completed | median steps |",
        "|---|---|---|---|",
    ]
    done: dict[tuple[str, str], list[int]] = {}
    for name in CLAIM_MISSIONS:
        for algorithm in CLAIM_ALGORITHMS:
            runs = [s for m, a, _, s in claims if m == name and a == algorithm]
            ok = sorted(s for s in runs if s is not None)
            done[(name, algorithm)] = ok
            shown = f"{statistics.median(ok):g}" if ok else "—"
            lines.append(f"| {name} | {algorithm} | {len(ok)}/{len(runs)} | {shown} |")
    medians: dict[float, float] = {}
    for w in LEVY_WEIGHTS:
        ok_w = [float(s) for v, _, s, _ in levy if v == w and s is not None]
        medians[w] = statistics.median(ok_w) if ok_w else math.nan
    finite = {w: m for w, m in medians.items() if not math.isnan(m)}
    best = min(finite, key=lambda w: finite[w]) if finite else math.nan
    slower = medians[5.0] / medians[3.0]

    def rate(name: str, algorithm: str) -> str:
        runs = sum(1 for m, a, _, _ in claims if m == name and a == algorithm)
        return f"{len(done[(name, algorithm)])}/{runs}"

    def med(name: str, algorithm: str) -> float:
        ok = done[(name, algorithm)]
        return statistics.median(ok) if ok else math.inf

    def verdict(algorithm: str) -> str:
        """Stuck: under half the runs cover everything; slow: > 2x abc-levy's median."""
        runs = sum(1 for m, a, _, _ in claims if m == "paper-adversarial" and a == algorithm)
        ok = len(done[("paper-adversarial", algorithm)])
        ratio = med("paper-adversarial", algorithm) / med("paper-adversarial", "abc-levy")
        if ok < runs / 2:
            return f"{algorithm} stuck ({ok}/{runs} covered all)"
        slow = "slow" if ratio > 2 else "not stuck"
        return f"{algorithm} {slow} ({ok}/{runs} covered all, x{ratio:.1f} abc-levy's median)"

    stuck = [verdict(a) for a in ("abc", "pso")]
    n_stuck = sum(" stuck " in v for v in stuck)
    pso_levy_poor = med("paper-20-hotspots", "pso-levy") > 1.2 * med(
        "paper-20-hotspots", "abc-levy"
    )
    lines += [
        "",
        f"- *LevyWeight 3 is best*: {'holds' if best == 3.0 else 'does not hold'} here"
        f" (best median at {best:g}: {finite.get(best, math.nan):g} steps; at 3:"
        f" {medians[3.0]:g}).",
        f"- *LevyWeight 5 is much slower* (the paper: 351 s against 228 s, x1.54):"
        f" x{slower:.2f} here, {'holds' if slower >= 1.2 else 'does not hold'}.",
        "- *Standard ABC and PSO get stuck on the adversarial case*:"
        f" {['does not hold', 'holds in part', 'holds'][n_stuck]}: {'; '.join(stuck)}.",
        f"- *PSO-Levy performs poorly*: {'holds' if pso_levy_poor else 'does not hold'}"
        f" (pso-levy {rate('paper-20-hotspots', 'pso-levy')} completed on the paper mission,"
        f" abc-levy {rate('paper-20-hotspots', 'abc-levy')}).",
    ]
    return lines


def draw_heatmaps(
    results: list[tuple[float, int, int | None, IntArray]], mission: Mission, out: Path
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(HEATMAP_WEIGHTS), figsize=(4.2 * len(HEATMAP_WEIGHTS), 4.4))
    xy = np.array([[h.x, h.y] for h in mission.hotspots])
    for ax, weight in zip(axes, HEATMAP_WEIGHTS, strict=True):
        visits = sum(v for w, _, _, v in results if w == weight)
        image = ax.imshow(np.log1p(visits), origin="lower", cmap="inferno")
        ax.scatter(xy[:, 0], xy[:, 1], s=14, facecolors="none", edgecolors="cyan", linewidths=0.8)
        ax.set_title(f"LevyWeight {weight:g}")
        ax.set_xticks([])
        ax.set_yticks([])
        fig.colorbar(image, ax=ax, fraction=0.046, pad=0.02, label="log(1 + visits)")
    fig.suptitle(f"abc-levy coverage heat maps, {mission.name}, summed over all seeds")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="3 seeds, 8 for the Levy study")
    parser.add_argument("--seeds", type=int, default=10, help="layouts per family (default 10)")
    parser.add_argument("--levy-seeds", type=int, default=30, help="seeds per LevyWeight (30)")
    parser.add_argument("--max-steps", type=int, default=600, help="step cap per run (600)")
    parser.add_argument("--oracle-s", type=float, default=2.0, help="OR-tools time per layout")
    parser.add_argument("--workers", type=int, default=2, choices=(1, 2))
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "BENCHMARKS_OPTIMISER.md")
    parser.add_argument(
        "--sections", default="families,levy,throughput", help="comma-separated subset to run"
    )
    args = parser.parse_args(argv)
    if args.quick:
        args.seeds, args.levy_seeds, args.oracle_s = 3, 8, 0.5
    sections = set(args.sections.split(","))
    started = time.perf_counter()
    lines = [
        "# Optimiser benchmarks",
        "",
        f"Made by `{' '.join(['python', 'tools/bench_optimiser.py', *(argv or sys.argv[1:])])}`"
        f" on {dt.datetime.now(dt.UTC):%Y-%m-%d %H:%M} UTC (Python {platform.python_version()},"
        f" {platform.machine()}, {args.workers} worker processes on a shared 2-core machine).",
        "",
        "Held out: the layouts below come from this file's generators with seeds"
        f" {SEED_BASE} and up. The default planner's knobs (`{ALGORITHMS[0]}`,"
        " `AssignParams`) were chosen on development layouts from other generators: seeds 0-9"
        " of uniform, clusters and adversarial, 3, 5 and 8 vehicles, paper-size grid. `far` and"
        " `line` were never used for a choice. A `--quick` run of this bench (seeds"
        f" {SEED_BASE}-{SEED_BASE + 2}) served as a smoke test during development; one change"
        " came after it (the hotspot-to-hotspot leg discount, 1 -> 0.5 cover radius, picked"
        " on the development set).",
        "",
        "## The default planner in brief",
        "",
        f"`{ALGORITHMS[0]}` (bee_gcs/optimiser/assign.py) runs an artificial bee colony over"
        " whole plans: a food source is a visiting order per vehicle, its cost the longest"
        " vehicle path (cells, counting a leg to a hotspot's disk as max(0, d - r) from a"
        " vehicle and max(0, d - r/2) between hotspots) plus 1 % of the total. Employed bees"
        " mutate their source with one move sized by a Levy step (or-opt relocation of a run of"
        " 1 + |L| hotspots to its cheapest place in any route, 2-opt, run exchange between two"
        " vehicles, ruin-and-recreate of the 1 + |L| hotspots nearest a random one); onlookers"
        " choose sources with probability proportional to 1 / (1 + cost); greedy acceptance; a"
        " source not improved for `abandon_limit` trials is replaced by a scout (a Levy-sized"
        " ruin-and-recreate of the best plan). The first plan is one tour (nearest neighbour +"
        " 2-opt) cut into balanced runs. *Adaptive LevyWeight* (the paper's future work):"
        " lambda = levy_weight / 3 x clip(c, 0.5, 3), where c = (RMS distance of the open"
        " hotspots to their centroid / their mean nearest-neighbour distance) / (0.82 sqrt(k))"
        " is about 1 for uniformly scattered hotspots and grows for clusters and lines, where"
        " moving whole runs between vehicles pays. Plans are kept warm: covered and removed"
        " hotspots leave every plan, new ones and a lost vehicle's share are inserted where"
        " they cost least; an event (a hotspot added, a vehicle leaving or rejoining, or one"
        " more than a max step off its last setpoint) runs 5 ABC cycles, otherwise 1 cycle"
        " runs every 4 steps (20 at the start); the flown plan changes only for one shorter"
        " by 0.5 cell. Each vehicle flies to the"
        " point of its next hotspot's disk that bends toward the hotspot after, and turns on"
        " the step it covers it. Above 20,000 active vehicles x open hotspots it runs a cheap"
        " mode: persistent nearest claims through a KD-tree (as `greedy`), same flight.",
        "",
    ]
    with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
        if "families" in sections:
            tasks = [
                Task(family, seed, algorithm, args.max_steps, args.oracle_s)
                for family in FAMILIES
                for seed in range(args.seeds)
                for algorithm in ("oracle", *ALGORITHMS, FIXED_LAMBDA)
            ]
            results = pool.map(run_task, tasks, chunksize=1)
            lines += [*verdict_section(results), "", *family_section(results, args.seeds), ""]
        if "levy" in sections:
            path = str(ROOT / "missions" / "paper-20-hotspots.yaml")
            jobs = [
                (path, w, s, args.max_steps) for w in LEVY_WEIGHTS for s in range(args.levy_seeds)
            ]
            levy = pool.map(levy_task, jobs, chunksize=4)
            mission = replace(load_mission(path), limits=Limits(max_steps=args.max_steps))
            draw_heatmaps(levy, mission, args.out.parent / "levy_weight_heatmaps.png")
            claim_jobs = [
                (name, algorithm, seed, args.max_steps)
                for name in CLAIM_MISSIONS
                for algorithm in CLAIM_ALGORITHMS
                for seed in range(args.levy_seeds)
            ]
            claims = pool.map(claim_task, claim_jobs, chunksize=2)
            lines += [
                *levy_section(
                    levy, replace(mission, path="missions/paper-20-hotspots.yaml"), args.levy_seeds
                ),
                "",
                *claims_section(levy, claims, args.levy_seeds, args.max_steps),
                "",
            ]
    if "throughput" in sections:
        paper = load_mission(ROOT / "missions" / "paper-20-hotspots.yaml")
        small_runs, big_steps = (2, 25) if args.quick else (10, 60)
        large_budget_s = 10.0 if args.quick else 20.0
        lines += [
            "## Throughput (one core)",
            "",
            "Planning steps per second: only `planner.step` is timed (the shared final stage,"
            " `avoidance.FinalStage`, included, and without it), over flights from the"
            " co-located start. Paper size: the paper's mission, 5 vehicles x 20 hotspots,"
            f" {small_runs} flights each to completion (at most 300 steps), the planning-heavy"
            " first step included. Large: 1,000 vehicles x 1,000 uniform hotspots on a"
            f" 1,000 x 1,000 grid, one flight of {big_steps} steps: *launch* is steps 1-20 (the"
            " swarm fanning out of one point), *cruise* the rest. Targets: >= 5,000 and >= 20"
            " steps/s. On the large case a planner stops after"
            f" {large_budget_s:g} s of planning (the steps it made are reported). *without APF*:"
            " the same steps with the time spent in the final stage taken out (all steps of the"
            " large flight).",
            "",
            "| algorithm | paper size steps/s | without APF | large, launch steps/s |"
            " large, cruise steps/s | without APF |",
            "|---|---|---|---|---|---|",
        ]
        for algorithm in ALGORITHMS:
            small = throughput(algorithm, paper, steps=300, runs=small_runs, budget_s=20.0)
            big = large_throughput(algorithm, steps=big_steps, budget_s=large_budget_s)
            lines.append(
                f"| {algorithm} | {small.rate():,.0f} | {small.rate_without_final():,.0f} |"
                + _large_cells(big, big_steps, large_budget_s)
            )
        lines.append("")
    lines.append(f"Wall time of this run: {time.perf_counter() - started:.0f} s.")
    args.out.write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
