from __future__ import annotations

from pathlib import Path

import pytest

from bee_gcs.mission import Mission
from bee_gcs.mission_file import load_mission

HAND_MISSION = """\
name: replay-hand
grid: {size: [20, 20], cell_m: 10.0}
start: [0, 0]
survey_altitude_m: 30
cover_radius: 1.5
hotspots:
  - {x: 5, y: 5}
  - {x: 10, y: 5, weight: 2}
  - {x: 15, y: 15}
vehicles: {count: 2}
rates: {telemetry_hz: 1}
"""


@pytest.fixture
def hand_mission(tmp_path: Path) -> Mission:
    path = tmp_path / "hand.yaml"
    path.write_text(HAND_MISSION, encoding="utf-8")
    return load_mission(path)
