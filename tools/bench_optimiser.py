"""Benchmark every planner from the studies in studies/, run by `bee-gcs sweep`, plus throughput.

Writes docs/BENCHMARKS_OPTIMISER.md (with the command and the date) and the
LevyWeight heat maps (docs/levy_weight_heatmaps.png). Every planner run is a
row of a `bee-gcs sweep` results table (studies/families.yaml,
families-fixed-levy.yaml, levy-weight.yaml, paper-claims.yaml, zone-radius.yaml);
this script adds the OR-tools oracle on the families' layouts (tools/oracle.py),
the lower bound, and the throughput of tools/bench_speed.py, side by side with
another source tree's code when given `--baseline TREE`.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import math
import multiprocessing
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_speed import Timing, _large_cells

from bee_gcs import coverage as cov
from bee_gcs.mission import Mission
from bee_gcs.optimiser import ALGORITHMS, DEFAULT_ALGORITHM
from bee_gcs.optimiser.planner import Planner
from bee_gcs.sweep.claims import baseline_claims, levy_claims
from bee_gcs.sweep.families import FAMILIES, family_mission
from bee_gcs.sweep.report import group_table, heatmaps
from bee_gcs.sweep.stats import groups, metric_of
from bee_gcs.sweep.table import ResultsTable

ROOT = Path(__file__).resolve().parents[1]
STUDIES = ROOT / "studies"
FIXED_LAMBDA = "abc-levy-assign, fixed LevyWeight"
# The planners held to the quality targets: the assignment planner and the default.
TARGETED = tuple(dict.fromkeys(("abc-levy-assign", DEFAULT_ALGORITHM)))


def sweep(study: str, out: Path, *, workers: int) -> list[dict[str, Any]]:
    """`bee-gcs sweep studies/STUDY.yaml` into `out`/STUDY (resuming what is there); its rows."""
    where = out / study
    command = [sys.executable, "-m", "bee_gcs", "sweep", str(STUDIES / f"{study}.yaml")]
    command += ["--out", str(where), "--workers", str(workers), "--resume"]
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL)
    rows: list[dict[str, Any]] = ResultsTable(where).read().to_pylist()
    return rows


# -- the oracle on the families' layouts --------------------------------------------------------


def fly(mission: Mission, planner: Planner) -> int | None:
    """simulate's loop for a planner outside the registry: steps to cover all, None at the cap."""
    n = mission.vehicles.count
    positions = np.tile(np.asarray(mission.start, dtype=np.float64), (n, 1))
    active = np.ones(n, dtype=np.bool_)
    coverage = cov.for_mission(mission)
    for step in range(1, mission.limits.max_steps + 1):
        setpoints = planner.step(positions, coverage, active)
        coverage = cov.advance(
            coverage, positions, setpoints, t_s=step * mission.step_period_s, step=step
        )
        positions = setpoints
        if coverage.all_covered:
            return step
    return None


def oracle_task(args: tuple[str, int, float]) -> tuple[str, int, int | None, float]:
    """(family, layout, flown steps, model steps) of the OR-tools routes on one layout."""
    import oracle

    family, layout, time_limit_s = args
    mission = family_mission(family, layout)
    xy = np.array([[h.x, h.y] for h in mission.hotspots])
    sol = oracle.solve(
        mission.start,
        xy,
        n_vehicles=mission.vehicles.count,
        cover_radius=mission.cover_radius,
        time_limit_s=time_limit_s,
    )
    flown = fly(mission, oracle.RoutePlanner(mission, sol.routes))
    return family, layout, flown, float(oracle.model_steps(sol, mission.max_step))


def lower_bound(mission: Mission) -> int:
    """ceil(max_k(|h_k - start| - r) / max_step): no vehicle can reach the farthest disk sooner."""
    xy = np.array([[h.x, h.y] for h in mission.hotspots])
    far = float(np.max(np.linalg.norm(xy - np.asarray(mission.start), axis=1)))
    return max(1, math.ceil((far - mission.cover_radius) / mission.max_step - 1e-9))


