"""`bee-gcs simulate`: every seed with ideal kinematics; the metrics, heat map and table."""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import replace
from typing import Any, cast

import numpy as np

from bee_gcs.coverage import CoverageState, listed_only
from bee_gcs.display import stderr_console
from bee_gcs.errors import EXIT_FAILED, EXIT_OK, InputError, ParamsError
from bee_gcs.metrics import document, dumps
from bee_gcs.mission import Mission
from bee_gcs.mission_file import load_mission
from bee_gcs.output_paths import check_output_file
from bee_gcs.report import IMAGE_SUFFIXES, posterior_path, write_heatmap, write_posterior
from bee_gcs.simulate import SimulatedRun, run_once
from bee_gcs.truth import load_truth


def run(args: argparse.Namespace) -> int:
    """`bee-gcs simulate`: the runs, their JSON and heat map, the table; the exit code."""
    if args.json:
        check_output_file("--json", args.json)
    if args.heatmap:
        check_output_file("--heatmap", args.heatmap, suffixes=IMAGE_SUFFIXES)
    mission = load_mission(args.mission)
    truth = None if args.truth is None else load_truth(args.truth, mission)
    algorithm = args.algorithm or mission.algorithm.name
    first = mission.seed if args.seed is None else args.seed
    seeds = list(range(first, first + args.runs))
    runs: list[SimulatedRun] = []
    try:
        with _progress(len(seeds), label=f"{mission.name}: {algorithm}") as advance:
            for seed in seeds:
                runs.append(
                    run_once(
                        mission,
                        seed=seed,
                        algorithm=algorithm,
                        levy_weight=args.levy_weight,
                        max_steps=args.max_steps,
                        truth=truth,
                        keep_posterior=bool(args.heatmap) and not runs,
                    )
                )
                advance()
    except ParamsError as exc:
        raise InputError(str(mission.problem(exc.field, exc.message))) from exc
    doc = document(mission.name, algorithm, [r.metrics for r in runs])
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(dumps(doc), encoding="utf-8")
    if args.heatmap:
        write_heatmap(
            args.heatmap,
            _merged(runs),
            title=f"{mission.name}: {algorithm}",
            covered_runs=np.sum([listed_only(r.coverage).covered for r in runs], axis=0),
            n_runs=len(runs),
        )
        if runs[0].searches:
            write_posterior(
                posterior_path(args.heatmap),
                runs[0].searches,
                step_period_s=mission.step_period_s,
                title=f"{mission.name}: {algorithm}, seed {runs[0].metrics.seed}",
            )
    _print_summary(mission, algorithm, doc)
    if "placed_all" in doc["summary"]:
        if not doc["summary"]["placed_all"]:
            cap = _cap(mission, args.max_steps)
            print(f"bee-gcs: no run placed every true hotspot within {cap} steps", file=sys.stderr)
            return EXIT_FAILED
        return EXIT_OK
    if not doc["summary"]["completed"]:
        print(
            f"bee-gcs: no run covered every hotspot within {_cap(mission, args.max_steps)} steps",
            file=sys.stderr,
        )
        return EXIT_FAILED
    return EXIT_OK


def _cap(mission: Mission, max_steps: int | None) -> int:
    return mission.limits.max_steps if max_steps is None else max_steps


def _merged(runs: Sequence[SimulatedRun]) -> CoverageState:
    """Visits summed over runs; a hotspot counts as covered when every run covered it.

    The heat map's legend says so (covered in all K runs, in some, in none).
    """
    return replace(
        listed_only(runs[0].coverage),
        visits=np.sum([r.coverage.visits for r in runs], axis=0),
        covered=np.all([listed_only(r.coverage).covered for r in runs], axis=0),
    )


@contextmanager
def _progress(total: int, *, label: str) -> Iterator[Callable[[], None]]:
    """A bar counting finished runs on a terminal when there are several; nothing otherwise."""
    if total > 1 and sys.stderr.isatty():
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

        columns = (
            TextColumn("{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("runs done"),
        )
        with Progress(*columns, console=stderr_console(), transient=True) as progress:
            task = progress.add_task(label, total=total)
            yield lambda: progress.advance(task)
    else:
        yield lambda: None


def _print_summary(mission: Mission, algorithm: str, doc: dict[str, object]) -> None:
    runs = cast("list[dict[str, Any]]", doc["runs"])  # as simulate's summary_doc built it
    summary = cast("dict[str, Any]", doc["summary"])
    print(f"mission {mission.name}  algorithm {algorithm}  runs {len(runs)}")
    if "placed_all" in summary and not any(run["n_hotspots"] for run in runs):
        _print_pure_search(runs, summary)
        return
    print(
        f"{'seed':>6} {'covered':>9} {'steps':>7} {'survey_s':>9} {'mission_s':>9} "
        f"{'path_m':>9} {'min_sep_m':>10}"
    )
    for run in runs:
        steps = run["steps_to_cover_all"]
        sep = run["min_separation_m"]
        print(
            f"{run['seed']:>6} {run['covered']:>4}/{run['n_hotspots']:<4} "
            f"{'-' if steps is None else steps:>7} "
            f"{_seconds(run['survey_time_to_cover_all_s']):>9} "
            f"{_seconds(run['mission_time_to_cover_all_s']):>9} "
            f"{sum(run['path_length_m']):>9.0f} "
            f"{'-' if sep is None else f'{sep:.1f}':>10}"
        )
    median_steps = summary["median_steps"]
    print(
        f"completed {summary['completed']}/{len(runs)}"
        f"  median steps {'-' if median_steps is None else f'{median_steps:g}'}"
        f"  median survey time {_seconds(summary['median_survey_time_s'], unit=' s')}"
        f"  median mission time {_seconds(summary['median_mission_time_s'], unit=' s')}"
    )
    if "placed_all" in summary:
        placed = [f"{r['placed']}/{r['n_true']}" for r in runs]
        median_place = summary["median_time_to_place_all_s"]
        print(
            f"searching: sensors placed per run {' '.join(placed)}; every true hotspot in"
            f" {summary['placed_all']}/{len(runs)} runs, median"
            f" {'-' if median_place is None else f'{median_place:.1f} s'}"
        )


def _print_pure_search(runs: list[dict[str, Any]], summary: dict[str, Any]) -> None:
    """A search of nothing listed: no listed hotspot to cover, so the true ones placed and
    the stopping rule (why each run ended, how sure it was that none remains), as fly's
    closing line says."""
    print(
        f"{'seed':>6} {'placed':>9} {'stop':>10} {'residual_p':>11} {'path_m':>9} {'min_sep_m':>10}"
    )
    for run in runs:
        sep = run["min_separation_m"]
        print(
            f"{run['seed']:>6} {run['placed']:>4}/{run['n_true']:<4} {run['stop_reason']:>10} "
            f"{run['residual_p']:>11.4f} {sum(run['path_length_m']):>9.0f} "
            f"{'-' if sep is None else f'{sep:.1f}':>10}"
        )
    reasons = Counter(str(run["stop_reason"]) for run in runs)
    median_place = summary["median_time_to_place_all_s"]
    print(
        f"searching: every true hotspot placed in {summary['placed_all']}/{len(runs)} runs,"
        f" median {'-' if median_place is None else f'{median_place:.1f} s'}; stopped: "
        + ", ".join(f"{reason} {count}/{len(runs)}" for reason, count in sorted(reasons.items()))
    )


def _seconds(value: float | None, *, unit: str = "") -> str:
    return "-" if value is None else f"{value:.1f}{unit}"
