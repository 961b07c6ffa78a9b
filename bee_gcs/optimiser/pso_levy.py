"""`pso-levy`: `pso` plus the Levy step lambda u |v|^(-1/beta) in the position update.

The hybrid the paper reports as performing poorly. Its swarm and knobs are
`pso`'s (`pso.PsoParams`; `levy_weight` and `levy_beta` matter only here).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from bee_gcs.mission import Mission
from bee_gcs.optimiser.pso import PsoPlanner

NAME = "pso-levy"


def make(
    mission: Mission,
    rng: np.random.Generator,
    *,
    levy_weight: float,
    params: Mapping[str, float],
) -> PsoPlanner:
    """The `pso-levy` planner."""
    return PsoPlanner(mission, rng, levy_weight=levy_weight, params=params, name=NAME, levy=True)
