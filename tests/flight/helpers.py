"""Shared pieces of the end-to-end flights: small missions, a free UDP port, tlog checks."""

from __future__ import annotations

import asyncio
import json
import math
from collections.abc import Awaitable, Callable
from dataclasses import replace
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from bee_gcs.flight.context import Flight, FlyOptions, Member
from bee_gcs.flight.failsafes import Role
from bee_gcs.flight.journal import Resumed
from bee_gcs.link.router import Router, RouterParams
from bee_gcs.link.vehicle import VehicleLink
from bee_gcs.mission import Hotspot, Mission
from bee_gcs.mission_file import load_mission
from bee_gcs.model import MissionClock

T = TypeVar("T")

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "missions" / "paper-20-hotspots.yaml"


async def until(
    probe: Callable[[], Awaitable[T]],
    done: Callable[[T], bool],
    *,
    timeout_s: float = 60.0,
    every_s: float = 0.05,
) -> T:
    """Ask `probe` every `every_s` until `done(answer)`; the answer, or TimeoutError."""
    async with asyncio.timeout(timeout_s):
        while True:
            answer = await probe()
            if done(answer):
                return answer
            await asyncio.sleep(every_s)


def mission_for_tests(
    path: Path = PAPER, *, vehicles: int | None = None, **changes: Any
) -> Mission:
    """A mission with quick timeouts; `hotspots=[(x, y), ...]` replaces the hotspots."""
    m = load_mission(path)
    if vehicles is not None:
        m = replace(m, vehicles=replace(m.vehicles, count=vehicles))
    hotspots = changes.pop("hotspots", None)
    if hotspots is not None:
        m = replace(m, hotspots=tuple(Hotspot(float(x), float(y)) for x, y in hotspots))
    m = replace(
        m,
        timeouts=replace(m.timeouts, connect_s=60.0, preflight_s=120.0, takeoff_s=120.0),
        **changes,
    )
    return m


def small_mission(*, vehicles: int = 3, **changes: Any) -> Mission:
    """Three vehicles and four hotspots in a 40 x 40 grid: a survey of about a minute."""
    return mission_for_tests(
        ROOT / "missions" / "small-sitl.yaml",
        vehicles=vehicles,
        hotspots=changes.pop("hotspots", [(8, 12), (30, 10), (20, 25), (10, 30)]),
        **changes,
    )


def read_metrics(out_dir: Path) -> dict[str, Any]:
    doc: dict[str, Any] = json.loads((out_dir / "metrics.json").read_text())
    return doc


def tlog_types(path: Path) -> set[str]:
    """Message types in a tlog, read by pymavlink's mavutil as a third-party tool would."""
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    types = set()
    try:
        while (msg := log.recv_match()) is not None:
            types.add(msg.get_type())
    finally:
        log.close()
    return types


def a_flight(
    out_dir: Path,
    *,
    vehicles: int = 2,
    speedup: float = 1.0,
    mission: Mission | None = None,
    resume: Resumed | None = None,
) -> Flight:
    """A `Flight` (over the small mission unless told) with real links, no network: its
    members in the plan."""
    if mission is None:
        mission = small_mission(vehicles=vehicles)
    vehicles = mission.vehicles.count
    clock = MissionClock(speedup=speedup)
    f = Flight(
        mission,
        FlyOptions(out_dir=out_dir, speedup=speedup, resume=resume),
        router=Router(RouterParams(max_vehicles=vehicles), clock=clock),
        clock=clock,
    )
    f.members = [
        Member(i, VehicleLink(i + 1, clock=clock), clock=clock, role=Role.PLAN)
        for i in range(vehicles)
    ]
    return f


# Modes in which a vehicle goes home or down (ArduCopter, PX4), as pymavlink names them.
HOMEWARD = frozenset({"RTL", "SMART_RTL", "LAND", "AUTO.RTL", "AUTO.LAND"})


