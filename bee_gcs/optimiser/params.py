"""Algorithm knobs: frozen `XxxParams` dataclasses built from the mission and the command line."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any, TypeVar

from bee_gcs.errors import ParamsError

P = TypeVar("P")


def knob(
    default: float,
    *,
    lo: float,
    hi: float = math.inf,
    lo_open: bool = False,
    integer: bool = False,
    doc: str,
) -> Any:
    """A dataclass field for one knob with its valid range [lo, hi] (or (lo, hi] if `lo_open`)."""
    return dataclasses.field(
        default=default,
        metadata={"lo": lo, "hi": hi, "lo_open": lo_open, "integer": integer, "doc": doc},
    )


def build_params(cls: type[P], values: Mapping[str, float]) -> P:
    """`cls` with `values` applied, each checked against its knob's range.

    Raises ParamsError naming `algorithm.params.<knob>` for an unknown knob or a bad value.
    """
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    applied: dict[str, float] = {}
    for key, raw in values.items():
        where = f"algorithm.params.{key}"
        f = fields.get(key)
        if f is None:
            known = ", ".join(sorted(fields))
            raise ParamsError(where, f"unknown knob, expected one of {known} (got {key})")
        if isinstance(raw, bool) or not isinstance(raw, int | float):
            raise ParamsError(where, f"must be a number (got {raw!r})")
        value = float(raw)
        meta = f.metadata
        lo, hi = meta["lo"], meta["hi"]
        below = value <= lo if meta["lo_open"] else value < lo
        if not math.isfinite(value) or below or value > hi:
            bracket = "(" if meta["lo_open"] else "["
            raise ParamsError(where, f"must be in {bracket}{lo:g}, {hi:g}] (got {raw!r})")
        if meta["integer"] and not value.is_integer():
            raise ParamsError(where, f"must be a whole number (got {raw!r})")
        applied[key] = value
    return cls(**applied)
