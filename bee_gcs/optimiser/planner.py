"""The one interface every algorithm implements."""

from __future__ import annotations

from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from bee_gcs.coverage import CoverageState

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


class Planner(Protocol):
    """Turns measured positions and coverage into the next setpoints (all in grid cells).

    `positions` is (n, 2); `active[i]` is False for a vehicle that is out of the
    plan (lost link, gone home): its row is ignored and its setpoint is its
    position. The result is (n, 2), every row within `max_step` of its position
    and inside the grid. Hotspots may be added or removed between steps: read
    them from `coverage` every time.
    """

    name: str

    def step(
        self, positions: FloatArray, coverage: CoverageState, active: BoolArray
    ) -> FloatArray: ...