# -- report ------------------------------------------------------------------------------------


def _median(values: Sequence[float]) -> float:
    return statistics.median(values) if values else math.nan


def _fmt(x: float | None, digits: int = 1) -> str:
    return "—" if x is None or math.isnan(x) else f"{x:.{digits}f}"


def family_sections(
    rows: Sequence[Mapping[str, Any]],
    fixed: Sequence[Mapping[str, Any]],
    oracle: Sequence[tuple[str, int, int | None, float]],
) -> list[str]:
    """The default against its targets, then every planner's completion and ratios."""
    flown = {(f, s): steps for f, s, steps, _ in oracle}
    results: dict[str, dict[tuple[str, int], int | None]] = {"oracle": flown}
    for algorithm in ALGORITHMS:
        results[algorithm] = {
            (str(r["source"]), int(r["layout"])): r["steps_to_cover_all"]
            for r in rows
            if r["algorithm"] == algorithm
        }
    results[FIXED_LAMBDA] = {
        (str(r["source"]), int(r["layout"])): r["steps_to_cover_all"] for r in fixed
    }
    layouts = sorted({int(r["layout"]) for r in rows})
    verdicts = ["## The default planner and abc-levy-assign against their targets", ""]
    table = [
        "## Families",
        "",
        f"`bee-gcs sweep studies/families.yaml` (and `families-fixed-levy.yaml`): {len(layouts)}"
        f" layouts per family (seeds {layouts[0]}..{layouts[-1]}; 3, 5 or 8 vehicles; 10, 20"
        " or 40 hotspots; start (50, 0); cover radius 3; max step 5), one run per layout and"
        " algorithm, seeded with the layout's seed. *steps*: median steps to cover every"
        " hotspot over the completed runs; *x LB*: median of steps / the lower bound"
        " ceil(max_k(|h_k - start| - r) / max_step); *x oracle*: median of steps / the"
        " oracle's flown steps on the same layout (OR-tools min-max routes flown with the same"
        " disk-aware flight; tools/oracle.py). *oracle (model)* is the oracle's route model"
        " alone, ceil(makespan / max_step), which does not pay for turning or for the step"
        f" granularity. *{FIXED_LAMBDA}* is the default with `adaptive_levy: 0` (the mission's"
        " LevyWeight as given), the ablation of the adaptive LevyWeight.",
        "",
        "| family | algorithm | completed | steps | x LB | x oracle |",
        "|---|---|---|---|---|---|",
    ]
    for family in FAMILIES:
        bound = {s: lower_bound(family_mission(family, s)) for s in layouts}
        for algorithm, steps in results.items():
            mine = {s: v for (f, s), v in steps.items() if f == family}
            done = [v for v in mine.values() if v is not None]
            lb = [v / bound[s] for s, v in mine.items() if v is not None]
            orc = [v / flown[(family, s)] for s, v in mine.items() if v and flown.get((family, s))]
            name = f"**{algorithm}**" if algorithm in TARGETED else algorithm
            table.append(
                f"| {family} | {name} | {len(done)}/{len(mine)} | {_fmt(_median(done))} |"
                f" {_fmt(_median(lb), 2)} | {_fmt(_median(orc), 2)} |"
            )
        model = [m for f, _, _, m in oracle if f == family]
        table.append(f"| {family} | oracle (model) | — | {_fmt(_median(model))} | | |")
        med_oracle = _median([v for (f, _), v in flown.items() if f == family and v is not None])
        greedy = _median([v for (f, _), v in results["greedy"].items() if f == family and v])
        for algorithm in TARGETED:
            mine = [v for (f, _), v in results[algorithm].items() if f == family]
            med = _median([v for v in mine if v is not None])
            done_all = all(v is not None for v in mine)
            ratio = med / med_oracle
            verdicts.append(
                f"- {family}, {algorithm}: {sum(v is not None for v in mine)}/{len(mine)} covered"
                f" all; median {med:g} steps against the oracle's {med_oracle:g} (x{ratio:.2f},"
                f" target <= 1.25: {'met' if ratio <= 1.25 and done_all else 'MISSED'}); greedy"
                f" {greedy:g} ({'ahead' if med < greedy else 'NOT ahead'})."
            )
    return [*verdicts, "", *table]


