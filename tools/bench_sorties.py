"""Benchmark the sortie planner (issue 20) -> build/bench_sorties/results.json and a table.

Jobs (every vehicle with `payload.sensors` sensors and a 20 min battery, reserve 0.25,
3 min swap; time to place all in `simulate`, drop holds and swaps counted):

  paper      the paper mission (20 hotspots, 5 vehicles), 2 sensors each
  100ha      1 km x 1 km (100 x 100 cells of 10 m), 60 uniform hotspots, 6 vehicles x 4
  <family>   the bench families (bee_gcs/sweep/families.py, layouts 1000 and up), 2 each

Per job: the default (`colony` 1) and its ablation (`colony` 0) over the seeds, and
the OR-tools multi-trip oracle (tools/oracle.py `solve_sorties`) flown on the same
kinematics by the same planner (`fly_routes`, its sorties cut by the same split).
Targets: default median <= 1.15 x the oracle's, 100 % placed; the colony beats its
ablation by a paired median >= 5 % on the capacitated families; and the planner's
steps per second (CPU, time.process_time) at the 100 ha size. Small by default for a
shared 2-core machine: `--seeds`, `--layouts`, `--oracle-s`.
"""

from __future__ import annotations

import argparse
import json
import os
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

from bee_gcs.coverage import CoverageState
from bee_gcs.mission import Algorithm, Battery, Grid, Hotspot, Limits, Mission, Payload, Vehicles
from bee_gcs.mission_file import load_mission
from bee_gcs.optimiser import SortiePlanner, make_planner
from bee_gcs.optimiser.sortie_planner import SortiesPlanner
from bee_gcs.optimiser.sorties import Orders, SortieModel, Supply
from bee_gcs.simulate import run_once
from bee_gcs.sweep.families import FAMILIES, family_mission

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "build" / "bench_sorties"
LAYOUT_SEED = 1000
CAP_STEPS = 20000


def job(mission: Mission, sensors: int, name: str) -> Mission:
    vehicles = replace(
        mission.vehicles,
        payload=Payload(sensors=sensors),
        battery=Battery(endurance_s=1200.0, reserve=0.25, swap_s=180.0),
    )
    return replace(
        mission,
        name=name,
        vehicles=vehicles,
        algorithm=Algorithm(name="abc-levy-assign"),
        limits=Limits(max_steps=CAP_STEPS),
    )


def hundred_ha(layout: int) -> Mission:
    rng = np.random.default_rng([layout, 100])
    xy = rng.uniform(0, 99, (60, 2))
    base = Mission(
        name="100ha",
        path="<bench 100ha>",
        grid=Grid(100, 100, cell_m=10.0),
        start=(50.0, 0.0),
        hotspots=tuple(Hotspot(float(x), float(y)) for x, y in np.round(xy, 2)),
        vehicles=Vehicles(6),
    )
    return job(base, 4, f"100ha-{layout}")


def jobs(layouts: int) -> list[tuple[str, Mission]]:
    out = [("paper", job(load_mission(ROOT / "missions/paper-20-hotspots.yaml"), 2, "paper"))]
    out += [("100ha", hundred_ha(LAYOUT_SEED + i)) for i in range(layouts)]
    for family in FAMILIES:
        for i in range(layouts):
            m = family_mission(family, LAYOUT_SEED + i)
            out.append((family, job(m, 2, m.name)))
    return out


class Timed:
    """A SortiePlanner that counts the CPU time of its orders."""

    def __init__(self, inner: SortiePlanner) -> None:
        self._inner = inner
        self.name = inner.name
        self.model: SortieModel = inner.model
        self.cpu_s = 0.0
        self.calls = 0

    def step(self, positions: FloatArray, coverage: CoverageState, active: BoolArray) -> FloatArray:
        return self._inner.step(positions, coverage, active)

    def orders(
        self, positions: FloatArray, coverage: CoverageState, active: BoolArray, supply: Supply
    ) -> Orders:
        t = time.process_time()
        out = self._inner.orders(positions, coverage, active, supply)
        self.cpu_s += time.process_time() - t
        self.calls += 1
        return out


