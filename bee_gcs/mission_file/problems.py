"""Every problem found in one mission file, located and worded for the user."""

from __future__ import annotations

import difflib
from collections.abc import Mapping, Sequence
from typing import Any, TypeVar, get_args

from pydantic import BaseModel, ValidationError

from bee_gcs.errors import Problem
from bee_gcs.mission import nearest_location
from bee_gcs.mission_file.document import Document, describe

# How alike an unknown key and a known one must be to suggest it (difflib's ratio).
_CLOSE = 0.75


def path_str(loc: tuple[str | int, ...]) -> str:
    """('hotspots', 3, 'x') -> 'hotspots[3].x'."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += f".{part}" if out else part
    return out


def _pydantic_message(error: Mapping[str, Any], known: Sequence[str] = ()) -> str:
    kind = error["type"]
    if kind == "missing":
        return "required field is missing"
    if kind == "extra_forbidden":
        key = error["loc"][-1]
        close = difflib.get_close_matches(str(key), known, n=1, cutoff=_CLOSE)
        hint = f", did you mean {close[0]!r}?" if close else ""
        return f"unknown key{hint} (got {describe(key)})"
    msg = str(error["msg"])
    msg = msg[0].lower() + msg[1:] if msg else msg
    return f"{msg} (got {describe(error.get('input'))})"


def known_keys(schema: type[BaseModel], loc: Sequence[str | int]) -> list[str]:
    """The keys `schema` allows in the mapping at `loc` (list indices pass through)."""
    current: Any = schema
    for part in loc:
        if isinstance(part, int):
            continue
        model = _model_in(current)
        if model is None or part not in model.model_fields:
            return []
        current = model.model_fields[part].annotation
    model = _model_in(current)
    return list(model.model_fields) if model is not None else []


def _model_in(annotation: Any) -> type[BaseModel] | None:
    """The model a field's type holds (itself, optional, in a tuple), if any."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in get_args(annotation):
        if (found := _model_in(arg)) is not None:
            return found
    return None


class Problems:
    """Collects problems so that one run reports them all."""

    def __init__(self, path: str, doc: Document) -> None:
        self.path = path
        self.doc = doc
        self.found: list[Problem] = []

    def add(self, field_path: str, message: str, *, at_key: bool = False) -> None:
        """A problem at the value of `field_path` (or at its key, for a key that is wrong)."""
        where = self.doc.key_locations.get(field_path) if at_key else None
        line, column = where or nearest_location(self.doc.locations, field_path)
        self.found.append(Problem(self.path, line, column, field_path, message))

    def add_validation(
        self,
        exc: ValidationError,
        prefix: tuple[str | int, ...] = (),
        *,
        schema: type[BaseModel] | None = None,
    ) -> None:
        """One problem per pydantic error, under the field path `prefix`; with the
        `schema` that failed, an unknown key close to a known one says which."""
        for error in exc.errors():
            loc = prefix + tuple(error["loc"])
            unknown = error["type"] == "extra_forbidden"
            known = known_keys(schema, error["loc"][:-1]) if unknown and schema else []
            self.add(path_str(loc), _pydantic_message(error, known), at_key=unknown)

    def in_order(self) -> list[Problem]:
        """The problems in file order."""
        return sorted(self.found, key=lambda p: (p.line, p.column))


SchemaT = TypeVar("SchemaT", bound=BaseModel)


def validated(
    raw: Any, doc: Document, shown: str, schema: type[SchemaT], what: str
) -> tuple[SchemaT | None, Problems]:
    """`raw` as `schema`, with the problems every file kind shares (None if it is not one).

    Not a mapping, a key given twice, and the schema's own: mission and study files
    word them alike. `what` names the file kind ("a mission is a mapping of keys").
    """
    problems = Problems(shown, doc)
    if not isinstance(raw, dict):
        problems.add("", f"a {what} is a mapping of keys (got {describe(raw)})")
        return None, problems
    for key_path, where in doc.duplicate_keys:
        problems.found.append(Problem(shown, *where, key_path, "key given twice"))
    try:
        return schema.model_validate(raw), problems
    except ValidationError as exc:
        problems.add_validation(exc, schema=schema)
        return None, problems
