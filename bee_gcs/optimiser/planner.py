"""The one interface every algorithm implements."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from bee_gcs.coverage import CoverageState
from bee_gcs.optimiser.sorties import Orders, SortieModel, Supply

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


@runtime_checkable
class SortiePlanner(Planner, Protocol):
    """A planner for a job of sorties (`vehicles.payload` or `vehicles.battery` set).

    `orders` is `step` told each vehicle's supply (`sorties.Supply`), answering
    what each is to do as well: SURVEY (fly to the setpoint), DROP at a row
    (over it now: the caller descends, holds, releases and records the release
    with `coverage.with_release`; orders repeated while it does are ignored),
    HOME (fly home and land). A vehicle on the ground is not commanded (its row
    is its position) until the caller reports it airborne with a fresh supply.
    No drop is ever planned that the vehicle could not finish and still be home
    with its reserve. `model` holds the times it plans with (capacity, usable
    flight time, drop hold, swap).
    """

    model: SortieModel

    def orders(
        self, positions: FloatArray, coverage: CoverageState, active: BoolArray, supply: Supply
    ) -> Orders: ...
