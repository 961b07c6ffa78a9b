"""Every problem found in one mission file, located and worded for the user."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, TypeVar

from pydantic import BaseModel, ValidationError

from bee_gcs.errors import Problem
from bee_gcs.mission import nearest_location
from bee_gcs.mission_file.document import Document, describe


def path_str(loc: tuple[str | int, ...]) -> str:
    """('hotspots', 3, 'x') -> 'hotspots[3].x'."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += f".{part}" if out else part
    return out


def _pydantic_message(error: Mapping[str, Any]) -> str:
    kind = error["type"]
    if kind == "missing":
        return "required field is missing"
    if kind == "extra_forbidden":
        return f"unknown key (got {describe(error['loc'][-1])})"
    msg = str(error["msg"])
    msg = msg[0].lower() + msg[1:] if msg else msg
    return f"{msg} (got {describe(error.get('input'))})"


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

    def add_validation(self, exc: ValidationError, prefix: tuple[str | int, ...] = ()) -> None:
        """One problem per pydantic error, under the field path `prefix`."""
        for error in exc.errors():
            loc = prefix + tuple(error["loc"])
            self.add(
                path_str(loc), _pydantic_message(error), at_key=error["type"] == "extra_forbidden"
            )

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
        problems.add_validation(exc)
        return None, problems
