from rich.console import Console

from bee_gcs.display import VehicleRow, status_line, table

ROWS = [
    VehicleRow(1, "plan", "GUIDED", True, 30.2, 81.0, 99.5, 0.2, 12.0),
    VehicleRow(2, "lost", "RTL", True, None, None, 60.0, float("inf"), None),
]


def test_live_table_shows_every_column() -> None:
    console = Console(width=160, record=True)
    console.print(table("survey", 0.25, ROWS))
    text = console.export_text()
    for expected in ("phase: survey", "GUIDED", "30.2", "81", "lost", "to setpoint m"):
        assert expected in text


def test_status_line() -> None:
    line = status_line("return", 1.0, ROWS)
    assert line.startswith("return covered 100%")
    assert "[1 GUIDED A 30m 81%]" in line and "[2 RTL A -m -%]" in line
