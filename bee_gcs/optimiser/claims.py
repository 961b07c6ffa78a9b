"""Who goes where without a plan: stable hotspot ids and persistent nearest claims.

`HotspotTable` gives every hotspot an id that survives additions and removals
(the routing colonies' plans are sequences of them); `claim_nearest` matches
vehicles to distinct hotspots, closest pairs first; `NearestClaims` keeps each
vehicle's claim until its hotspot is covered or removed (or the vehicle
leaves the plan), so a vehicle never dithers between two hotspots at equal
distance. That is the `greedy` planner with exact estimates and the cheap
mode of `abc-levy-assign` on problems too big for its colony.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from bee_gcs.optimiser.spatial import nearest

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]

# Neighbours asked of the KD-tree per vehicle in the first claiming round; later
# rounds widen it for the vehicles whose nearest hotspots were all taken.
_CLAIM_NEIGHBOURS = 8


class HotspotTable:
    """Stable ids for hotspots, keyed by position, so indices survive additions and removals."""

    def __init__(self) -> None:
        self._ids: dict[tuple[float, float], int] = {}
        self._xy: list[tuple[float, float]] = []
        self._xy_array: FloatArray = np.zeros((0, 2))
        self._last: FloatArray | None = None
        self._last_ids: IntArray = np.zeros(0, dtype=np.int64)
        self.version = 0  # bumped whenever a hotspot is first seen

    def ids(self, hotspots_xy: FloatArray) -> IntArray:
        """The stable id of every row of `hotspots_xy`."""
        # CoverageState arrays are never mutated in place: the same object means the same rows.
        if hotspots_xy is self._last:
            return self._last_ids
        out = np.empty(hotspots_xy.shape[0], dtype=np.int64)
        for row, (x, y) in enumerate(hotspots_xy.tolist()):
            key = (round(x, 6), round(y, 6))
            found = self._ids.get(key)
            if found is None:
                found = len(self._xy)
                self._ids[key] = found
                self._xy.append((x, y))
                self.version += 1
            out[row] = found
        self._last, self._last_ids = hotspots_xy, out
        return out

    @property
    def size(self) -> int:
        return len(self._xy)

    @property
    def xy(self) -> FloatArray:
        """Positions of every hotspot ever seen, indexed by id."""
        if self._xy_array.shape[0] != len(self._xy):
            self._xy_array = np.asarray(self._xy, dtype=np.float64).reshape(-1, 2)
        return self._xy_array


def member(ids: IntArray, of: IntArray, size: int) -> BoolArray:
    """`np.isin(ids, of)` for ids in [-1, size) (-1: none, never a member), by a lookup table."""
    table = np.zeros(size + 1, dtype=np.bool_)  # the last slot stands for -1
    table[of] = True
    table[-1] = False
    result: BoolArray = table[ids]
    return result


def claim_nearest(vehicle_xy: FloatArray, hotspot_xy: FloatArray) -> IntArray:
    """Match vehicles to distinct hotspots, closest pairs first; -1 for a vehicle left without one.

    Pairs come from a KD-tree's nearest neighbours (widened for the vehicles that
    lose every candidate), so this is the greedy matching up to ties beyond the
    neighbours asked for, without the full distance matrix. Vehicles at one
    point (the whole swarm at launch) share one preference list and are matched
    as a group, lowest index first.
    """
    m, k = vehicle_xy.shape[0], hotspot_xy.shape[0]
    claim = np.full(m, -1, dtype=np.int64)
    if m == 0 or k == 0:
        return claim
    # Complex numbers sort by real then imaginary part: the order of np.unique(axis=0) on
    # (x, y) rows, at a fraction of its cost.
    keys, group = np.unique(vehicle_xy[:, 0] + 1j * vehicle_xy[:, 1], return_inverse=True)
    points = np.column_stack((keys.real, keys.imag))
    by_group = np.argsort(group.reshape(-1), kind="stable")
    bounds = np.searchsorted(group.reshape(-1)[by_group], np.arange(1, keys.size))
    members = [part.tolist() for part in np.split(by_group, bounds)]
    tree = cKDTree(hotspot_xy)
    taken = np.zeros(k, dtype=np.bool_)
    pending = np.arange(points.shape[0])
    extra = _CLAIM_NEIGHBOURS
    while pending.size and not taken.all():
        want = max(len(members[g]) for g in pending.tolist())
        n_neigh = min(k, want + extra)
        dist, idx = tree.query(points[pending], k=n_neigh)
        dist = np.asarray(dist).reshape(pending.size, n_neigh)
        idx = np.asarray(idx).reshape(pending.size, n_neigh)
        grp = np.repeat(pending, n_neigh)
        order = np.lexsort((idx.ravel(), grp, dist.ravel()))
        for g, h in zip(grp[order].tolist(), idx.ravel()[order].tolist(), strict=True):
            if members[g] and not taken[h]:
                claim[members[g].pop(0)] = h
                taken[h] = True
        pending = np.array([g for g in pending.tolist() if members[g]], dtype=np.int64)
        if n_neigh == k:
            break
        extra *= 4
    return claim


class NearestClaims:
    """Each vehicle's claim on the nearest open hotspot no other vehicle has claimed, kept."""

    def __init__(self, table: HotspotTable, vehicles: int) -> None:
        self._table = table
        self._claims = np.full(vehicles, -1, dtype=np.int64)  # stable ids, -1: none

    def clear(self) -> None:
        self._claims[:] = -1

    def targets(
        self, positions: FloatArray, open_ids: IntArray, open_xy: FloatArray, active: BoolArray
    ) -> IntArray:
        """The hotspot id each vehicle flies to, -1 for an inactive one.

        `open_ids` are the ids of the open hotspots and `open_xy` their positions.
        A claim lapses when its hotspot is no longer open or its vehicle leaves the
        plan; vehicles left without an unclaimed hotspot fly to the nearest open one.
        """
        n = positions.shape[0]
        if self._claims.size != n:
            grown = np.full(n, -1, dtype=np.int64)
            grown[: min(n, self._claims.size)] = self._claims[:n]
            self._claims = grown
        size = self._table.size
        self._claims[~active | ~member(self._claims, open_ids, size)] = -1
        free = np.flatnonzero(active & (self._claims < 0))
        if free.size:
            unclaimed = np.flatnonzero(~member(open_ids, self._claims, size))
            got = claim_nearest(positions[free], open_xy[unclaimed])
            ok = got >= 0
            self._claims[free[ok]] = open_ids[unclaimed[got[ok]]]
        spare = np.flatnonzero(active & (self._claims < 0))
        firsts = self._claims.copy()
        if spare.size:
            _, idx = nearest(positions[spare], open_xy)
            firsts[spare] = open_ids[idx]
        firsts[~active] = -1
        return firsts
