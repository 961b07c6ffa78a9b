"""Every output flag is checked before any work: exit 2 and one line naming the flag."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from bee_gcs.cli import main
from bee_gcs.errors import OutputPathError
from bee_gcs.output_paths import check_output_dir, check_output_file

ROOT = Path(__file__).resolve().parents[2]
PAPER = str(ROOT / "missions" / "paper-20-hotspots.yaml")


@pytest.fixture
def place(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A working directory with a folder `out` and a file `afile`."""
    (tmp_path / "out").mkdir()
    (tmp_path / "afile").write_text("x")
    monkeypatch.chdir(tmp_path)
    return tmp_path


def _bad(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err
    return err


@pytest.mark.parametrize(
    ("flags", "expected"),
    [
        (["--heatmap", "out/x.txt"], "--heatmap out/x.txt: .txt is not a format this writes"),
        (["--heatmap", "out"], "--heatmap out: is a directory"),
        (["--heatmap", "new/x"], "--heatmap new/x: no file extension"),
        (["--heatmap", "/proc/x.png"], "--heatmap /proc/x.png: cannot write in /proc"),
        (["--json", "out"], "--json out: is a directory"),
        (["--json", "afile/x.json"], "--json afile/x.json: afile is a file, not a directory"),
        (["--json", "afile/deep/x.json"], "--json afile/deep/x.json: afile is a file, not a"),
        (["--json", "/proc/x.json"], "--json /proc/x.json: cannot write in /proc"),
    ],
)
def test_simulate_rejects_a_bad_output_path_before_running(
    place: Path, capsys: pytest.CaptureFixture[str], flags: list[str], expected: str
) -> None:
    before = sorted(p.name for p in place.rglob("*"))
    err = _bad(["simulate", PAPER, *flags], capsys)
    assert err.startswith(f"bee-gcs: {expected}"), err
    assert sorted(p.name for p in place.rglob("*")) == before  # nothing written, no out.png


def test_replay_rejects_report_into_a_file_before_reading_the_log(
    place: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # The log does not exist: the error is about --report, so it was checked first.
    err = _bad(["replay", "none.tlog", "--mission", PAPER, "--report", "afile"], capsys)
    assert err == "bee-gcs: --report afile: is a file; a directory is wanted"
    err = _bad(["replay", "none.tlog", "--mission", PAPER, "--json", "out"], capsys)
    assert err.startswith("bee-gcs: --json out: is a directory")


def test_fly_rejects_out_into_a_file_before_connecting(
    place: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    err = _bad(["fly", PAPER, "--out", "afile"], capsys)
    assert err == "bee-gcs: --out afile: is a file; a directory is wanted"
    err = _bad(["fly", PAPER, "--out", "afile/flight"], capsys)
    assert err == "bee-gcs: --out afile/flight: afile is a file, not a directory"
    assert not (place / "flights").exists()


def test_fly_checks_its_default_output_folder(
    place: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (place / "flights").write_text("not a folder")
    err = _bad(["fly", PAPER], capsys)
    assert err == "bee-gcs: --out (default) flights: is a file; a directory is wanted"


def test_sweep_checks_its_folders_before_reading_the_study(
    place: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    err = _bad(["sweep", "none.yaml", "--out", "afile"], capsys)
    assert err == "bee-gcs: --out afile: is a file; a directory is wanted"
    err = _bad(["sweep", "--report", "afile/x"], capsys)
    assert err == "bee-gcs: --report afile/x: afile is a file, not a directory"


def test_good_paths_pass_and_leave_nothing_behind(tmp_path: Path) -> None:
    check_output_file("--json", tmp_path / "new" / "deeper" / "m.json")
    check_output_file("--heatmap", tmp_path / "h.PNG", suffixes={".png"})
    existing = tmp_path / "old.json"
    existing.write_text("kept")
    check_output_file("--json", existing)
    check_output_dir("--out", tmp_path / "a" / "b")
    check_output_dir("--out", tmp_path)
    assert existing.read_text() == "kept"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old.json"]


def test_the_error_carries_flag_and_path(tmp_path: Path) -> None:
    (tmp_path / "f").write_text("")
    with pytest.raises(OutputPathError) as caught:
        check_output_dir("--report", tmp_path / "f" / "g")
    assert caught.value.flag == "--report"
    assert caught.value.path == str(tmp_path / "f" / "g")


def test_flag_errors_are_one_line_and_a_pointer_to_help() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "bee_gcs", "simulate", PAPER, "--runs", "zero"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert done.returncode == 2
    assert done.stderr.splitlines() == [
        "bee-gcs simulate: argument --runs: not a whole number (got 'zero')",
        "try 'bee-gcs simulate --help'",
    ]


def test_an_unknown_flag_points_to_its_subcommands_help(
    capsys: pytest.CaptureFixture[str],
) -> None:
    with pytest.raises(SystemExit) as exited:
        main(["fly", "missions/small-sitl.yaml", "--bogus"])
    assert exited.value.code == 2
    assert capsys.readouterr().err == (
        "bee-gcs fly: unrecognized arguments: --bogus\ntry 'bee-gcs fly --help'\n"
    )