def fly(mission: Mission, seed: int, *, colony: int, routes: Any = None) -> dict[str, Any]:
    planner = make_planner(
        mission.algorithm.name, mission, np.random.default_rng(seed), params={"colony": colony}
    )
    assert isinstance(planner, SortiesPlanner)
    if routes is not None:
        planner.fly_routes([list(r) for r in routes])
    timed = Timed(planner)
    run = run_once(mission, seed=seed, planner=timed)
    extra = run.metrics.extra
    fleet = run.fleet
    assert fleet is not None
    # Per vehicle its sorties' hotspots, as flown: the oracle's hint.
    order = tuple(
        tuple(
            tuple(d.hotspot for d in fleet.drops if d.vehicle == v and d.sortie == k)
            for k in sorted({d.sortie for d in fleet.drops if d.vehicle == v})
        )
        for v in range(mission.vehicles.count)
    )
    return {
        "order": order,
        "time_s": extra["mission_time_to_place_all_s"],
        "placed": extra["sensors_placed"],
        "to_place": len(mission.hotspots),
        "sorties": extra["sorties"],
        "steps_per_s": timed.calls / timed.cpu_s if timed.cpu_s > 0 else None,
    }


def bench(seeds: int, layouts: int, oracle_s: float) -> list[dict[str, Any]]:
    rows = []
    for family, mission in jobs(layouts):
        model = SortieModel.for_mission(mission)
        xy = np.array([[h.x, h.y] for h in mission.hotspots])
        default = [fly(mission, s, colony=1) for s in range(seeds)]
        sol = oracle.solve_sorties(
            mission.start,
            xy,
            n_vehicles=mission.vehicles.count,
            model=model,
            time_limit_s=oracle_s,
            hint=default[0].pop("order"),
        )
        flown = fly(mission, 0, colony=0, routes=sol.routes)
        row: dict[str, Any] = {
            "family": family,
            "job": mission.name,
            "hotspots": len(mission.hotspots),
            "vehicles": mission.vehicles.count,
            "sensors": model.capacity,
            "oracle_model_s": round(sol.makespan_s, 2),
            "oracle": flown,
            "default": default,
            "ablation": [fly(mission, s, colony=0) for s in range(seeds)],
        }
        for r in [flown, *default, *row["ablation"]]:
            r.pop("order", None)
        rows.append(row)
        d = statistics.median(r["time_s"] or float("inf") for r in row["default"])
        a = statistics.median(r["time_s"] or float("inf") for r in row["ablation"])
        print(f"{mission.name:16} default {d:8.1f}  colony 0 {a:8.1f}  oracle {flown['time_s']}")
    return rows


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    ratios, gains, placed, total = [], [], 0, 0
    for row in rows:
        times = [r["time_s"] for r in row["default"]]
        placed += sum(r["placed"] for r in row["default"])
        total += sum(r["to_place"] for r in row["default"])
        if row["oracle"]["time_s"] and all(times):
            ratios.append(statistics.median(times) / row["oracle"]["time_s"])
        if row["family"] in FAMILIES:
            for on, off in zip(row["default"], row["ablation"], strict=True):
                if on["time_s"] and off["time_s"]:
                    gains.append((off["time_s"] - on["time_s"]) / off["time_s"])
    speed = [r["steps_per_s"] for row in rows if row["family"] == "100ha" for r in row["default"]]
    return {
        "median_default_over_oracle": round(statistics.median(ratios), 4) if ratios else None,
        "worst_default_over_oracle": round(max(ratios), 4) if ratios else None,
        "placed_fraction": round(placed / total, 4) if total else None,
        "colony_paired_median_gain": round(statistics.median(gains), 4) if gains else None,
        "colony_pairs": len(gains),
        "steps_per_s_100ha": round(statistics.median(speed), 1) if speed else None,
    }


def _met(ok: bool) -> str:
    return "yes" if ok else "**no**"


