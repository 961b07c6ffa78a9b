"""Levy-flight steps by Mantegna's algorithm."""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

# Mantegna's construction is accurate for stability indices in this range
# (Mantegna 1994); outside it sigma degenerates (sin(pi) = 0 at beta = 2).
BETA_MIN = 0.3
BETA_MAX = 1.99

# |v| below this would give an infinite step; the planner clamps every move to
# max_step anyway, so any huge finite value has the same effect.
_V_FLOOR = 1e-12


@lru_cache(maxsize=16)
def mantegna_sigma(beta: float) -> float:
    """Standard deviation of the numerator u in Mantegna's u / |v|^(1/beta)."""
    num = math.gamma(1.0 + beta) * math.sin(math.pi * beta / 2.0)
    den = math.gamma((1.0 + beta) / 2.0) * beta * 2.0 ** ((beta - 1.0) / 2.0)
    return float((num / den) ** (1.0 / beta))


def levy_steps(
    rng: np.random.Generator, n: int, *, weight: float, beta: float, dims: int = 2
) -> FloatArray:
    """`n` Levy steps in `dims` dimensions: weight * u / |v|^(1/beta).

    u ~ N(0, sigma^2) with Mantegna's sigma, v ~ N(0, 1).

    The paper's Algorithm 1 writes u, v ~ N(0, 1): that is Mantegna's form at
    beta = 1 (sigma = 1, a Cauchy step); for other beta Mantegna's sigma keeps
    the step a symmetric beta-stable variable.
    """
    u, v = rng.standard_normal((2, n, dims))
    # In place: at swarm sizes each temporary costs as much as the arithmetic.
    np.abs(v, out=v)
    np.maximum(v, _V_FLOOR, out=v)
    np.power(v, 1.0 / beta, out=v)
    u *= weight * mantegna_sigma(beta)
    u /= v
    steps: FloatArray = u
    return steps
