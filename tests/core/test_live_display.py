"""`bee-gcs fly --sitl` in a real terminal (tmux): one table, log lines scrolling above it."""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SMALL = ROOT / "missions" / "small-sitl.yaml"
# Wall-time deadline for a flight of about 35 s at --speedup 5 (a speedup a loaded
# machine holds: link-lost after 3 s of mission time is still 0.6 s of wall time).
_FLIGHT_S = 150.0
_BORDERS = re.compile(r"[┏┃┡│└━─]")
_LOG_LINE = re.compile(r"\b(INFO|WARNING|ERROR)\b")


class Pane:
    """One tmux pane on a private server (its own socket): started here, killed here."""

    def __init__(self, socket: Path) -> None:
        self._tmux = shutil.which("tmux")
        assert self._tmux, "tmux is missing: tools/setup installs it"
        self._socket = str(socket)
        self.token = socket.parent.name  # unique: proves the screen read is this pane's

    def run(self, *args: str) -> str:
        # pytest sets COLUMNS and LINES; the pane's programs must measure the pane instead.
        env = {k: v for k, v in os.environ.items() if k not in ("COLUMNS", "LINES")}
        done = subprocess.run(
            [self._tmux, "-S", self._socket, *args],  # type: ignore[list-item]
            env=env,
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        )
        return done.stdout

    def screen(self) -> str:
        """The pane's whole history and screen, as the operator would scroll through it."""
        return self.run("capture-pane", "-p", "-J", "-S", "-", "-t", "test")

    def wait_for(self, marker: str, *, timeout_s: float) -> str:
        deadline = time.monotonic() + timeout_s
        while True:
            text = self.screen()
            if marker in text:
                return text
            assert time.monotonic() < deadline, f"no {marker!r} within {timeout_s} s:\n{text}"
            time.sleep(0.5)  # polling a terminal: there is nothing to wait on instead


@pytest.fixture
def pane() -> Iterator[Pane]:
    # A short private folder of its own (mkdtemp is atomic and random): a socket path
    # that no other test session on this machine can share.
    folder = Path(tempfile.mkdtemp(prefix="bee-gcs-tmux-"))
    p = Pane(folder / "sock")
    try:
        yield p
    finally:
        subprocess.run(
            [shutil.which("tmux") or "tmux", "-S", str(folder / "sock"), "kill-server"],
            capture_output=True,
            timeout=10,
            check=False,
        )
        shutil.rmtree(folder, ignore_errors=True)


@pytest.mark.slow
@pytest.mark.timeout(_FLIGHT_S + 30)
def test_fly_draws_one_live_table_under_the_log_lines(pane: Pane, tmp_path: Path) -> None:
    out = tmp_path / "flight"
    argv = [sys.executable, "-m", "bee_gcs", "fly", str(SMALL), "--sitl", "--speedup", "5"]
    fly = shlex.join([*argv, "--out", str(out)])
    # The pane stays after the flight so its screen can be read; the fixture kills it.
    command = f"cd {shlex.quote(str(ROOT))} && {fly}; echo {pane.token}=$?; sleep 600"
    pane.run("new-session", "-d", "-s", "test", "-x", "120", "-y", "50", command)
    text = pane.wait_for(f"{pane.token}=", timeout_s=_FLIGHT_S)
    lines = text.splitlines()
    assert f"{pane.token}=0" in text, f"{command}\n{text}"

    # One table, never a pile of half-drawn ones.
    titles = [i for i, line in enumerate(lines) if "phase:" in line]
    assert len(titles) == 1, text
    assert sum("┃ sysid ┃" in line for line in lines) == 1, text
    top = titles[0]
    bottom = next(i for i, line in enumerate(lines) if line.startswith("hotspots covered"))
    # Every log line scrolled above the table; none landed on a row of it.
    logs = [i for i, line in enumerate(lines) if _LOG_LINE.search(line)]
    assert logs and all(i < top or i > bottom for i in logs), text
    assert not any(_BORDERS.search(lines[i]) for i in logs), text
    before = "\n".join(lines[:top])
    assert "phase survey" in before and "vehicle 1 says:" in before, text
    # The table left on screen is current: everyone landed, disarmed, "down".
    rows = [line for line in lines[top:bottom] if line.startswith("│")]
    assert len(rows) == 3, text
    for row in rows:
        cells = [cell.strip() for cell in row.strip("│").split("│")]
        assert cells[1] == "down" and cells[3] == "no", row
    # The progress bar says what it counts.
    assert re.search(r"^hotspots covered .*100%", lines[bottom]), lines[bottom]


def test_simulate_progress_bar_says_what_it_counts(pane: Pane) -> None:
    paper = ROOT / "missions" / "paper-20-hotspots.yaml"
    simulate = shlex.join([sys.executable, "-m", "bee_gcs", "simulate", str(paper)])
    # Far more runs than the test waits for: the pane is killed once the bar is seen.
    pane.run("new-session", "-d", "-s", "test", "-x", "120", "-y", "50", f"{simulate} --runs 1000")
    text = pane.wait_for("runs done", timeout_s=60)
    assert re.search(r"paper-20-hotspots: abc-levy-assign .* \d+/1000 runs done", text), text
