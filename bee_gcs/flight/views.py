"""What observers see of a flight: the live table's rows, MQTT snapshots and the map's frames."""

from __future__ import annotations

import asyncio

import numpy as np

from bee_gcs.display import Header, VehicleRow
from bee_gcs.flight.context import Flight
from bee_gcs.geo import wgs84_to_cell
from bee_gcs.map.frames import Json, frame, mission_doc
from bee_gcs.metrics import search_tally
from bee_gcs.mqtt import CoverageSnapshot, MqttBridge, SwarmSnapshot, VehicleSnapshot


def rows(f: Flight) -> tuple[Header, list[VehicleRow]]:
    """What the display shows: phase, mission clock and coverage, one row per vehicle."""
    out = []
    now_s = f.clock.now_s()
    links = [m.link for m in f.members] or list(f.router.vehicles.values())
    roles = {m.sysid: m.label for m in f.members}
    for link in links:
        s = link.state
        sp = link.setpoint
        distance_m = None
        if sp is not None and s.lat_deg is not None and s.lon_deg is not None:
            here = wgs84_to_cell(f.mission, s.lat_deg, s.lon_deg)
            there = wgs84_to_cell(f.mission, sp.lat_deg, sp.lon_deg)
            distance_m = float(np.linalg.norm(here - there)) * f.mission.grid.cell_m
        out.append(
            VehicleRow(
                sysid=s.sysid,
                role=roles.get(s.sysid, "-"),
                mode=s.mode,
                armed=s.armed,
                rel_alt_m=s.rel_alt_m,
                battery_pct=s.battery_pct,
                link_pct=s.link.quality_pct,
                age_s=s.age_s(now_s),
                to_setpoint_m=distance_m,
            )
        )
    return header(f, now_s), out


def header(f: Flight, now_s: float) -> Header:
    """A search is counted as its closing line counts it, never estimates plus detections."""
    c = f.coverage
    if c.search is None:
        n = max(c.n_hotspots, 1)
        counted = f"covered {c.n_covered}/{c.n_hotspots} hotspots"
        return Header(f.phase, now_s, c.n_covered / n, "hotspots covered", counted)
    tally = search_tally(c, f.found)
    if tally.n_true is not None:
        fraction, measured = tally.placed / max(tally.n_true, 1), "true hotspots placed"
    else:
        resolved = tally.estimates - tally.remaining
        fraction, measured = resolved / max(tally.estimates, 1), "estimates resolved"
    return Header(f.phase, now_s, fraction, measured, tally.phrase())


def snapshot(f: Flight) -> SwarmSnapshot:
    """The swarm as MQTT publishes it."""
    now_s = f.clock.now_s()
    positions = f.positions()
    since = now_s if f.survey_start_s is None else f.survey_start_s
    return SwarmSnapshot(
        t_s=now_s,
        phase=f.phase,
        vehicles=tuple(
            VehicleSnapshot.of(
                m.link.state,
                xy=positions[m.index],
                role=m.label,
                now_s=now_s,
                setpoint=m.link.setpoint,
                sortie=None
                if f.sorties is None
                else (int(f.sorties.sensors_left[m.index]), int(f.sorties.sortie[m.index])),
                awaiting_reload=f.sorties is not None and m.sysid in f.sorties.awaiting,
            )
            for m in f.members
        ),
        coverage=CoverageSnapshot.of(f.coverage, elapsed_s=now_s - since),
    )


class FlightMapSource:
    """What the operator's map shows of a live flight (the same snapshot MQTT publishes)."""

    def __init__(self, f: Flight) -> None:
        self._f = f

    def mission(self) -> Json:
        return mission_doc(self._f.mission)

    def frame(self) -> Json | None:
        f = self._f
        return frame(f.mission, snapshot(f), coverage=f.coverage, found=f.found)

    def timeline(self) -> list[Json] | None:
        return None


async def publish(f: Flight, bridge: MqttBridge) -> None:
    """Hand the bridge a fresh snapshot at the mission's MQTT state rate."""
    period_s = 1.0 / f.mission.mqtt.state_rate_hz
    while True:
        bridge.update(snapshot(f))
        await asyncio.sleep(f.clock.wall_s(period_s))
