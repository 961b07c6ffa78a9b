"""The file's form of each mission section, derived from the mission's own dataclasses.

A section's keys, types, bounds and defaults are the fields of its dataclass in
`bee_gcs.mission` (bounds as `annotated_types` markers, which pydantic reads);
nothing is declared twice. `FileForm` says only where the file spells a field
differently or gives it in another shape.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, get_args, get_type_hints

from pydantic import BaseModel, ConfigDict, Field, create_model

from bee_gcs.geo import Latitude, Longitude, Origin
from bee_gcs.mission import Algorithm, Grid, Hotspot, Mission

# Strict: "5" is not a number and 5.5 not a count; unknown keys are errors.
_CONFIG = ConfigDict(strict=True, extra="forbid", frozen=True)

LatLon = tuple[Latitude, Longitude]
Ring = tuple[LatLon, ...]


class AreaFile(BaseModel):
    """`search_area`: a polygon the file gives inline or names, and no-fly zones.

    Not a section of the Mission: the Mission holds the checked result in cells
    (mission.SearchArea), which bee_gcs.mission_file.area computes from this.
    """

    model_config = _CONFIG
    polygon: Ring | None = None  # [[lat, lon], ...]
    file: str | None = None  # GeoJSON or KML, relative to the mission file
    no_fly: tuple[Ring, ...] = ()


@dataclass(frozen=True)
class FileForm:
    """Where a section's file form differs from its dataclass, field for field."""

    spelled: Mapping[str, str] = field(default_factory=dict)  # field -> key in the file
    not_in_file: tuple[str, ...] = ()  # fields the loader fills from elsewhere
    extra_keys: Mapping[str, tuple[Any, Any]] = field(
        default_factory=dict
    )  # key -> (type, default)
    # The not-in-file fields computed from the validated file form.
    fields_from: Callable[[Any], dict[str, Any]] = field(default=lambda _m: {})


_FORMS: dict[type, FileForm] = {
    Grid: FileForm(
        not_in_file=("size_x", "size_y"),
        extra_keys={"size": (tuple[int, int], ...)},
        fields_from=lambda m: {"size_x": m.size[0], "size_y": m.size[1]},
    ),
    Origin: FileForm(spelled={"lat_deg": "lat", "lon_deg": "lon"}),
    Algorithm: FileForm(
        not_in_file=("params",),
        extra_keys={"params": (dict[str, float], Field(default_factory=dict))},
        fields_from=lambda m: {"params": tuple(sorted(m.params.items()))},
    ),
    Mission: FileForm(
        not_in_file=("path", "hotspots", "search_area", "locations"),
        extra_keys={
            "hotspots": (tuple[Any, ...] | None, None),
            "hotspots_file": (str | None, None),
            "search_area": (AreaFile | None, None),
        },
    ),
}


def derive(cls: type, form: FileForm | None = None) -> type[BaseModel]:
    """A strict pydantic model of `cls`'s file form (its sections derived in turn)."""
    form = form if form is not None else _FORMS.get(cls, FileForm())
    hints = get_type_hints(cls, include_extras=True)
    keys: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        if f.name in form.not_in_file:
            continue
        kind = hints[f.name]
        factory = f.default_factory
        section = _section(kind)
        if section is kind:
            kind = derive(section)
            factory = kind if factory is not dataclasses.MISSING else factory
        elif section is not None:
            kind = derive(section) | None  # an optional section: absent means off
        if f.default is not dataclasses.MISSING:
            default: Any = f.default
        elif factory is not dataclasses.MISSING:
            default = Field(default_factory=factory)
        else:
            default = ...
        keys[form.spelled.get(f.name, f.name)] = (kind, default)
    keys.update(form.extra_keys)
    model: type[BaseModel] = create_model(f"{cls.__name__}File", __config__=_CONFIG, **keys)
    return model


def build(cls: type, model: BaseModel, **given: Any) -> Any:
    """The frozen `cls` value of a validated file form; `given` fills the not-in-file fields."""
    form = _FORMS.get(cls, FileForm())
    hints = get_type_hints(cls, include_extras=True)
    values = form.fields_from(model) | given
    for f in dataclasses.fields(cls):
        if f.name in values or f.name in form.not_in_file:
            continue
        value = getattr(model, form.spelled.get(f.name, f.name))
        section = _section(hints[f.name])
        if isinstance(value, BaseModel) and section is not None:
            value = build(section, value)
        values[f.name] = value
    return cls(**values)


def _section(kind: Any) -> type | None:
    """The dataclass a field holds: `kind` itself, or X of an optional `X | None`."""
    if dataclasses.is_dataclass(kind) and isinstance(kind, type):
        return kind
    members = [a for a in get_args(kind) if a is not type(None)]
    if len(members) == 1 and dataclasses.is_dataclass(members[0]) and isinstance(members[0], type):
        return members[0]
    return None


MISSION_FILE = derive(Mission)
CELL_HOTSPOT = derive(Hotspot)
HOTSPOT_PROPERTIES = derive(Hotspot, FileForm(not_in_file=("x", "y")))  # of a GeoJSON Point
WGS84_HOTSPOT = derive(
    Hotspot,
    FileForm(
        not_in_file=("x", "y"),
        extra_keys={"lat": (Latitude, ...), "lon": (Longitude, ...)},
    ),
)
