"""A study's parameters: a mission key or planner knob by its path, set on a Mission value.

`hotspots.sigma_m` sets the field on every hotspot, `hotspots[3].weight` on one;
`algorithm.params.zone_radius` sets a planner knob (the planner checks its name
and range when it is built); everything else names a field of the mission's own
dataclasses, e.g. `algorithm.levy_weight`, `safety.min_separation_m`.
"""

from __future__ import annotations

import dataclasses
import math
import re
from typing import Any

from bee_gcs.errors import ParamsError
from bee_gcs.mission import Mission

# Set elsewhere in the study file, or not a setting of the run at all.
_NOT_PARAMETERS = {
    "name": "a mission's name is not a parameter",
    "path": "a mission's path is not a parameter",
    "locations": "not a mission key",
    "seed": "give seeds in the study's seeds",
    "algorithm.name": "give algorithms in the study's algorithms",
}
# Keys whose numbers may be negative; every other number in a mission is >= 0.
_SIGNED = ("origin.", "start")
_PART = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)|\[(\d+)\]")


def parse_path(path: str) -> tuple[str | int, ...]:
    """'hotspots[3].weight' -> ('hotspots', 3, 'weight'); ParamsError if it is not a path."""
    parts: list[str | int] = []
    for piece in path.split("."):
        if not piece:
            raise ParamsError(
                path, f"not a parameter path like algorithm.levy_weight (got {path!r})"
            )
        pos = 0
        while pos < len(piece):
            match = _PART.match(piece, pos)
            if match is None or (pos == 0) != (match.group(1) is not None):
                raise ParamsError(
                    path, f"not a parameter path like algorithm.levy_weight (got {path!r})"
                )
            parts.append(match.group(1) if match.group(1) else int(match.group(2)))
            pos = match.end()
    return tuple(parts)


def override(mission: Mission, path: str, value: Any) -> Mission:
    """`mission` with the key at `path` set to `value`; ParamsError names what is wrong."""
    parts = parse_path(path)
    dotted = ".".join(str(p) for p in parts[:2])
    for key in (str(parts[0]), dotted):
        if key in _NOT_PARAMETERS:
            raise ParamsError(path, _NOT_PARAMETERS[key])
    if parts[:2] == ("algorithm", "params"):
        if len(parts) != 3 or not isinstance(parts[2], str):
            raise ParamsError(path, "a planner knob is algorithm.params.NAME")
        knobs = dict(mission.algorithm.params)
        knobs[parts[2]] = _number(value, path, signed=False)
        algorithm = dataclasses.replace(mission.algorithm, params=tuple(sorted(knobs.items())))
        return dataclasses.replace(mission, algorithm=algorithm)
    result: Mission = _set(mission, parts, value, path, "the mission")
    return result


def _set(obj: Any, parts: tuple[str | int, ...], value: Any, path: str, where: str) -> Any:
    head, rest = parts[0], parts[1:]
    if isinstance(obj, tuple) and isinstance(head, int):
        if not 0 <= head < len(obj):
            raise ParamsError(path, f"{where} has {len(obj)} entries, no [{head}]")
        item = _set(obj[head], rest, value, path, f"{where}[{head}]") if rest else value
        return (*obj[:head], item, *obj[head + 1 :])
    if isinstance(obj, tuple) and obj and dataclasses.is_dataclass(obj[0]):
        # A key of every entry: hotspots.sigma_m.
        return tuple(_set(item, parts, value, path, where) for item in obj)
    if not (dataclasses.is_dataclass(obj) and isinstance(head, str)):
        raise ParamsError(path, f"unknown parameter: {where} has no key {head!r}")
    names = [f.name for f in dataclasses.fields(obj) if f.name not in ("path", "locations")]
    if head not in names:
        raise ParamsError(
            path,
            f"unknown parameter: {where} has no key {head!r}, expected one of {', '.join(names)}",
        )
    child = getattr(obj, head)
    new = _set(child, rest, value, path, head) if rest else _leaf(child, value, path)
    return dataclasses.replace(obj, **{head: new})  # type: ignore[type-var]


def _leaf(current: Any, value: Any, path: str) -> Any:
    """`value` checked against the kind of the value it replaces."""
    signed = path.startswith(_SIGNED)
    if dataclasses.is_dataclass(current):
        raise ParamsError(path, "a section, not a key: name one of its keys")
    if isinstance(current, bool):
        if not isinstance(value, bool):
            raise ParamsError(path, f"must be true or false (got {value!r})")
        return value
    if isinstance(current, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ParamsError(path, f"must be a whole number (got {value!r})")
        if value < 0 and not signed:
            raise ParamsError(path, f"must be at least 0 (got {value!r})")
        return value
    if isinstance(current, float) or current is None:
        return None if value is None else _number(value, path, signed=signed)
    if isinstance(current, str):
        if not isinstance(value, str):
            raise ParamsError(path, f"must be a string (got {value!r})")
        return value
    if isinstance(current, tuple):
        if not isinstance(value, list | tuple) or len(value) != len(current):
            raise ParamsError(path, f"must be a list of {len(current)} (got {value!r})")
        return tuple(_leaf(c, v, path) for c, v in zip(current, value, strict=True))
    raise ParamsError(path, "not a key a study can set")


def _number(value: Any, path: str, *, signed: bool) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ParamsError(path, f"must be a number (got {value!r})")
    if value < 0 and not signed:
        raise ParamsError(path, f"must be at least 0 (got {value!r})")
    return float(value)
