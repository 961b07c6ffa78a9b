"""Each vehicle's sortie in a flight of sorties: sensors left, sortie number, take-off, home.

The state fly's sorties (sorties.py) keep and the rest of the flight reads (the
views, the outputs, the survey, the journal's follower): below the flight's
context, which holds it.
"""

from __future__ import annotations

import asyncio
from dataclasses import dataclass, field

import numpy as np

from bee_gcs.drops import Drop
from bee_gcs.link.commands import Release
from bee_gcs.optimiser import SortiePlanner
from bee_gcs.optimiser.sorties import Supply


@dataclass
class SortieState:
    """Each vehicle's sortie in this flight (mutable, owned by the survey)."""

    planner: SortiePlanner
    how: Release
    capacity: int
    sensors_left: np.ndarray  # (n,)
    sortie: np.ndarray  # (n,) from 1
    takeoff_s: np.ndarray  # (n,) mission seconds of this sortie's take-off
    home_xy: np.ndarray  # (n, 2) cells: where each lands
    busy: dict[int, asyncio.Task[None]] = field(default_factory=dict)  # index -> drop/turnaround
    turning: set[int] = field(default_factory=set)  # on the way home, down, or taking off
    drops: list[Drop] = field(default_factory=list)
    failed_releases: int = 0
    unanswered_releases: int = 0  # no ACK to any try: each sensor counted as gone
    reloaded: dict[int, asyncio.Event] = field(default_factory=dict)  # sysid -> the operator's
    awaiting: set[int] = field(default_factory=set)  # sysids swapped, waiting for `reloaded`
    restored_drops: int = 0  # the first `drops`, an earlier session's (fly --resume)

    def supply(self, now_s: float) -> Supply:
        on_ground = np.zeros(self.sensors_left.shape[0], dtype=np.bool_)
        on_ground[list(self.turning)] = True
        return Supply(
            sensors_left=self.sensors_left.copy(),
            airborne_s=np.maximum(now_s - self.takeoff_s, 0.0),
            home=self.home_xy.copy(),
            on_ground=on_ground,
        )
