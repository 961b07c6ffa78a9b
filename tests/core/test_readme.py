"""The README's closing lines of `fly` are the ones `fly` prints."""

from __future__ import annotations

from pathlib import Path

from bee_gcs.flight import FlightOutcome, VehicleOutcome

ROOT = Path(__file__).resolve().parents[2]


def test_the_readme_closing_lines_are_what_fly_prints() -> None:
    readme = (ROOT / "README.md").read_text(encoding="utf-8").splitlines()
    (at,) = [i for i, line in enumerate(readme) if line.startswith("flight complete: ")]
    down = VehicleOutcome(
        sysid=1, autopilot="ardupilot", role="down", flight_time_s=300.0, landed="on_ground",
        armed=False, failsafes=(), link_quality_pct=100.0, battery_pct=80.0,
        telemetry_lag_max_s=None,
    )  # fmt: skip
    outcome = FlightOutcome(
        mission="paper-20-hotspots",
        status="completed",
        phase="done",
        reason="all hotspots covered",
        covered=20,
        n_hotspots=20,
        duration_s=368.0,
        vehicles=(down,) * 5,
        out_dir=Path("flights/paper-20-hotspots-20261222T091500Z"),
        survey_time_to_cover_all_s=157.4,
        mission_time_to_cover_all_s=192.0,
    )
    # As cli._fly prints them.
    assert readme[at : at + 2] == [f"flight complete: {outcome}", f"outputs in {outcome.out_dir}"]
