"""The report of a fixed results table."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib.image

from bee_gcs.sweep.report import write_report
from bee_gcs.sweep.table import ResultsTable


def _row(key: str, algorithm: str, weight: float, seed: int, steps: int | None) -> dict[str, Any]:
    return {
        "key": key,
        "study": "fixed",
        "mission": "paper-20-hotspots",
        "source": "../missions/paper-20-hotspots.yaml",
        "layout": None,
        "algorithm": algorithm,
        "seed": seed,
        "bee_gcs_version": "0.1.0",
        "param.algorithm.levy_weight": weight,
        "covered": 20 if steps is not None else 17,
        "n_hotspots": 20,
        "steps_to_cover_all": steps,
        "time_to_cover_all_s": None if steps is None else steps * 6.25,
        "path_length_m": [100.0, 200.0],
        "min_separation_m": 5.0,
        "metrics_json": "{}",
        "grid_x": 3,
        "grid_y": 2,
        "visits": [seed, 0, 1, 2, 3, 4],
        "run_s": 0.1,
    }


STEPS = {3.0: [40, 50, 60, None], 5.0: [70, 80, 90, 100], 1.5: [55, 65, 75, 85]}

EXPECTED = """\
# Sweep fixed

12 runs (bee-gcs 0.1.0). *completed*: runs that covered every hotspot; *steps*\
 (`steps_to_cover_all`): over the\
 completed runs, the median, its inter-quartile range and a 95 % percentile-bootstrap\
 confidence interval of the median (2,000 resamples, seed 0).

| missions | algorithm | algorithm.levy_weight | completed | median steps | IQR | 95 % CI |\
 median s |
|---|---|---|---|---|---|---|---|
| paper-20-hotspots | abc-levy | 1.5 | 4/4 | 70 | 62.5..77.5 | 55..85 | 437.5 |
| paper-20-hotspots | abc-levy | 3 | 3/4 | 50 | 45..55 | 40..60 | 312.5 |
| paper-20-hotspots | abc-levy | 5 | 4/4 | 85 | 77.5..92.5 | 70..100 | 531.2 |

## The paper's claims

- *LevyWeight 3 is best* (paper-20-hotspots, abc-levy): holds. Best median at 3: 50 steps\
 (95 % CI 40..60; 3/4); at 3: 50 steps (95 % CI 40..60; 3/4).
- *LevyWeight 5 is much slower than 3* (paper-20-hotspots; the paper: x1.54): holds, x1.70\
 here (at 5: 85 steps (95 % CI 70..100; 4/4)).

## Figures

![box_algorithm.levy_weight](box_algorithm.levy_weight.png)
![levy_weight_heatmaps](levy_weight_heatmaps.png)
"""


def test_the_report_of_a_fixed_table(tmp_path: Path) -> None:
    table = ResultsTable(tmp_path)
    for weight, steps in STEPS.items():
        for seed, s in enumerate(steps):
            table.write(_row(f"k{weight:g}-{seed}", "abc-levy", weight, seed, s))
    summary = write_report(table.read(), tmp_path)
    assert summary.read_text() == EXPECTED
    heat = matplotlib.image.imread(tmp_path / "report" / "levy_weight_heatmaps.png")
    assert heat.shape[1] > 2.5 * heat.shape[0]  # a panel per LevyWeight, side by side
    assert (tmp_path / "report" / "box_algorithm.levy_weight.png").stat().st_size > 0
