"""`simulate`'s vehicles on a job of sorties: holds over drops, landings, swaps, take-offs.

Ideal kinematics as in `simulate`, one planning step at a time, plus what a
sortie adds: a DROP holds the vehicle `sorties.hold_steps` steps (down to the
drop altitude, the dwell, back up) and releases its sensor at the end of the
last one; HOME flies it to its landing spot (`fence.landing_spots`, so landings
keep the separation), where it lands and stays `swap_s` (in whole steps), then
takes off with full sensors and battery on its next sortie. The planner is told
each vehicle's supply every step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from bee_gcs import coverage as cov
from bee_gcs import found as fnd
from bee_gcs.drops import Drop
from bee_gcs.mission import Mission
from bee_gcs.optimiser import SortiePlanner
from bee_gcs.optimiser.sorties import Intent, Supply, hold_steps

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]

# A vehicle this near its landing spot (cells) is there.
_AT_HOME = 1e-6


@dataclass
class SortieFleet:
    """The vehicles' sortie state over one simulated run (mutable, owned by the run)."""

    planner: SortiePlanner
    period_s: float
    hold: int  # steps a drop takes, at least one
    swap: int  # steps on the ground between sorties, at least one
    capacity: int
    supply: Supply
    sortie: IntArray  # (n,) each vehicle's sortie, from 1
    hold_left: IntArray  # (n,) steps of the current drop still to hold, 0: none
    hold_row: IntArray  # (n,) the coverage row being dropped at
    ground_left: IntArray  # (n,) steps still on the ground
    drops: list[Drop]
    landings: list[tuple[int, int, float]]  # (vehicle, sortie, seconds airborne) at each landing

    @classmethod
    def start(cls, mission: Mission, planner: SortiePlanner, home: FloatArray) -> SortieFleet:
        n = home.shape[0]
        period = mission.step_period_s
        battery = mission.vehicles.battery
        swap_s = 0.0 if battery is None else battery.swap_s
        model = planner.model
        return cls(
            planner=planner,
            period_s=period,
            hold=max(1, hold_steps(mission)),
            swap=max(1, math.ceil(swap_s / period - 1e-9)),
            capacity=model.capacity,
            supply=Supply.fresh(model, home),
            sortie=np.ones(n, dtype=np.int64),
            hold_left=np.zeros(n, dtype=np.int64),
            hold_row=np.full(n, -1, dtype=np.int64),
            ground_left=np.zeros(n, dtype=np.int64),
            drops=[],
            landings=[],
        )

    @property
    def busy(self) -> bool:
        """Some vehicle holds over a drop or waits on the ground: standing still is work."""
        return bool(np.any(self.hold_left > 0) or np.any(self.supply.on_ground))

    def step(
        self, positions: FloatArray, coverage: cov.CoverageState, active: BoolArray
    ) -> FloatArray:
        """This step's setpoints: the planner's orders, held where a drop or the ground holds."""
        s = self.supply
        orders = self.planner.orders(positions, coverage, active, s)
        setpoints = orders.setpoints.copy()
        sensors, airborne_s, on_ground = (
            s.sensors_left.copy(),
            s.airborne_s.copy(),
            s.on_ground.copy(),
        )
        for i in range(positions.shape[0]):
            if not active[i]:
                continue
            if on_ground[i]:
                setpoints[i] = positions[i]
                self.ground_left[i] -= 1
                if self.ground_left[i] <= 0:
                    on_ground[i], sensors[i], airborne_s[i] = False, self.capacity, 0.0
                    self.sortie[i] += 1
                continue
            airborne_s[i] += self.period_s
            if self.hold_left[i] > 0:
                setpoints[i] = positions[i]
                self.hold_left[i] -= 1
            elif orders.intent[i] == Intent.DROP:
                setpoints[i] = positions[i]
                self.hold_left[i], self.hold_row[i] = self.hold - 1, orders.drop_hotspot[i]
            elif (
                orders.intent[i] == Intent.HOME
                and np.hypot(*(positions[i] - s.home[i])) <= _AT_HOME
            ):
                setpoints[i] = positions[i]
                on_ground[i], self.ground_left[i] = True, self.swap
                self.landings.append((i, int(self.sortie[i]), float(airborne_s[i])))
        self.supply = Supply(sensors, airborne_s, s.home, on_ground)
        return setpoints

    def release(
        self,
        coverage: cov.CoverageState,
        found: fnd.FoundState | None,
        positions: FloatArray,
        *,
        t_s: float,
        step: int,
    ) -> tuple[cov.CoverageState, fnd.FoundState | None]:
        """Release the sensors whose hold ended this step, over rows nobody has placed."""
        due = np.flatnonzero((self.hold_row >= 0) & (self.hold_left == 0))
        sensors = self.supply.sensors_left.copy()
        for i in due.tolist():
            row = int(self.hold_row[i])
            self.hold_row[i] = -1
            if coverage.covered[row] or sensors[i] <= 0:
                continue  # placed meanwhile (a re-plan), or nothing left: the sensor is kept
            xy = positions[i]
            coverage = cov.with_release(coverage, row, vehicle=i, xy=xy, t_s=t_s, step=step)
            if found is not None:
                found = fnd.with_release(
                    found, xy, within=coverage.cover_radius, vehicle=i, t_s=t_s, step=step
                )
            sensors[i] -= 1
            listed = 0 if coverage.search is None else int(np.count_nonzero(coverage.listed[:row]))
            self.drops.append(
                Drop(i, int(self.sortie[i]), row - listed, float(xy[0]), float(xy[1]), t_s)
            )
        s = self.supply
        self.supply = Supply(sensors, s.airborne_s, s.home, s.on_ground)
        return coverage, found
