"""The planners, one interface: `make_planner(name, mission, rng) -> Planner`.

Every algorithm module exposes `NAME` and a factory
`make(mission, rng, *, levy_weight: float, params: Mapping[str, float]) -> Planner`
(`pso.make_levy` for `pso-levy`), imported only when asked for, so one
module's import error cannot take the others down. With `vehicles.payload` or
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

# Name -> (module, factory); the first is the default.
_FACTORIES = {
    "abc-search": ("bee_gcs.optimiser.search", "make"),
    "abc-levy-assign": ("bee_gcs.optimiser.assign", "make"),
    "abc-levy": ("bee_gcs.optimiser.abc_levy", "make"),
    "abc": ("bee_gcs.optimiser.abc", "make"),
    "pso": ("bee_gcs.optimiser.pso", "make"),
    "pso-levy": ("bee_gcs.optimiser.pso", "make_levy"),
    "lawnmower": ("bee_gcs.optimiser.lawnmower", "make"),
    "greedy": ("bee_gcs.optimiser.spiral", "make"),
}
ALGORITHMS: tuple[str, ...] = tuple(_FACTORIES)
DEFAULT_ALGORITHM = ALGORITHMS[0]

__all__ = ["ALGORITHMS", "DEFAULT_ALGORITHM", "Planner", "SortiePlanner", "make_planner"]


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
    factory = _FACTORIES.get(name)
    if factory is None:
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
    make = getattr(importlib.import_module(factory[0]), factory[1])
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