def study_section(title: str, command: str, rows: Sequence[Mapping[str, Any]]) -> list[str]:
    metric = metric_of(rows)
    head = f"`{command}`: {len(rows)} runs; *steps* are `{metric}`."
    return [f"## {title}", "", head, "", *group_table(groups(rows, metric))]


def throughput_section(
    baseline: Path | None, *, quick: bool, algorithms: Sequence[str], compare: Sequence[str]
) -> list[str]:
    """Each algorithm timed in a fresh process per tree, alternating, so both see the same load."""
    env_base = {k: v for k, v in os.environ.items() if not k.startswith("OPENBLAS_")}
    lines = [
        "## Throughput (one core)",
        "",
        "Planning steps per second: only `planner.step` is timed (the shared final stage,"
        " `avoidance.FinalStage`, included, and without it), over flights from the"
        " co-located start (tools/bench_speed.py). Paper size: the paper's mission,"
        " 5 vehicles x 20 hotspots, flights to completion (at most 300 steps), the"
        " planning-heavy first step included, the best of three repeats. Large: 1,000"
        " vehicles x 1,000 uniform hotspots"
        " on a 1,000 x 1,000 grid: *launch* is steps 1-20 (the swarm fanning out of one"
        " point), *cruise* the rest; a planner stops after its planning budget (the steps it"
        " made are reported). *without APF*: the same steps, the final stage's time taken"
        " out. Targets: >= 5,000 and >= 20 steps/s."
        + (
            f" *baseline* is the code of `{baseline}` ({_commit(baseline)}), run in the"
            " same bench, alternating with this tree. Times are the CPU time of the"
            " planner's process (time.process_time), so that other work on this shared"
            " machine does not count as planning."
            if baseline
            else ""
        ),
        "",
        "| algorithm | code | paper size steps/s | without APF | large, launch steps/s |"
        " large, cruise steps/s | without APF |",
        "|---|---|---|---|---|---|---|",
    ]
    for algorithm in algorithms:
        trees = [("this tree", ROOT)]
        if baseline is not None and algorithm in compare:
            trees.append(("baseline", baseline))
        for label, tree in trees:
            env = dict(env_base, PYTHONPATH=str(tree))
            command = [sys.executable, str(ROOT / "tools" / "bench_speed.py"), algorithm]
            out = subprocess.run(
                command + (["--quick"] if quick else []),
                env=env,
                cwd=tree,
                check=True,
                capture_output=True,
                text=True,
            ).stdout
            got = json.loads(out.splitlines()[-1])
            small = _timing(got["small"])
            big = None if got["large"] is None else _timing(got["large"])
            lines.append(
                f"| {algorithm} | {label} | {small.rate():,.0f} |"
                f" {small.rate_without_final():,.0f} |"
                + _large_cells(big, got["big_steps"], got["budget_s"])
            )
    return lines


def _commit(tree: Path) -> str:
    """The commit a source tree is at, as the baseline is named in the report."""
    done = subprocess.run(
        ["git", "-C", str(tree), "log", "-1", "--format=commit %h"],
        capture_output=True,
        text=True,
        check=False,
    )
    return done.stdout.strip() or "not a git tree"


