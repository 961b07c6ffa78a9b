"""Planning throughput: steps/s of `planner.step`, paper size and 1,000 vehicles, one core.

Run by tools/bench_optimiser.py. With `--json` it prints the timings of the
bee_gcs it imports, so the bench can run it once per source tree (today's code
through PYTHONPATH=OLD_TREE, and this tree) and put both on one table.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from queue import Empty
from typing import Any

import numpy as np

from bee_gcs import coverage as cov
from bee_gcs.coverage import for_mission
from bee_gcs.mission import Grid, Hotspot, Mission, Vehicles
from bee_gcs.mission_file import load_mission
from bee_gcs.optimiser import ALGORITHMS, avoidance, make_planner

# Seconds past the planning budget a large-case child may take to finish its last step.
_LARGE_GRACE_S = 25.0
PAPER = Path(__file__).resolve().parents[1] / "missions" / "paper-20-hotspots.yaml"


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
        t0 = time.process_time()
        out = original(self, *a, **k)
        final_s[0] += time.process_time() - t0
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
                t0 = time.process_time()
                setpoints = planner.step(positions, coverage, active)
                step_s.append(time.process_time() - t0)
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


def measure(algorithm: str, *, quick: bool) -> dict[str, Any]:
    """Paper-size and large-case timings of `algorithm`, as plain values."""
    small_runs, big_steps = (2, 25) if quick else (10, 60)
    budget_s = 10.0 if quick else 20.0
    paper = load_mission(PAPER)
    # The best of three: on a shared machine the least-disturbed repeat is the code's own speed.
    small = min(
        (throughput(algorithm, paper, steps=300, runs=small_runs, budget_s=20.0) for _ in range(3)),
        key=lambda t: sum(t.step_s),
    )
    big = large_throughput(algorithm, steps=big_steps, budget_s=budget_s)
    return {
        "algorithm": algorithm,
        "small": asdict(small),
        "large": None if big is None else asdict(big),
        "big_steps": big_steps,
        "budget_s": budget_s,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("algorithms", nargs="*", default=list(ALGORITHMS))
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args(argv)
    for algorithm in args.algorithms:
        print(json.dumps(measure(algorithm, quick=args.quick)), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
