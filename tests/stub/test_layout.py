"""The stub's layout: modules named for what they hold, no import circle, none too big."""

from __future__ import annotations

from pathlib import Path

import grimp

STUB = Path(__file__).resolve().parents[2] / "sitl_stub"
MAX_LINES = 400


def test_no_stub_module_imports_one_that_imports_it_back() -> None:
    graph = grimp.build_graph("sitl_stub", cache_dir=None)
    circles = [
        (a, b)
        for a in sorted(graph.modules)
        for b in sorted(graph.find_modules_directly_imported_by(a))
        if graph.chain_exists(importer=b, imported=a)
    ]
    assert circles == []


def test_the_stub_never_imports_the_gcs() -> None:
    graph = grimp.build_graph("sitl_stub", "bee_gcs", cache_dir=None)
    assert graph.find_shortest_chain(importer="sitl_stub", imported="bee_gcs") is None


def test_no_stub_module_is_over_400_lines() -> None:
    sizes = {p.name: len(p.read_text().splitlines()) for p in STUB.glob("*.py")}
    assert {name: n for name, n in sizes.items() if n > MAX_LINES} == {}