def _timing(got: Mapping[str, Any]) -> Timing:
    return Timing(tuple(got["step_s"]), float(got["final_s"]))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="throughput only briefly")
    parser.add_argument("--oracle-s", type=float, default=2.0, help="OR-tools time per layout")
    parser.add_argument("--workers", type=int, default=2, help="sweep workers (default 2)")
    parser.add_argument("--results", type=Path, help="keep the sweeps' results here (resumed)")
    parser.add_argument("--baseline", type=Path, help="another tree's code for the throughput")
    parser.add_argument(
        "--algorithms", default=",".join(ALGORITHMS), help="throughput of these (default: all)"
    )
    parser.add_argument(
        "--compare",
        default="abc-levy-assign,abc-levy,abc",
        help="of those, the ones also timed on --baseline (default: the three with targets)",
    )
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "BENCHMARKS_OPTIMISER.md")
    parser.add_argument(
        "--sections",
        default="families,levy,zone,uncertainty,throughput",
        help="comma-separated subset",
    )
    args = parser.parse_args(argv)
    sections = set(args.sections.split(","))
    started = time.perf_counter()
    scratch = tempfile.TemporaryDirectory(prefix="bench-optimiser-")
    results = args.results or Path(scratch.name)
    lines = [
        "# Optimiser benchmarks",
        "",
        f"Made by `{' '.join(['python', 'tools/bench_optimiser.py', *(argv or sys.argv[1:])])}`"
        f" on {dt.datetime.now(dt.UTC):%Y-%m-%d %H:%M} UTC (Python {platform.python_version()},"
        f" {platform.machine()}, {args.workers} sweep workers on a shared 2-core machine)."
        " Every planner run below is a row of a `bee-gcs sweep` of a study in `studies/`.",
        "",
        "Held out: the family layouts come from bee_gcs/sweep/families.py with seeds 1000"
        " and up. `abc-levy-assign`'s knobs (`AssignParams`) were chosen"
        " on development layouts from other generators: seeds 0-9 of uniform, clusters and"
        " adversarial, 3, 5 and 8 vehicles, paper-size grid. `far` and `line` were never used"
        " for a choice. docs/ALGORITHM.md describes the default planner.",
        "",
    ]
    if "families" in sections:
        rows = sweep("families", results, workers=args.workers)
        fixed = sweep("families-fixed-levy", results, workers=args.workers)
        layouts = sorted({(str(r["source"]), int(r["layout"])) for r in rows})
        jobs = [(f, s, args.oracle_s) for f, s in layouts]
        with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
            oracle = pool.map(oracle_task, jobs, chunksize=1)
        lines += [*family_sections(rows, fixed, oracle), ""]
    if "levy" in sections:
        levy = sweep("levy-weight", results, workers=args.workers)
        claims = sweep("paper-claims", results, workers=args.workers)
        heat = heatmaps(levy, args.out.parent / "levy_weight_heatmaps.png")
        lines += [
            *study_section(
                "The paper's LevyWeight study (`abc-levy`, the paper's mission)",
                "bee-gcs sweep studies/levy-weight.yaml",
                levy,
            ),
            "",
            f"![heat maps]({heat.name if heat else ''})",
            "",
            *study_section(
                "The paper's baselines", "bee-gcs sweep studies/paper-claims.yaml", claims
            ),
            "",
            "### The paper's claims",
            "",
            *levy_claims(groups(levy)),
            *baseline_claims(groups(claims)),
            "",
        ]
    if "zone" in sections:
        zone = sweep("zone-radius", results, workers=args.workers)
        title = "The no-hotspot-zone radius (`abc-levy`)"
        lines += [*study_section(title, "bee-gcs sweep studies/zone-radius.yaml", zone), ""]
    if "uncertainty" in sections:
        found = sweep("uncertainty", results, workers=args.workers)
        title = "Hotspot position uncertainty (`hotspots.sigma_m`)"
        lines += [*study_section(title, "bee-gcs sweep studies/uncertainty.yaml", found), ""]
    if "throughput" in sections:
        lines += [
            *throughput_section(
                args.baseline,
                quick=args.quick,
                algorithms=args.algorithms.split(","),
                compare=args.compare.split(","),
            ),
            "",
        ]
    lines.append(f"Wall time of this run: {time.perf_counter() - started:.0f} s.")
    args.out.write_text("\n".join(lines) + "\n")
    scratch.cleanup()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
