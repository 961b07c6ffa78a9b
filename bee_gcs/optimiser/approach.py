"""Flying a plan: setpoints toward each vehicle's next hotspot disk, bending toward the one after.

A vehicle need not reach a hotspot, only pass within its cover radius: it aims
at the point of the disk on the bisector of the directions to itself and to
the hotspot after, and on the step it covers one it turns toward the next as
far as still covering it allows.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

# Directions tried, between "at the disk" and "at the next hotspot", on the step
# a vehicle covers a hotspot.
_TURN_FRACTIONS = np.linspace(1.0, 0.0, 9)  # the last (0) is straight at the disk
_TURN_KEEP = 1.0 - _TURN_FRACTIONS


def fly_plan(
    positions: FloatArray,
    firsts_xy: FloatArray,
    seconds_xy: FloatArray,
    *,
    max_step: float,
    aim_radius: float,
) -> FloatArray:
    """Setpoints that reach each vehicle's next hotspot disk, bending toward the one after.

    `firsts_xy[i]` is vehicle i's next hotspot (nan: hold position), `seconds_xy[i]`
    the one after (nan: none). The vehicle aims at the point `aim_radius` from
    the next hotspot on the bisector toward itself and the one after; on the step
    it reaches that disk it turns toward the one after as far as still passing
    within `aim_radius` allows. Used by `abc-levy-assign` and the bench's oracle.
    """
    setpoints = positions.copy()
    busy = np.flatnonzero(~np.isnan(firsts_xy[:, 0]))
    if busy.size == 0:
        return setpoints
    # Points as complex numbers: a 2-D vector operation is one numpy call, not two or three,
    # which is most of the cost at a few vehicles (this runs every step).
    p, h1, h2 = _complex(positions[busy]), _complex(firsts_xy[busy]), _complex(seconds_xy[busy])
    has2 = ~np.isnan(h2.real)
    h2 = np.where(has2, h2, h1)
    back = _unit(p - h1)
    bend = back + _unit(h2 - h1)  # without a second hotspot h2 - h1 is zero, so is its unit
    bend = np.where(np.abs(bend) > 1e-9, bend, back)
    to_aim_v = h1 + aim_radius * _unit(bend) - p
    to_aim = np.abs(to_aim_v)
    out = p + to_aim_v * (np.minimum(to_aim, max_step) / np.maximum(to_aim, 1e-12))
    near = has2 & (to_aim < max_step)
    if near.any():
        # Candidate directions from "at the disk" (always covers) to "at the one after";
        # take the one nearest the latter that still passes within aim_radius.
        pn = p[near, None]
        u1 = _unit(to_aim_v[near])[:, None]
        u2 = _unit(h2[near, None] - pn)
        ab = _unit(_TURN_KEEP * u1 + _TURN_FRACTIONS * u2 + 1e-9 * u1) * max_step
        rel = h1[near, None] - pn
        t = np.minimum(
            np.maximum((rel * ab.conj()).real / np.maximum(ab.real**2 + ab.imag**2, 1e-12), 0.0),
            1.0,
        )
        ok = np.abs(rel - t * ab) <= aim_radius
        ok[:, -1] = True
        out[near] = (pn + ab)[np.arange(ok.shape[0]), np.argmax(ok, axis=1)]
    setpoints[busy] = np.column_stack((out.real, out.imag))
    return setpoints


def _complex(xy: FloatArray) -> ComplexArray:
    """(m, 2) points as m complex numbers x + iy."""
    result: ComplexArray = np.ascontiguousarray(xy, dtype=np.float64).view(np.complex128)[:, 0]
    return result


def _unit(v: ComplexArray) -> ComplexArray:
    """Unit vectors; a zero vector stays zero."""
    result: ComplexArray = v / np.maximum(np.abs(v), 1e-12)
    return result
