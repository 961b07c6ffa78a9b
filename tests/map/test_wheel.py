"""The wheel carries the map's page and Leaflet: installed in a fresh venv, it serves them."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import sysconfig
import urllib.request
from pathlib import Path

import pytest

from bee_gcs import __version__
from bee_gcs.mission_file import load_mission
from tests.replay.conftest import HAND_MISSION
from tests.replay.logs import two_vehicle_flight

ROOT = Path(__file__).resolve().parents[2]

pytestmark = pytest.mark.slow


def build_wheel(out: Path) -> Path:
    subprocess.run(
        [sys.executable, "-m", "build", "--wheel", "--outdir", str(out), str(ROOT)],
        check=True,
        capture_output=True,
        timeout=300,
    )
    (wheel,) = out.glob("bee_gcs-*.whl")
    return wheel


def fresh_venv(where: Path, wheel: Path) -> Path:
    """A new venv with only the wheel installed; its dependencies come from this one's."""
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(where)], check=True)
    python = where / "bin" / "python"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "--python",
            str(python),
            "install",
            "-q",
            "--no-deps",
            str(wheel),
        ],
        check=True,
        capture_output=True,
        timeout=300,
        # A PYTHONPATH at a source tree shows pip its bee_gcs.egg-info (the build above
        # writes one there): "already installed", and nothing would be.
        env={k: v for k, v in os.environ.items() if k != "PYTHONPATH"},
    )
    site = subprocess.run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    # Dependencies only: a plain path entry, so this venv's editable bee_gcs is not seen.
    Path(site, "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    return where


def test_installed_wheel_serves_the_map_with_its_assets(tmp_path: Path) -> None:
    wheel = build_wheel(tmp_path / "dist")
    venv = fresh_venv(tmp_path / "venv", wheel)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    version = subprocess.run(
        [str(venv / "bin" / "bee-gcs"), "--version"],
        check=True,
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
    )
    assert version.stdout.strip() == f"bee-gcs {__version__}"
    where = subprocess.run(
        [str(venv / "bin" / "python"), "-c", "import bee_gcs.map; print(bee_gcs.map.__file__)"],
        check=True,
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
    ).stdout
    assert where.startswith(str(venv)), where
    (tmp_path / "hand.yaml").write_text(HAND_MISSION, encoding="utf-8")
    tlog = two_vehicle_flight(load_mission(tmp_path / "hand.yaml")).write(tmp_path / "hand.tlog")
    with subprocess.Popen(
        [
            str(venv / "bin" / "bee-gcs"),
            "replay",
            str(tlog),
            "--mission",
            str(tmp_path / "hand.yaml"),
            "--map",
            "127.0.0.1:0",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        env=env,
        cwd=tmp_path,
    ) as served:
        try:
            assert served.stdout is not None
            url = next(m.group(1) for line in served.stdout if (m := re.match(r"map: (\S+)", line)))
            for asset in (
                "",
                "static/app.js",
                "static/vendor/leaflet/leaflet.js",
                "static/vendor/leaflet/images/layers.png",
                "timeline.json",
            ):
                with urllib.request.urlopen(url + asset, timeout=10) as response:
                    assert response.status == 200, asset
                    assert response.read(), asset
        finally:
            served.terminate()
            served.wait(timeout=30)
