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


# Values an alias may expand to: a few anchors nested in each other can otherwise
# ask for billions (the "billion laughs"); no mission needs more than a handful.
MAX_ALIASED_VALUES = 100_000


class _TooManyAliased(Exception):
    pass


class Document:
    """Field paths (`vehicles.connect[0]`) to where they start, and keys given twice.

    Sequences become tuples, the form the mission's frozen values hold; keys
    become strings (a key `5` is then an unknown key "5", not a crash).
    """

    def __init__(self) -> None:
        self.locations: dict[str, tuple[int, int]] = {}
        self.key_locations: dict[str, tuple[int, int]] = {}
        self.duplicate_keys: list[tuple[str, tuple[int, int]]] = []
        self._seen: set[int] = set()
        self._aliased = 0

    def convert(self, node: yaml.Node, path: str, *, aliased: bool = False) -> Any:
        """The value of `node`, recording the location of it and of everything inside it."""
        aliased = aliased or id(node) in self._seen
        self._seen.add(id(node))
        if aliased:
            self._aliased += 1
            if self._aliased > MAX_ALIASED_VALUES:
                raise _TooManyAliased
        self.locations[path] = (node.start_mark.line + 1, node.start_mark.column + 1)
        if isinstance(node, yaml.MappingNode):
            result: dict[str, Any] = {}
            for key_node, value_node in node.value:
                value = _construct(key_node)
                key = value if isinstance(value, str) else describe(value)
                sub = f"{path}.{key}" if path else key
                where = (key_node.start_mark.line + 1, key_node.start_mark.column + 1)
                if key in result:
                    self.duplicate_keys.append((sub, where))
                self.key_locations[sub] = where
                result[key] = self.convert(value_node, sub, aliased=aliased)
            return result
        if isinstance(node, yaml.SequenceNode):
            return tuple(
                self.convert(item, f"{path}[{i}]", aliased=aliased)
                for i, item in enumerate(node.value)
            )
        return _construct(node)


def _not_yaml(shown: str, text: str, exc: BaseException) -> MissionError:
    """One located line for a YAML error (a scanner's mark, or a reader's offset)."""
    mark = getattr(exc, "problem_mark", None)
    position = getattr(exc, "position", None)
    if mark is not None:
        line, column = mark.line + 1, mark.column + 1
    elif isinstance(position, int):
        line = text.count("\n", 0, position) + 1
        column = position - (text.rfind("\n", 0, position) + 1) + 1
    else:
        line, column = 0, 0
    reason = getattr(exc, "problem", None) or getattr(exc, "reason", None) or str(exc)
    reason = str(reason).splitlines()[0] if str(reason) else type(exc).__name__
    return MissionError([Problem(shown, line, column, "", f"not valid YAML: {reason}")])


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
        raise _not_yaml(shown, text, exc) from exc
    except RecursionError as exc:
        problem = Problem(shown, 0, 0, "", "not valid YAML: nested too deeply")
        raise MissionError([problem]) from exc
    except _TooManyAliased as exc:
        problem = Problem(
            shown, 0, 0, "", f"its aliases expand to more than {MAX_ALIASED_VALUES} values"
        )
        raise MissionError([problem]) from exc
    return raw, doc


def describe(value: Any) -> str:
    """A value as the user wrote it, cut to 60 characters, for `(got ...)`."""
    text = json.dumps(value, default=str) if not isinstance(value, str) else repr(value)
    return text if len(text) <= 60 else text[:57] + "..."
