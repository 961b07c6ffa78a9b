"""The planners, one interface: `make_planner(name, mission, rng) -> Planner`.

Every algorithm has its own module, named for it (`abc-levy-assign` is
`abc_levy_assign`), which exposes `NAME` and a factory
`make(mission, rng, *, levy_weight: float, params: Mapping[str, float]) -> Planner`
and is imported only when asked for, so one module's import error cannot take
the others down. The pieces planners share live in modules named for what
they hold (`claims`, `routes`, `colony`, `avoidance`, ...). With `vehicles.payload` or
`vehicles.battery` set, the planner is wrapped in `sortie_planner` and is a
`SortiePlanner` (knobs `colony` and `sortie_*` are its own; `colony` goes to the
wrapped planner too when that has one).
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Mapping

import numpy as np

from bee_gcs.errors import ParamsError
from bee_gcs.mission import Mission
from bee_gcs.optimiser.planner import Planner, SortiePlanner

# The first is the default.
ALGORITHMS: tuple[str, ...] = (
    "abc-search",
    "abc-levy-assign",
    "abc-levy",
    "abc",
    "pso",
    "pso-levy",
    "lawnmower",
    "greedy",
)
DEFAULT_ALGORITHM = ALGORITHMS[0]

__all__ = ["ALGORITHMS", "DEFAULT_ALGORITHM", "Planner", "SortiePlanner", "make_planner"]


def _module_of(name: str) -> str:
    """The module of algorithm `name`: `bee_gcs.optimiser.` and the name, `-` as `_`."""
    return f"{__name__}.{name.replace('-', '_')}"


def make_planner(
    name: str,
    mission: Mission,
    rng: np.random.Generator,
    *,
    levy_weight: float | None = None,
    params: Mapping[str, float] | None = None,
) -> Planner:
    """The planner `name` for `mission`, drawing all its randomness from `rng`.

    Knobs come from `mission.algorithm.params`, overridden by `params`;
    `levy_weight` overrides `mission.algorithm.levy_weight`. Raises ParamsError
    for an unknown algorithm or knob, or a knob out of range.
    """
    if name not in ALGORITHMS:
        raise ParamsError(
            "algorithm.name",
            f"unknown algorithm, expected one of {', '.join(ALGORITHMS)} (got {name})",
        )
    weight = mission.algorithm.levy_weight if levy_weight is None else levy_weight
    if (
        isinstance(weight, bool)
        or not isinstance(weight, int | float)
        or not (math.isfinite(weight) and weight >= 0.0)
    ):
        raise ParamsError("algorithm.levy_weight", f"must be a number >= 0 (got {weight!r})")
    knobs = dict(mission.algorithm.params)
    knobs.update(params or {})
    if "levy_weight" in knobs:
        # One place for lambda, so that an explicit --levy-weight always wins.
        raise ParamsError(
            "algorithm.params.levy_weight",
            f"set it as algorithm.levy_weight (got {knobs['levy_weight']!r})",
        )
    make = importlib.import_module(_module_of(name)).make
    if mission.vehicles.payload is None and mission.vehicles.battery is None:
        planner: Planner = make(mission, rng, levy_weight=float(weight), params=knobs)
        return planner
    from bee_gcs.optimiser import sortie_planner

    mine, theirs = sortie_planner.knobs_of(knobs)
    try:
        inner: Planner = make(mission, rng, levy_weight=float(weight), params=theirs)
    except ParamsError as exc:
        # `colony` is the sortie planner's ablation; a wrapped planner without one ignores it.
        if exc.field != "algorithm.params.colony":
            raise
        theirs.pop("colony")
        inner = make(mission, rng, levy_weight=float(weight), params=theirs)
    return sortie_planner.make(mission, inner, rng, levy_weight=float(weight), params=mine)
