"""`pso`: the paper's particle swarm baseline (and the swarm `pso-levy` adds its Levy step to).

Every vehicle follows a particle: by default a virtual one, initialised
uniformly at random over the grid as in standard PSO, which the vehicle flies
toward at `max_step` per step (knob `particles = 0` makes the vehicles'
measured positions the particles, all starting at the launch point). The
paper's update,
v <- omega v + c1 r1 (p_i - x_i) + c2 r2 (g - x_i) and x <- x + v, with the
velocity limited to `max_step` (the classic v_max), over the paper's fitness
(the weight of the open hotspots within r). Personal bests are re-scored every
step, as covered hotspots stop counting. `pso-levy` (`pso_levy`) is this
swarm with the Levy term in the position update.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from bee_gcs.coverage import CoverageState
from bee_gcs.mission import Mission
from bee_gcs.optimiser.avoidance import FinalStage
from bee_gcs.optimiser.levy import BETA_MAX, BETA_MIN, levy_steps
from bee_gcs.optimiser.params import build_params, knob
from bee_gcs.optimiser.spatial import clip_grid, limit_step, weight_within

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

NAME = "pso"


@dataclass(frozen=True)
class PsoParams:
    """Knobs of `pso` and `pso-levy` (`levy_weight` and `levy_beta` only matter to the latter)."""

    omega: float = knob(0.7, lo=0.0, hi=1.0, doc="inertia weight")
    c1: float = knob(1.5, lo=0.0, hi=4.0, doc="cognitive coefficient (toward the personal best)")
    c2: float = knob(1.5, lo=0.0, hi=4.0, doc="social coefficient (toward the global best)")
    fitness_radius: float = knob(
        0.0, lo=0.0, doc="fitness radius r (cells); 0: the mission's cover radius"
    )
    levy_weight: float = knob(3.0, lo=0.0, doc="pso-levy: lambda, the paper's LevyWeight")
    levy_beta: float = knob(1.5, lo=BETA_MIN, hi=BETA_MAX, doc="pso-levy: Levy stability index")
    particles: float = knob(
        1.0,
        lo=0.0,
        hi=1.0,
        integer=True,
        doc="0: the particles are the vehicles' measured positions; 1: virtual particles "
        "initialised at random over the grid, which the vehicles fly toward",
    )


def pso_update(
    x: FloatArray,
    v: FloatArray,
    pbest: FloatArray,
    gbest: FloatArray,
    rng: np.random.Generator,
    *,
    omega: float,
    c1: float,
    c2: float,
    v_max: float = np.inf,
) -> tuple[FloatArray, FloatArray]:
    """One PSO update of positions `x` and velocities `v` (rows are particles); returns (x, v)."""
    # rng.random is rng.uniform(0, 1) to the bit (0 + 1 * u, one double each), at half the cost.
    r1 = rng.random(x.shape)
    r2 = rng.random(x.shape)
    v_new = omega * v + c1 * r1 * (pbest - x) + c2 * r2 * (gbest - x)
    if math.isfinite(v_max):
        v_new = limit_step(v_new, np.zeros_like(v_new), v_max)
    x_new: FloatArray = x + v_new
    return x_new, v_new


class PsoPlanner:
    """PSO (optionally with the Levy term) over the paper's coverage fitness."""

    def __init__(
        self,
        mission: Mission,
        rng: np.random.Generator,
        *,
        levy_weight: float,
        params: Mapping[str, float],
        name: str,
        levy: bool,
    ) -> None:
        """`params` are `PsoParams` knobs; `levy` adds the Levy term (`pso-levy`)."""
        self.name = name
        self._levy = levy
        self._rng = rng
        self._p = p = build_params(PsoParams, {"levy_weight": levy_weight, **params})
        self._final = FinalStage.for_mission(mission)
        self._radius = p.fitness_radius or float(mission.cover_radius)
        self._virtual = int(p.particles) == 1
        self._v = np.zeros((0, 2))
        self._x = np.zeros((0, 2))
        self._pbest = np.zeros((0, 2))

    def step(self, positions: FloatArray, coverage: CoverageState, active: BoolArray) -> FloatArray:
        positions = np.asarray(positions, dtype=np.float64)
        active = np.asarray(active, dtype=np.bool_)
        n = positions.shape[0]
        if self._v.shape[0] != n:
            self._v = self._rng.uniform(-self._final.max_step, self._final.max_step, (n, 2))
            if self._virtual:
                hi = np.array(self._final.grid_shape, dtype=np.float64) - 1.0
                self._x = self._rng.uniform(0.0, hi, (n, 2))
            self._pbest = self._x.copy() if self._virtual else positions.copy()
        idx = active.nonzero()[0]
        desired = positions.copy()
        open_mask = ~coverage.covered
        open_xy, open_w = coverage.hotspots_xy[open_mask], coverage.weights[open_mask]
        if idx.size and open_xy.shape[0]:
            x = self._x[idx] if self._virtual else positions[idx]
            moved = self._move(idx, x, open_xy, open_w)
            desired[idx] = moved
            if self._virtual:
                self._x[idx] = clip_grid(moved, self._final.grid_shape)
        return self._final(desired, positions, active)

    def _move(
        self, idx: NDArray[np.int64], x: FloatArray, open_xy: FloatArray, open_w: FloatArray
    ) -> FloatArray:
        p = self._p
        pbest = self._pbest[idx]
        # One fitness evaluation serves the particles and their personal bests.
        both = weight_within(np.concatenate((x, pbest)), open_xy, open_w, self._radius)
        f_x, f_p = both[: idx.size], both[idx.size :]
        better = f_x > f_p
        pbest[better] = x[better]
        f_p[better] = f_x[better]
        gbest = pbest[int(f_p.argmax())]
        x_new, v_new = pso_update(
            x,
            self._v[idx],
            pbest,
            gbest,
            self._rng,
            omega=p.omega,
            c1=p.c1,
            c2=p.c2,
            v_max=self._final.max_step,
        )
        if self._levy:
            x_new += levy_steps(self._rng, idx.size, weight=p.levy_weight, beta=p.levy_beta)
        self._pbest[idx] = pbest
        self._v[idx] = v_new
        return x_new


def make(
    mission: Mission,
    rng: np.random.Generator,
    *,
    levy_weight: float,
    params: Mapping[str, float],
) -> PsoPlanner:
    """The `pso` planner."""
    return PsoPlanner(mission, rng, levy_weight=levy_weight, params=params, name=NAME, levy=False)
