"""A study's parameters: a mission key or planner knob by its path, set on a Mission value.

`hotspots.sigma_m` sets the field on every hotspot, `hotspots[3].weight` on one;
`algorithm.params.zone_radius` sets a planner knob (the planner checks its name
and range when it is built); everything else names a field of the mission's own
dataclasses, e.g. `algorithm.levy_weight`, `safety.min_separation_m`, and its
value is checked against that field's type and bounds, as in a mission file.
"""

from __future__ import annotations

import dataclasses
import math
import re
import typing
from typing import Any

import pydantic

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
    """`mission` with the key at `path` set to `value`.

    Raises ParamsError for a path that names no key, pydantic's ValidationError
    for a value the key's type and bounds refuse.
    """
    parts = parse_path(path)
    dotted = ".".join(str(p) for p in parts[:2])
    for key in (str(parts[0]), dotted):
        if key in _NOT_PARAMETERS:
            raise ParamsError(path, _NOT_PARAMETERS[key])
    if parts[:2] == ("algorithm", "params"):
        if len(parts) != 3 or not isinstance(parts[2], str):
            raise ParamsError(path, "a planner knob is algorithm.params.NAME")
        knobs = dict(mission.algorithm.params)
        knobs[parts[2]] = _number(value, path)  # its range is the planner's to check
        algorithm = dataclasses.replace(mission.algorithm, params=tuple(sorted(knobs.items())))
        return dataclasses.replace(mission, algorithm=algorithm)
    result: Mission = _set(mission, parts, value, path, "the mission")
    return result


def _set(obj: Any, parts: tuple[str | int, ...], value: Any, path: str, where: str) -> Any:
    head, rest = parts[0], parts[1:]
    if isinstance(obj, tuple) and isinstance(head, int):
        if not 0 <= head < len(obj):
            raise ParamsError(path, f"{where} has {len(obj)} entries, no [{head}]")
        if not rest:
            raise ParamsError(path, "set a key of the entry, e.g. hotspots[0].weight")
        item = _set(obj[head], rest, value, path, f"{where}[{head}]")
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
    if rest:
        new = _set(child, rest, value, path, head)
    elif dataclasses.is_dataclass(child):
        raise ParamsError(path, "a section, not a key: name one of its keys")
    else:
        # The field's own type and bounds, as the mission file checks them.
        kind = typing.get_type_hints(type(obj), include_extras=True)[head]
        new = pydantic.TypeAdapter(kind).validate_python(value, strict=True)
    return dataclasses.replace(obj, **{head: new})  # type: ignore[type-var]


def _number(value: Any, path: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ParamsError(path, f"must be a number (got {value!r})")
    return float(value)
