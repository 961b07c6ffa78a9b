"""`bee-gcs replay --map`: a log played on the page, its timeline scrubbed in a real browser."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from bee_gcs.mission_file import load_mission
from tests.map.browser import js, open_browser, screenshot, wait_until
from tests.replay.conftest import HAND_MISSION
from tests.replay.logs import two_vehicle_flight

ROOT = Path(__file__).resolve().parents[2]


@contextmanager
def serving_replay(tlog: Path, mission: Path) -> Iterator[tuple[str, subprocess.Popen[str]]]:
    """`bee-gcs replay --map 127.0.0.1:0` as a process; yields the page's URL once it serves."""
    command = [sys.executable, "-m", "bee_gcs", "replay", str(tlog), "--mission", str(mission)]
    with (
        open(tlog.with_suffix(".stderr"), "w+") as stderr,
        subprocess.Popen(
            [*command, "--map", "127.0.0.1:0"],
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=stderr,
            text=True,
            env={**os.environ, "PYTHONPATH": str(ROOT)},
        ) as process,
    ):
        try:
            assert process.stdout is not None
            url = next(
                (m.group(1) for line in process.stdout if (m := re.match(r"map: (\S+)", line))),
                None,
            )
            stderr.seek(0)
            assert url is not None, stderr.read()
            yield url, process
        finally:
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
            process.wait(timeout=30)


def test_replay_timeline_plays_and_scrubs(tmp_path: Path) -> None:
    (tmp_path / "hand.yaml").write_text(HAND_MISSION, encoding="utf-8")
    mission = load_mission(tmp_path / "hand.yaml")
    tlog = two_vehicle_flight(mission).write(tmp_path / "hand.tlog")
    with serving_replay(tlog, tmp_path / "hand.yaml") as (url, process), open_browser() as page:
        page.get(url)
        wait_until(lambda: js(page, "return window.beeMap.seek !== undefined"), what="the timeline")
        assert js(page, "return document.getElementById('timeline').hidden") is False
        end = float(js(page, "return Number(document.getElementById('tl-scrub').max)"))
        assert end > 19.0

        def east_of_vehicle_1() -> float:
            return float(js(page, "return window.beeMap.vehicles.get('1').view.lon"))

        js(page, "window.beeMap.seek(3.0)")
        early = east_of_vehicle_1()
        screenshot(page, "replay-scrubbed-early")
        js(page, "window.beeMap.seek(15.0)")
        later = east_of_vehicle_1()
        # Vehicle 1 flies east along y = 5 at one cell a second.
        assert later > early
        # The frame shown is the last one sampled at or before the scrubbed time.
        shown_t_s = float(js(page, "return window.beeMap.lastFrame.t_s"))
        assert 14.0 <= shown_t_s <= 15.0
        assert js(page, "return document.getElementById('tl-time').textContent").startswith(
            "0:15 /"
        )
        js(page, "window.beeMap.seek(0); document.getElementById('tl-play').click()")
        wait_until(
            lambda: js(page, "return window.beeMap.lastFrame.t_s >= 5"), what="play to advance"
        )
        roles = js(page, "return [...window.beeMap.vehicles.values()].map(e => e.view.role)")
        assert set(roles) <= {"plan", "returning", "down", "-"}
        screenshot(page, "replay-playing")
        # A replay takes no commands: the buttons are not there.
        assert (
            js(page, "return getComputedStyle(document.getElementById('commands')).display")
            == "none"
        )
    assert process.returncode == 0


def test_replay_report_embeds_a_map_that_opens_from_disk(tmp_path: Path) -> None:
    (tmp_path / "hand.yaml").write_text(HAND_MISSION, encoding="utf-8")
    mission = load_mission(tmp_path / "hand.yaml")
    tlog = two_vehicle_flight(mission).write(tmp_path / "hand.tlog")
    report = tmp_path / "report"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "bee_gcs",
            "replay",
            str(tlog),
            "--mission",
            str(tmp_path / "hand.yaml"),
            "--report",
            str(report),
        ],
        cwd=ROOT,
        check=True,
        capture_output=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    assert 'iframe src="map.html"' in (report / "index.html").read_text()
    with open_browser() as page:
        page.get((report / "map.html").as_uri())
        wait_until(lambda: js(page, "return window.beeMap.frames"), what="the final map")
        assert js(page, "return window.beeMap.vehicles.size") == 2
        covered = js(page, "return window.beeMap.hotspots.filter(h => h.covered).length")
        assert covered == 3
        screenshot(page, "replay-report-map")
