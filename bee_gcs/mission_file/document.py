"""A YAML document as plain Python values, with the line and column of every field path."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import yaml

from bee_gcs.errors import MissionError, Problem

_CONSTRUCTOR = yaml.SafeLoader("")


def _construct(node: yaml.Node) -> Any:
    return _CONSTRUCTOR.construct_object(node, deep=True)


class Document:
    """Field paths (`vehicles.connect[0]`) to where they start, and keys given twice.

    Sequences become tuples, the form the mission's frozen values hold.
    """

    def __init__(self) -> None:
        self.locations: dict[str, tuple[int, int]] = {}
        self.key_locations: dict[str, tuple[int, int]] = {}
        self.duplicate_keys: list[tuple[str, tuple[int, int]]] = []

    def convert(self, node: yaml.Node, path: str) -> Any:
        """The value of `node`, recording the location of it and of everything inside it."""
        self.locations[path] = (node.start_mark.line + 1, node.start_mark.column + 1)
        if isinstance(node, yaml.MappingNode):
            result: dict[Any, Any] = {}
            for key_node, value_node in node.value:
                key = _construct(key_node)
                sub = f"{path}.{key}" if path else str(key)
                where = (key_node.start_mark.line + 1, key_node.start_mark.column + 1)
                if key in result:
                    self.duplicate_keys.append((sub, where))
                self.key_locations[sub] = where
                result[key] = self.convert(value_node, sub)
            return result
        if isinstance(node, yaml.SequenceNode):
            return tuple(self.convert(item, f"{path}[{i}]") for i, item in enumerate(node.value))
        return _construct(node)


def read_document(path: Path, shown: str) -> tuple[Any, Document]:
    """The file's values and their locations; MissionError if it is unreadable or not YAML."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise MissionError([Problem(shown, 0, 0, "", f"cannot read the file ({exc})")]) from exc
    doc = Document()
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
        raw = doc.convert(root, "") if root is not None else None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line, column = (mark.line + 1, mark.column + 1) if mark else (0, 0)
        reason = getattr(exc, "problem", None) or str(exc)
        raise MissionError([Problem(shown, line, column, "", f"not valid YAML: {reason}")]) from exc
    return raw, doc


def describe(value: Any) -> str:
    """A value as the user wrote it, cut to 60 characters, for `(got ...)`."""
    text = json.dumps(value, default=str) if not isinstance(value, str) else repr(value)
    return text if len(text) <= 60 else text[:57] + "..."
