"""Small studies on the paper's mission, written next to each test."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "missions" / "paper-20-hotspots.yaml"

SMALL = f"""\
name: small
missions:
  - file: {PAPER}
  - family: clusters
    layouts: 1
algorithms: [abc-levy, greedy]
set:
  limits.max_steps: 80
grid:
  algorithm.levy_weight: [2.0, 3.0]
seeds: 2
"""


@pytest.fixture
def write_study(tmp_path: Path) -> Callable[[str], Path]:
    def write(text: str, name: str = "study.yaml") -> Path:
        path = tmp_path / name
        path.write_text(text, encoding="utf-8")
        return path

    return write