def closest_approach_m(
    path: Path, *, airborne_m: float = 1.0, until_home: bool = False
) -> tuple[float, tuple[int, int]]:
    """The smallest 3D distance between two vehicles both airborne, and which two, read
    from a tlog by pymavlink as a third-party tool would (not by bee_gcs).

    Each vehicle's GLOBAL_POSITION_INT track is interpolated onto every sample time of
    the other, so two vehicles passing between their samples are not missed.
    `until_home`: only until the first vehicle says it is going home (take-off and survey).
    """
    best, pair = math.inf, (0, 0)
    for ab, _, d in pair_distances(path, airborne_m=airborne_m, until_home=until_home):
        if d.size and float(d.min()) < best:
            best, pair = float(d.min()), ab
    return best, pair


def closest_once_apart_m(
    path: Path, limit_m: float, *, airborne_m: float = 1.0, until_unix_s: float = math.inf
) -> dict[tuple[int, int], float]:
    """Each pair's smallest 3D distance from the first moment it was `limit_m` apart, both
    airborne (nan: never that far apart), from a tlog; only samples before `until_unix_s`."""
    closest = {}
    for ab, t, d in pair_distances(path, airborne_m=airborne_m):
        before = d[t < until_unix_s]
        apart = np.flatnonzero(before >= limit_m)
        closest[ab] = float(before[apart[0] :].min()) if apart.size else math.nan
    return closest


def phase_start_unix_s(out_dir: Path, phase: str) -> float:
    """When the flight's `phase` began (wall clock, as tlog stamps), from its journal."""
    lines = (out_dir / "journal.jsonl").read_text().splitlines()
    events = [json.loads(line) for line in lines]
    zero_unix_s, speedup = events[0]["zero_unix_s"], events[0]["speedup"]
    (t_s,) = [e["t_s"] for e in events if e["event"] == "phase" and e["phase"] == phase][:1]
    return float(zero_unix_s + t_s / speedup)


def pair_distances(
    path: Path, *, airborne_m: float = 1.0, until_home: bool = False
) -> list[tuple[tuple[int, int], np.ndarray, np.ndarray]]:
    """Every pair's (sysids, times, 3D distances) while both are airborne, in time order."""
    from pymavlink import mavutil

    raw: dict[int, list[tuple[float, float, float, float]]] = {}
    log = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    try:
        while (msg := log.recv_match(type=["GLOBAL_POSITION_INT", "HEARTBEAT"])) is not None:
            if msg.get_type() == "HEARTBEAT":
                if until_home and mavutil.mode_string_v10(msg) in HOMEWARD:
                    break
                continue
            if msg.lat == 0 and msg.lon == 0:
                continue  # no fix yet
            raw.setdefault(msg.get_srcSystem(), []).append(
                (msg._timestamp, msg.lat * 1e-7, msg.lon * 1e-7, msg.relative_alt * 1e-3)
            )
    finally:
        log.close()
    tracks = {sysid: np.array(rows) for sysid, rows in raw.items()}
    lat0 = float(np.median(np.concatenate([t[:, 1] for t in tracks.values()])))
    lon0 = float(np.median(np.concatenate([t[:, 2] for t in tracks.values()])))
    metres = 6378137.0 * math.pi / 180.0
    local = {
        sysid: (
            t[:, 0],
            np.column_stack(
                [
                    (t[:, 2] - lon0) * metres * math.cos(math.radians(lat0)),
                    (t[:, 1] - lat0) * metres,
                    t[:, 3],
                ]
            ),
        )
        for sysid, t in tracks.items()
    }
    out = []
    ids = sorted(local)
    for k, a in enumerate(ids):
        for b in ids[k + 1 :]:
            (ta, pa), (tb, pb) = local[a], local[b]
            lo, hi = max(ta[0], tb[0]), min(ta[-1], tb[-1])
            t = np.union1d(ta[(ta >= lo) & (ta <= hi)], tb[(tb >= lo) & (tb <= hi)])
            xa = np.column_stack([np.interp(t, ta, pa[:, c]) for c in range(3)])
            xb = np.column_stack([np.interp(t, tb, pb[:, c]) for c in range(3)])
            up = (xa[:, 2] > airborne_m) & (xb[:, 2] > airborne_m)
            out.append(((a, b), t[up], np.linalg.norm(xa[up] - xb[up], axis=1)))
    return out
