"""The one exception tree: every error is a BeeGcsError, and product code raises no bare ones."""

from __future__ import annotations

import ast
import inspect
from pathlib import Path

import pytest

from bee_gcs import errors
from bee_gcs.errors import BeeGcsError, InternalError, LinkError, LinkTimeoutError, present

ROOT = Path(__file__).resolve().parents[2]
_BARE = {"ValueError", "TypeError", "RuntimeError", "TimeoutError", "KeyError", "Exception"}
# json's parse_constant hook must raise ValueError for json.loads to reject NaN;
# the caller turns it into CommandRejected.
_ALLOWED = {("bee_gcs/mqtt/payloads.py", "_no_constant")}


def test_every_error_class_is_in_the_tree() -> None:
    classes = [
        c for _, c in inspect.getmembers(errors, inspect.isclass) if c.__module__ == errors.__name__
    ]
    exceptions = [c for c in classes if issubclass(c, BaseException)]
    assert exceptions
    assert all(issubclass(c, BeeGcsError) for c in exceptions), exceptions


def test_a_link_timeout_is_a_link_error_and_a_timeout() -> None:
    assert issubclass(LinkTimeoutError, LinkError) and issubclass(LinkTimeoutError, TimeoutError)


def test_present_passes_values_and_names_a_broken_invariant() -> None:
    assert present(0, "zero") == 0
    with pytest.raises(InternalError, match="bug: the plan is missing"):
        present(None, "the plan")


def _offences(path: Path) -> list[str]:
    relative = path.relative_to(ROOT).as_posix()
    tree = ast.parse(path.read_text(encoding="utf-8"))
    found: list[str] = []

    def visit(node: ast.AST, function: str) -> None:
        for child in ast.iter_child_nodes(node):
            name = (
                child.name
                if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef)
                else function
            )
            if isinstance(child, ast.Assert):
                found.append(f"{relative}:{child.lineno}: assert")
            elif isinstance(child, ast.Raise) and child.exc is not None:
                target = child.exc.func if isinstance(child.exc, ast.Call) else child.exc
                if (
                    isinstance(target, ast.Name)
                    and target.id in _BARE
                    and (relative, function) not in _ALLOWED
                ):
                    found.append(f"{relative}:{child.lineno}: raise {target.id}")
            visit(child, name)

    visit(tree, "")
    return found


def test_product_code_raises_from_the_tree_and_asserts_nothing() -> None:
    offences = [o for p in sorted((ROOT / "bee_gcs").rglob("*.py")) for o in _offences(p)]
    assert offences == []
