"""What one stub process runs: the fleet's configuration, from the command line."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from sitl_stub.camera import CameraParams
from sitl_stub.faults import Fault

MAX_SYSID = 255


@dataclass(frozen=True)
class FleetConfig:
    vehicles: int = 1
    autopilot: str = "ardupilot"
    sysid_base: int = 1
    home: tuple[float, float, float] = (-35.363261, 149.165230, 584.0)
    spacing_m: float = 5.0
    gcs: str | None = "udpout:127.0.0.1:14550"
    listen: str | None = None
    speedup: float = 1.0
    seed: int = 0
    fast_boot: bool = False
    signing_key: bytes | None = None
    faults: tuple[Fault, ...] = ()
    wind_gust_m_s: float = 0.0
    params: tuple[tuple[str, float], ...] = ()  # initial parameter values for every vehicle
    camera: CameraParams | None = None  # --truth: every vehicle carries a camera
    payload: int | None = None  # --payload: sensors per vehicle
    gripper_fail_p: float = 0.0
    release_ack_loss_p: float = 0.0
    endurance_s: float | None = None
    swap_s: float | None = None
    onboard_log: Path | None = None  # each vehicle's own log in this directory


def sysid_of(sysid_base: int, i: int) -> int:
    """Vehicle i's sysid: consecutive from `sysid_base`, wrapping within 1..255."""
    return (sysid_base - 1 + i) % MAX_SYSID + 1
