"""The planners, one interface: `make_planner(name, mission, rng) -> Planner`.

Every algorithm module exposes `NAME` and
`make(mission, rng, *, levy_weight: float, params: Mapping[str, float]) -> Planner`
and is imported only when asked for, so one module's import error cannot take
the others down.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Mapping

import numpy as np

from bee_gcs.errors import ParamsError
from bee_gcs.mission import Mission
from bee_gcs.optimiser.planner import Planner

# Name -> module; the first is the default.
_MODULES = {
    "abc-levy-assign": "bee_gcs.optimiser.assign",
    "abc-levy": "bee_gcs.optimiser.abc_levy",
    "abc": "bee_gcs.optimiser.abc",
    "pso": "bee_gcs.optimiser.pso",
    "pso-levy": "bee_gcs.optimiser.pso",
    "lawnmower": "bee_gcs.optimiser.lawnmower",
    "greedy": "bee_gcs.optimiser.greedy",
}
ALGORITHMS: tuple[str, ...] = tuple(_MODULES)
DEFAULT_ALGORITHM = ALGORITHMS[0]

__all__ = ["ALGORITHMS", "DEFAULT_ALGORITHM", "Planner", "make_planner"]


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
    module_name = _MODULES.get(name)
    if module_name is None:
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
    module = importlib.import_module(module_name)
    if name == "pso-levy":
        planner: Planner = module.make_levy(mission, rng, levy_weight=float(weight), params=knobs)
    else:
        planner = module.make(mission, rng, levy_weight=float(weight), params=knobs)
    return planner
