from rich.console import Console

from bee_gcs.display import Header, VehicleRow, status_line, table

ROWS = [
    VehicleRow(1, "plan", "GUIDED", True, 30.2, 81.0, 99.5, 0.2, 12.0),
    VehicleRow(2, "lost", "RTL", True, None, None, 60.0, float("inf"), None),
]


SURVEY = Header("survey", 123.4, 0.25, "hotspots covered", "covered 5/20 hotspots")


def test_live_table_shows_every_column() -> None:
    console = Console(width=160, record=True)
    console.print(table(SURVEY, ROWS))
    text = console.export_text()
    for expected in ("phase: survey", "GUIDED", "30.2", "81", "lost", "to setpoint m"):
        assert expected in text
    # The mission clock and the count, not only a bar.
    assert "mission clock 123 s" in text and "covered 5/20 hotspots" in text, text
    assert "hotspots covered" in text and "25%" in text


def test_status_line() -> None:
    done = Header("return", 400.0, 1.0, "hotspots covered", "covered 20/20 hotspots")
    line = status_line(done, ROWS)
    assert line.startswith("return t=400s covered 20/20 hotspots")
    assert "[1 GUIDED A 30m 81%]" in line and "[2 RTL A -m -%]" in line