def markdown(summary: dict[str, Any], rows: list[dict[str, Any]], command: str, load: str) -> str:
    """docs/BENCHMARKS_SORTIES.md: the targets, then every job."""
    ratio = summary["median_default_over_oracle"]
    gain = summary["colony_paired_median_gain"]
    placed = summary["placed_fraction"]
    lines = [
        "# Sortie planner benchmark (issue 20)",
        "",
        "Written by `tools/bench_sorties.py` (its docstring says what each job is).",
        f"Command: `{command}`. Machine: 2 cores, shared with other work while it ran",
        f"(load average {load} at the start); CPU figures are `time.process_time`.",
        "",
        "Time to place all: `simulate`'s time of the last release, drop holds, ways home",
        "and swaps included. The capacitated families are `bee_gcs/sweep/families.py`'s",
        "layouts 1000 and up with 2 sensors per vehicle; the colony's paired median is over",
        "their (layout, seed) pairs. The oracle is OR-tools' multi-trip routing",
        "(tools/oracle.py `solve_sorties`: sensors, battery with the way home, drop and",
        "swap times, the release time of the last sensor the objective) searched for half",
        "its time from its own first solution and for half from the default's seed-0",
        "sorties as flown, the one releasing the last sensor sooner kept; its routes are",
        "then flown by the same planner (`fly_routes`, sorties cut by the same split) on",
        "the same kinematics. Short OR-tools time limits and few seeds, for a shared",
        "machine: a longer search could only lower the oracle's figures.",
        "",
        "What this shows and what not: the oracle starts from the default's own plan, so",
        "a ratio of 1.0 says OR-tools' guided local search found nothing better in its",
        "time, not that the default is optimal. Its own search alone does badly on the",
        "larger jobs in so little time (on 100ha-1001 it left 38 of the 60 hotspots to",
        "one vehicle: about 4,400 s), which is why it is hinted.",
        "",
        "| target | figure | met |",
        "|---|---|---|",
        f"| default median time to place all <= 1.15 x the oracle's (median over jobs) "
        f"| x{ratio} (worst job x{summary['worst_default_over_oracle']}) "
        f"| {_met(ratio is not None and ratio <= 1.15)} |",
        f"| 100 % placed | {100 * placed:.1f} % | {_met(placed == 1.0)} |",
        f"| colony beats its ablation (`colony: 0`) by a paired median >= 5 % on the "
        f"capacitated families ({summary['colony_pairs']} pairs) | {100 * gain:.1f} % "
        f"| {_met(gain is not None and gain >= 0.05)} |",
        f"| planning steps/s (CPU) at 100 ha (60 hotspots, 6 vehicles x 4) "
        f"| {summary['steps_per_s_100ha']} | (no target) |",
        "",
        "| job | hotspots x vehicles x sensors | default median s | colony 0 median s "
        "| oracle s | default / oracle | colony gain, paired median | sorties (default) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        on = [r["time_s"] for r in row["default"]]
        off = [r["time_s"] for r in row["ablation"]]
        o = row["oracle"]["time_s"]
        known = all(on) and all(off)
        gains = [(a - b) / a for a, b in zip(off, on, strict=True)] if known else []
        med = statistics.median(on) if all(on) else None
        lines.append(
            f"| {row['job']} | {row['hotspots']} x {row['vehicles']} x {row['sensors']} "
            f"| {med} | {statistics.median(off) if all(off) else None} | {o} "
            f"| {round(med / o, 3) if med and o else None} "
            f"| {round(100 * statistics.median(gains), 1) if gains else None} % "
            f"| {statistics.median(r['sorties'] for r in row['default'])} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3, help="planner seeds per job")
    parser.add_argument("--layouts", type=int, default=2, help="layouts per family and 100ha")
    parser.add_argument("--oracle-s", type=float, default=5.0, help="OR-tools time per job")
    parser.add_argument("--out", type=Path, default=OUT / "results.json")
    parser.add_argument("--doc", type=Path, help="also write this markdown (the docs' page)")
    args = parser.parse_args(argv)
    load = ", ".join(f"{v:.1f}" for v in os.getloadavg())
    rows = bench(args.seeds, args.layouts, args.oracle_s)
    summary = summarise(rows)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"summary": summary, "rows": rows}, indent=2) + "\n")
    if args.doc is not None:
        command = "python tools/bench_sorties.py " + " ".join(argv or sys.argv[1:])
        args.doc.write_text(markdown(summary, rows, command, load))
    print(json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
