"""Mission files: the examples load, every invalid one gives its exact error."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from hypothesis import given
from hypothesis import strategies as st

from bee_gcs.errors import MissionError
from bee_gcs.mission import Battery, Payload, SearchGoal, Sensing, Servo
from bee_gcs.mission_file import load_mission, sizes

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = sorted((ROOT / "missions").glob("*.yaml"))
INVALID = sorted((ROOT / "missions" / "invalid").glob("*.yaml"))


@pytest.fixture(autouse=True)
def _a_16_gib_machine(monkeypatch: pytest.MonkeyPatch) -> None:
    """The .expected texts of the bad-sizes cases name the machine's memory: fix it."""
    monkeypatch.setattr(sizes, "machine_memory_bytes", lambda: 16 * 1024**3)


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.stem)
def test_every_example_mission_loads(path: Path) -> None:
    mission = load_mission(path)
    # A pure search lists none: it expects hotspots nobody listed.
    assert mission.hotspots or mission.search.unlisted_expected > 0
    assert mission.vehicles.count >= 1


@pytest.mark.parametrize("path", INVALID, ids=lambda p: p.stem)
def test_every_invalid_mission_gives_its_exact_error(
    path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(ROOT)
    relative = path.relative_to(ROOT)
    with pytest.raises(MissionError) as caught:
        load_mission(relative)
    expected = path.with_suffix(".expected").read_text(encoding="utf-8").rstrip("\n")
    assert str(caught.value) == expected


def test_invalid_missions_each_have_an_expected_error_file() -> None:
    assert INVALID
    for path in INVALID:
        assert path.with_suffix(".expected").is_file(), path


def test_paper_mission_is_the_papers_setting() -> None:
    mission = load_mission(ROOT / "missions" / "paper-20-hotspots.yaml")
    assert (mission.grid.size_x, mission.grid.size_y) == (100, 100)
    assert len(mission.hotspots) == 20
    assert mission.vehicles.count == 5
    assert mission.start == (50.0, 0.0)
    assert mission.max_step == 5
    assert mission.algorithm.levy_weight == 3.0
    assert mission.step_period_s == pytest.approx(5 * 10.0 / 8)


def test_a_dozen_lines_mission_gets_documented_defaults(tmp_path: Path) -> None:
    path = tmp_path / "short.yaml"
    path.write_text(
        "name: short\ngrid: {size: [50, 40]}\nstart: [0, 0]\n"
        "hotspots:\n  - {x: 10, y: 10}\nvehicles: {count: 2}\n",
        encoding="utf-8",
    )
    mission = load_mission(path)
    assert mission.grid.cell_m == 10.0
    assert mission.cover_radius == 3.0
    assert mission.algorithm.name == "abc-search"
    assert mission.vehicles.connect == ("udpin:0.0.0.0:14550",)
    assert mission.hotspots[0].weight == 1.0


def test_wgs84_hotspots_are_placed_through_the_origin(tmp_path: Path) -> None:
    path = tmp_path / "wgs84.yaml"
    # 0.0009 deg of latitude north of the origin is about 99.5 m: 9.95 cells of 10 m.
    path.write_text(
        "name: w\ngrid: {size: [50, 50]}\norigin: {lat: 0.0, lon: 0.0, alt_m: 0}\n"
        "start: [0, 0]\nhotspots:\n  - {lat: 0.0009, lon: 0.0, weight: 2}\n"
        "vehicles: {count: 1}\n",
        encoding="utf-8",
    )
    hotspot = load_mission(path).hotspots[0]
    assert hotspot.x == pytest.approx(0.0, abs=1e-6)
    assert hotspot.y == pytest.approx(9.95, abs=0.01)
    assert hotspot.weight == 2


def test_hotspots_file_geojson_is_read_relative_to_the_mission(tmp_path: Path) -> None:
    (tmp_path / "h.geojson").write_text(
        '{"type": "FeatureCollection", "features": [{"type": "Feature", '
        '"geometry": {"type": "Point", "coordinates": [0.0, 0.0]}, '
        '"properties": {"weight": 3, "sigma_m": 25, "p_exists": 0.7, "name": "nest"}}]}',
        encoding="utf-8",
    )
    path = tmp_path / "m.yaml"
    path.write_text(
        "name: g\ngrid: {size: [10, 10]}\norigin: {lat: 0.0, lon: 0.0, alt_m: 0}\n"
        "start: [0, 0]\nhotspots_file: h.geojson\nvehicles: {count: 1}\n",
        encoding="utf-8",
    )
    (hotspot,) = load_mission(path).hotspots
    assert (hotspot.x, hotspot.y, hotspot.weight) == (0.0, 0.0, 3.0)
    assert (hotspot.sigma_m, hotspot.p_exists) == (25.0, 0.7)  # other properties ignored


def test_a_missing_file_is_one_clear_line(tmp_path: Path) -> None:
    with pytest.raises(MissionError) as caught:
        load_mission(tmp_path / "nope.yaml")
    assert len(caught.value.problems) == 1
    assert "nope.yaml: cannot read the file" in str(caught.value)


def test_cli_exits_2_with_one_line_per_problem() -> None:
    bad = ROOT / "missions" / "invalid" / "non-positive-values.yaml"
    done = subprocess.run(
        [sys.executable, "-m", "bee_gcs", "simulate", str(bad.relative_to(ROOT))],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert done.returncode == 2
    assert done.stderr.splitlines() == bad.with_suffix(".expected").read_text().splitlines()


@pytest.mark.parametrize("command", ["simulate", "fly", "replay"])
def test_sizes_the_machine_cannot_hold_exit_2_before_anything_runs(
    command: str, tmp_path: Path
) -> None:
    bad = Path("missions/invalid/huge-grid.yaml")
    args = {
        "simulate": [str(bad)],
        "fly": [str(bad), "--sitl", "--quiet", "--out", str(tmp_path / "out")],
        "replay": [str(tmp_path / "none.tlog"), "--mission", str(bad)],
    }[command]
    done = subprocess.run(
        [sys.executable, "-m", "bee_gcs", command, *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert done.returncode == 2, done.stderr
    (line,) = done.stderr.splitlines()
    assert line.startswith(f"{bad}:3:14: grid.size: 1000000 x 1000000 cells would need about ")
    assert not (tmp_path / "out").exists()


def test_a_large_mission_the_machine_holds_loads(tmp_path: Path) -> None:
    path = tmp_path / "large.yaml"
    path.write_text(
        "name: large\ngrid: {size: [5000, 5000]}\nstart: [0, 0]\n"
        "hotspots:\n  - {x: 10, y: 10}\nvehicles:\n  count: 1000\n"
        "  connect: [udpin:0.0.0.0:14550, udpin:0.0.0.0:14551, udpin:0.0.0.0:14552,"
        " udpin:0.0.0.0:14553]\n",
        encoding="utf-8",
    )
    assert load_mission(path).vehicles.count == 1000


def _write_area_mission(tmp_path: Path, search_area: str) -> Path:
    path = tmp_path / "m.yaml"
    path.write_text(
        "name: a\ngrid: {size: [100, 100], cell_m: 111.32}\n"
        "origin: {lat: 0.0, lon: 0.0, alt_m: 0}\n"
        f"start: [50, 20]\nsearch_area: {search_area}\nhotspots:\n  - {{x: 20, y: 20}}\n"
        "vehicles: {count: 1}\n",
        encoding="utf-8",
    )
    return path


OUTER = [(0.01, 0.01), (0.01, 0.09), (0.09, 0.09), (0.09, 0.01)]  # (lat, lon)
HOLE = [(0.04, 0.04), (0.06, 0.04), (0.06, 0.06), (0.04, 0.06)]


def test_inline_search_area_becomes_open_rings_in_cells(tmp_path: Path) -> None:
    path = _write_area_mission(
        tmp_path, f"{{polygon: {[list(p) for p in OUTER]}, no_fly: [{[list(p) for p in HOLE]}]}}"
    )
    area = load_mission(path).search_area
    assert area is not None
    assert len(area.exterior) == 4 and len(area.holes) == 1 and len(area.holes[0]) == 4
    xs, ys = zip(*area.exterior, strict=True)
    # 0.01 deg of longitude at the equator is 10 cells of 111.32 m; of latitude, 9.93.
    assert min(xs) == pytest.approx(10, abs=0.01) and max(ys) == pytest.approx(89.4, abs=0.01)
    # Counter-clockwise exterior (positive shoelace area), as shapely's orient() leaves it.
    twice_area = sum(
        x0 * y1 - x1 * y0
        for (x0, y0), (x1, y1) in zip(
            area.exterior, area.exterior[1:] + area.exterior[:1], strict=True
        )
    )
    assert twice_area > 0


def test_kml_and_geojson_areas_read_alike(tmp_path: Path) -> None:
    def lon_lat(ring: list[tuple[float, float]]) -> list[list[float]]:
        return [[lon, lat] for lat, lon in [*ring, ring[0]]]

    (tmp_path / "a.geojson").write_text(
        '{"type": "Feature", "properties": {}, "geometry": {"type": "Polygon", '
        f'"coordinates": [{lon_lat(OUTER)}, {lon_lat(HOLE)}]}}}}',
        encoding="utf-8",
    )

    def kml_ring(ring: list[tuple[float, float]]) -> str:
        points = " ".join(f"{lon},{lat},0" for lon, lat in lon_lat(ring))
        return f"<LinearRing><coordinates>{points}</coordinates></LinearRing>"

    (tmp_path / "a.kml").write_text(
        '<?xml version="1.0" encoding="UTF-8"?>\n<kml xmlns="http://www.opengis.net/kml/2.2">'
        "<Document><Folder><Placemark><Polygon>"
        f"<outerBoundaryIs>{kml_ring(OUTER)}</outerBoundaryIs>"
        f"<innerBoundaryIs>{kml_ring(HOLE)}</innerBoundaryIs>"
        "</Polygon></Placemark></Folder></Document></kml>\n",
        encoding="utf-8",
    )
    from_geojson = load_mission(_write_area_mission(tmp_path, "{file: a.geojson}"))
    from_kml = load_mission(_write_area_mission(tmp_path, "{file: a.kml}"))
    assert from_geojson.search_area is not None
    assert from_geojson.search_area == from_kml.search_area
    assert len(from_geojson.search_area.holes) == 1


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.stem)
def test_a_mission_without_the_new_keys_means_what_it_meant(path: Path) -> None:
    mission = load_mission(path)
    if path.stem == "search-uncertain":
        assert mission.search_area is not None and mission.sensing.p_detect < 1
        return
    if path.stem == "pure-search":
        assert not mission.hotspots and mission.search.unlisted_expected == 2
        return
    assert mission.search_area is None
    assert mission.sensing == Sensing()
    assert mission.search == SearchGoal()
    assert all(h.sigma_m == 0 and h.p_exists == 1 for h in mission.hotspots)


_KEYS = st.sampled_from(
    [
        "name",
        "grid",
        "size",
        "cell_m",
        "origin",
        "lat",
        "lon",
        "start",
        "hotspots",
        "x",
        "y",
        "weight",
        "sigma_m",
        "p_exists",
        "vehicles",
        "count",
        "connect",
        "sysids",
        "sensing",
        "p_detect",
        "detect_radius_m",
        "search_area",
        "polygon",
        "file",
        "no_fly",
        "safety",
        "algorithm",
        "params",
        "limits",
        "timeouts",
        "mqtt",
        "url",
        "seed",
        "hotspots_file",
    ]
)
_SCALARS = (
    st.none()
    | st.booleans()
    | st.integers(min_value=-(10**30), max_value=10**30)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=8)
)
_VALUES = st.recursive(
    _SCALARS,
    lambda inner: st.lists(inner, max_size=5) | st.dictionaries(_KEYS, inner, max_size=5),
    max_leaves=30,
)
_BASE = {
    "name": "fuzz",
    "grid": {"size": [20, 20]},
    "start": [0, 0],
    "hotspots": [{"x": 5, "y": 5}],
    "vehicles": {"count": 2},
}


@given(
    edits=st.dictionaries(
        st.sampled_from([*_BASE, "sensing", "search_area", "safety", "seed"]), _VALUES, max_size=3
    )
)
def test_any_document_loads_or_is_one_located_line_per_problem(
    edits: dict[str, object], tmp_path_factory: pytest.TempPathFactory
) -> None:
    path = tmp_path_factory.mktemp("fuzz") / "m.yaml"
    path.write_text(yaml.safe_dump({**_BASE, **edits}), encoding="utf-8")
    try:
        load_mission(path)
    except MissionError as exc:
        assert exc.problems
        for line in str(exc).splitlines():
            assert re.match(rf"^{re.escape(str(path))}(:\d+:\d+)?: ", line), line


def test_payload_and_battery_load_as_the_sortie_values(tmp_path: Path) -> None:
    path = tmp_path / "sorties.yaml"
    path.write_text(
        "name: sorties\ngrid: {size: [100, 100]}\nstart: [50, 0]\nhotspots: [{x: 20, y: 40}]\n"
        "vehicles:\n  count: 2\n"
        "  payload: {sensors: 4, release: servo, servo: {channel: 9, pwm: 1100}}\n"
        "  battery: {endurance_s: 1200, swap_s: 90, confirm_swap: true}\n",
        encoding="utf-8",
    )
    vehicles = load_mission(path).vehicles
    assert vehicles.payload == Payload(sensors=4, release="servo", servo=Servo(9, 1100))
    assert vehicles.battery == Battery(endurance_s=1200.0, swap_s=90.0, confirm_swap=True)
    assert vehicles.battery.usable_s == 900.0


def test_missions_without_sorties_have_neither_payload_nor_battery() -> None:
    for path in (p for p in EXAMPLES if "sorties" not in p.stem):  # paper-sorties.yaml has both
        vehicles = load_mission(path).vehicles
        assert (vehicles.payload, vehicles.battery) == (None, None), path
