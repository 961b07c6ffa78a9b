"""Sorties: what a vehicle carries and has left, what it is told, and what a sortie costs.

The values the planning core and its callers (`simulate`, `fly`, `replay`) share:
`Supply` (each vehicle's sensors and battery time, told to the planner), `Orders`
(setpoints and what each vehicle is to do there), and `SortieModel`, the
arithmetic of one vehicle's remaining job: a sequence of hotspots split into
sorties by its sensors and its battery, each sortie home with the reserve left
(`split`). All in grid cells and seconds; pure numpy.

A vehicle's sequence is cut optimally (the split of route-first split-second
routing, Prins 2004): the first sortie continues from where the vehicle is with
what it has left, every later one starts at its home after a swap with full
sensors and a full battery. The cost of a sequence is the time its last sensor
is released.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from numpy.typing import NDArray

from bee_gcs.mission import Mission

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]


class Intent(IntEnum):
    """What a vehicle is to do at its setpoint."""

    SURVEY = 0  # fly there (towards a drop, or searching)
    DROP = 1  # over `drop_hotspot` now: descend, hold, release, climb back (the caller does it)
    HOME = 2  # the sortie is over: fly home and land (on the ground: stay there)


@dataclass(frozen=True)
class Supply:
    """What each vehicle has left in this sortie, as the caller knows it. Arrays (n,)."""

    sensors_left: IntArray
    airborne_s: FloatArray  # seconds since this sortie's take-off
    home: FloatArray  # (n, 2) cells: where each vehicle lands
    on_ground: BoolArray  # between sorties: not commanded until airborne again

    @classmethod
    def fresh(cls, model: SortieModel, home: FloatArray) -> Supply:
        """Every vehicle just taken off with full sensors and a full battery."""
        home = np.asarray(home, dtype=np.float64).reshape(-1, 2)
        n = home.shape[0]
        return cls(
            sensors_left=np.full(n, model.capacity, dtype=np.int64),
            airborne_s=np.zeros(n),
            home=home.copy(),
            on_ground=np.zeros(n, dtype=np.bool_),
        )


@dataclass(frozen=True)
class Orders:
    """The planner's answer: per vehicle a setpoint (cells), an Intent, the row to drop at."""

    setpoints: FloatArray  # (n, 2)
    intent: IntArray  # (n,) Intent values
    drop_hotspot: IntArray  # (n,) coverage row, -1 unless intent is DROP


# Capacity without a payload: a pass places, so a sortie is limited by its battery only.
_UNLIMITED = 1 << 30


@dataclass(frozen=True)
class SortieModel:
    """The times of one vehicle's job, as `simulate` flies them (cells, seconds)."""

    capacity: int  # sensors per sortie
    usable_s: float  # flight time of one sortie, the reserve left out
    swap_s: float  # on the ground between sorties
    hold_s: float  # one drop: descent, dwell, climb, in whole planning steps
    speed: float  # cells per second at cruise speed
    margin_s: float  # added to every leg: a leg is flown in whole planning steps
    drop_radius: float  # cells: a vehicle this near a hotspot is over it
    releases: bool  # a payload: a hotspot is placed by a release only

    @classmethod
    def for_mission(cls, mission: Mission) -> SortieModel:
        payload, battery = mission.vehicles.payload, mission.vehicles.battery
        period = mission.step_period_s
        return cls(
            capacity=_UNLIMITED if payload is None else payload.sensors,
            usable_s=mission.limits.max_flight_time_s if battery is None else battery.usable_s,
            swap_s=0.0 if battery is None else battery.swap_s,
            hold_s=hold_steps(mission) * period,
            speed=mission.cruise_speed_mps / mission.grid.cell_m,
            margin_s=period,
            drop_radius=(
                mission.cover_radius
                if payload is None
                else min(mission.cover_radius, payload.drop_tolerance_m / mission.grid.cell_m)
            ),
            releases=payload is not None,
        )

    def leg_s(self, cells: float) -> float:
        """Time to fly `cells`, rounded up to whole steps."""
        return cells / self.speed + self.margin_s

    def split(self, seq: list[int], start: Start, dist: list[list[float]]) -> Split:
        """The best cut of `seq` into sorties (module docstring); `dist[a][b]` in cells."""
        n_seq = len(seq)
        if n_seq == 0:
            return Split(0.0, 0)
        inf = math.inf
        cap, usable, hold, swap = self.capacity, self.usable_s, self.hold_s, self.swap_s
        legs = [0.0] + [self.leg_s(dist[a][b]) for a, b in itertools.pairwise(seq)]
        home = [self.leg_s(start.from_home[h]) for h in seq]
        ready = [inf] * (n_seq + 1)  # ready[i]: home, swapped, seq[:i] placed
        first = [0] * (n_seq + 1)  # the first sortie's length on the way to ready[i]
        best, best_first = inf, 0
        if start.on_ground:
            ready[0] = start.wait_s
        else:
            ready[0] = start.now_home_s + swap
            t = 0.0
            left = start.energy_s
            for j in range(min(start.sensors, n_seq)):
                t += (self.leg_s(start.from_here[seq[0]]) if j == 0 else legs[j]) + hold
                if t + home[j] > left:
                    break
                if t + home[j] + swap < ready[j + 1]:
                    ready[j + 1], first[j + 1] = t + home[j] + swap, j + 1
                if j + 1 == n_seq and t < best:
                    best, best_first = t, j + 1
        for i in range(n_seq):
            if ready[i] == inf:
                continue
            t = ready[i]
            for j in range(i, min(i + cap, n_seq)):
                t += (home[j] if j == i else legs[j]) + hold
                if t - ready[i] + home[j] > usable:
                    break
                if j + 1 == n_seq:
                    if t < best:
                        best, best_first = t, first[i]
                elif t + home[j] + swap < ready[j + 1]:
                    ready[j + 1], first[j + 1] = t + home[j] + swap, first[i]
        return Split(best, best_first)


@dataclass(frozen=True)
class Start:
    """Where one vehicle's remaining job starts (cells, seconds)."""

    from_here: list[float]  # cells from its position to every hotspot id
    from_home: list[float]  # cells from its home to every hotspot id
    now_home_s: float  # time to fly home from here
    energy_s: float  # flight time left in this sortie
    sensors: int
    on_ground: bool
    wait_s: float  # on the ground: expected time until it can take off


@dataclass(frozen=True)
class Split:
    done_s: float  # when the last sensor is released (inf: the sequence cannot be flown)
    first: int  # how many of the sequence the current sortie places (0: home now)


def hold_steps(mission: Mission) -> int:
    """Planning steps one drop holds a vehicle: down to the drop altitude, dwell, back up."""
    payload = mission.vehicles.payload
    if payload is None:
        return 0
    climb_m = max(0.0, mission.survey_altitude_m - payload.drop_altitude_m)
    seconds = payload.dwell_s + 2.0 * climb_m / mission.cruise_speed_mps
    return math.ceil(seconds / mission.step_period_s - 1e-9)
