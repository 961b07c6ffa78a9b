"""fly's sorties (issue 20): each drop flown and released, each turnaround on the ground,
the battery watch; the planner's Orders (optimiser/sorties.py) drive them.

A DROP order starts a drop: down to `drop_altitude_m` over the hotspot, held within
`drop_tolerance_m` for `dwell_s` (judged from telemetry), the release (link.release:
one retry), back up to the survey altitude. The drop point is the telemetry position
at the accepted ACK; a refused release keeps the sensor, an unanswered one counts it
as gone, and either way the hotspot stays in the plan. A HOME order, or a battery
that would not cover the way home plus the reserve, starts a turnaround: home (RTL,
to its own landing spot), landed and disarmed, `swap_s` on the ground and, with
`confirm_swap`, the operator's `reloaded`, then the pre-flight checks, arm and take
off: the next sortie. A vehicle a pilot or failsafe
took is out of the plan (its sensors with it); its drop or turnaround stops there.
"""

from __future__ import annotations

import asyncio
import logging
import math
from collections.abc import Coroutine

import numpy as np

from bee_gcs import coverage as cov
from bee_gcs.drops import Drop
from bee_gcs.errors import (
    CommandError,
    CommandTimeoutError,
    LinkError,
    ReleaseFailedError,
    present,
)
from bee_gcs.flight import actions, journal, phases
from bee_gcs.flight.context import Flight, Member
from bee_gcs.flight.failsafes import Role, commanded
from bee_gcs.flight.sortie_state import SortieState
from bee_gcs.flight.watch import until
from bee_gcs.geo import cell_to_wgs84, wgs84_to_cell
from bee_gcs.link.commands import Release
from bee_gcs.model import GlobalSetpoint
from bee_gcs.optimiser import SortiePlanner
from bee_gcs.optimiser.sorties import Intent, Orders

log = logging.getLogger(__name__)

# A drop not held within this long of its order (beyond the flight there) is given up.
_DROP_SLACK_S = 60.0
# On its way home as we asked, or down after it (the watch's word for it on the ground).
_DOWN_AS_ASKED = frozenset({Role.RETURNING, Role.DOWN})
# Descent and climb speed assumed for the deadline (m/s): both autopilots' defaults exceed it.
_VERTICAL_M_S = 1.0


def start(f: Flight, planner: SortiePlanner) -> SortieState:
    """Every vehicle's first sortie (a resumed flight's: as the journal left them); home is
    its landing spot, else the start."""
    n = len(f.members)
    payload = f.mission.vehicles.payload
    servo = None if payload is None else payload.servo
    if servo is None or payload is None or payload.release == "gripper":
        how = Release(gripper=1)
    else:
        how = Release(gripper=None, servo_channel=servo.channel, servo_pwm=servo.pwm)
    home = f.landing_xy if f.landing_xy is not None else f.positions()
    now_s = f.clock.now_s()
    sensors_left = np.full(n, planner.model.capacity, dtype=np.int64)
    sortie = np.ones(n, dtype=np.int64)
    drops: list[Drop] = []
    if f.options.resume is not None:
        # The sorties as the journal left them: no sensor counted twice, none released
        # twice, and the drops of the first session in this one's metrics.
        events = f.options.resume.journal.events
        left = journal.sorties_of(events)
        for m in f.members:
            sortie[m.index], sensors_left[m.index] = left.get(m.sysid, (1, planner.model.capacity))
        drops = journal.drops_of(events, {m.sysid: m.index for m in f.members})
    return SortieState(
        planner=planner,
        how=how,
        capacity=planner.model.capacity,
        sensors_left=sensors_left,
        sortie=sortie,
        takeoff_s=np.full(n, now_s if f.airborne_t_s is None else f.airborne_t_s),
        home_xy=np.where(np.isfinite(home), home, np.asarray(f.mission.start, dtype=np.float64)),
        drops=drops,
        restored_drops=len(drops),
    )


def apply(
    f: Flight,
    s: SortieState,
    planned: Orders,
    positions: np.ndarray,
    active: np.ndarray,
    tg: asyncio.TaskGroup,
) -> np.ndarray:
    """The planner's orders carried out: drops and turnarounds started as tasks in `tg`
    (orders for a vehicle already in one are ignored); the setpoints returned."""
    for m in f.members:
        i = m.index
        if not active[i] or m.role is not Role.PLAN or i in s.busy:
            continue
        if _battery_short(f, s, m, positions[i]):
            _start(s, m, tg, _turnaround(f, s, m), "home")
        elif planned.intent[i] == Intent.DROP:
            _start(s, m, tg, _drop(f, s, m, int(planned.drop_hotspot[i])), "drop")
        elif planned.intent[i] == Intent.HOME:
            _start(s, m, tg, _turnaround(f, s, m), "home")
    return planned.setpoints


def busy_mask(s: SortieState, n: int) -> np.ndarray:
    """The vehicles in a drop or a turnaround: the survey leaves their setpoints alone."""
    mask = np.zeros(n, dtype=np.bool_)
    mask[[i for i in s.busy if i < n]] = True
    return mask


def _start(
    s: SortieState,
    m: Member,
    tg: asyncio.TaskGroup,
    work: Coroutine[object, object, None],
    what: str,
) -> None:
    task = tg.create_task(work, name=f"vehicle[{m.sysid}].{what}")
    s.busy[m.index] = task
    i = m.index

    def done(_task: asyncio.Task[None]) -> None:
        if s.busy.get(i) is task:
            del s.busy[i]

    task.add_done_callback(done)


def _battery_short(f: Flight, s: SortieState, m: Member, xy: np.ndarray) -> bool:
    """The reported battery would not cover the way home plus the reserve: say so, True."""
    battery, pct = f.mission.vehicles.battery, m.link.state.battery_pct
    if battery is None or pct is None or not np.all(np.isfinite(xy)):
        return False
    left_s = battery.endurance_s * pct / 100.0
    home_m = float(np.hypot(*(xy - s.home_xy[m.index]))) * f.mission.grid.cell_m
    way_s = home_m / f.mission.cruise_speed_mps + f.mission.survey_altitude_m / _VERTICAL_M_S
    reserve_s = battery.reserve * battery.endurance_s
    if left_s >= way_s + reserve_s:
        return False
    m.tell(
        f.clock.now_s(),
        f"battery {pct:.0f} % leaves {left_s:.0f} s, home needs {way_s + reserve_s:.0f} s "
        f"({way_s:.0f} s on the way + {reserve_s:.0f} s reserve): home early",
        kind="sortie_changed",
    )
    return True


async def _drop(f: Flight, s: SortieState, m: Member, row: int) -> None:
    """Down over hotspot `row`, hold, release, back up; never raises a command's failure."""
    mission = f.mission
    payload = present(mission.vehicles.payload, "the payload a DROP is ordered with")
    target = f.coverage.hotspots_xy[row]
    lat, lon = (float(v[0]) for v in cell_to_wgs84(mission, target.reshape(1, 2)))
    m.link.setpoint = GlobalSetpoint(lat, lon, payload.drop_altitude_m)
    try:
        if not await _hold(
            f, m, target, payload.drop_altitude_m, payload.drop_tolerance_m, payload.dwell_s
        ):
            return
        if f.coverage.covered[row]:
            return  # placed by another meanwhile: keep the sensor
        try:
            tries = await m.link.release(s.how)
        except CommandTimeoutError as exc:
            _unanswered(f, s, m, row, exc)
            return
        except CommandError as exc:
            s.failed_releases += 1
            if isinstance(exc, ReleaseFailedError) and "DENIED" in exc.results:
                # It says it has nothing to release: this sortie is over (home, reload).
                s.sensors_left[m.index] = 0
            m.tell(
                f.clock.now_s(),
                f"release over hotspot {row} failed ({exc}): sensor kept, re-planned",
            )
            return
        _record(f, s, m, row, tries)
    finally:
        if commanded(m.role):
            st = m.link.state
            if st.lat_deg is not None and st.lon_deg is not None:
                m.link.setpoint = GlobalSetpoint(st.lat_deg, st.lon_deg, mission.survey_altitude_m)


def _unanswered(f: Flight, s: SortieState, m: Member, row: int, exc: CommandTimeoutError) -> None:
    """No ACK to any try: the gripper may have opened and only the answers were lost.

    Neither autopilot reports a gripper's state over MAVLink, so nothing can be asked
    again: the hotspot is not placed (re-planned) and the sensor is counted as gone, so
    the plan never sends the vehicle to a hotspot with a sensor that may not be there
    (ArduPilot ACCEPTs a release from an empty gripper: a hotspot counted as placed and
    left empty). At worst the vehicle comes home with one sensor unused.
    """
    s.failed_releases += 1
    s.unanswered_releases += 1
    s.sensors_left[m.index] = max(int(s.sensors_left[m.index]) - 1, 0)
    m.tell(
        f.clock.now_s(),
        f"release over hotspot {row} unanswered ({exc}): the sensor may be gone, so "
        f"counted as gone ({s.sensors_left[m.index]} left), the hotspot re-planned",
    )


async def _hold(
    f: Flight, m: Member, target: np.ndarray, alt_m: float, tolerance_m: float, dwell_s: float
) -> bool:
    """Until the vehicle has stayed within `tolerance_m` of the drop point for `dwell_s`."""
    mission = f.mission
    cell_m = mission.grid.cell_m
    pos = f.positions()[m.index]
    far_m = float(np.hypot(*(pos - target))) * cell_m if np.all(np.isfinite(pos)) else 0.0
    deadline_s = (
        far_m / mission.cruise_speed_mps
        + abs(mission.survey_altitude_m - alt_m) / _VERTICAL_M_S
        + dwell_s
        + _DROP_SLACK_S
    )
    held_since: float | None = None

    def within(st: object) -> bool:
        nonlocal held_since
        s = m.link.state
        now_s = f.clock.now_s()
        if s.lat_deg is None or s.lon_deg is None or s.rel_alt_m is None:
            held_since = None
            return False
        xy = wgs84_to_cell(mission, s.lat_deg, s.lon_deg).reshape(2)
        off_m = math.hypot(*(xy - target)) * cell_m
        if off_m > tolerance_m or abs(s.rel_alt_m - alt_m) > tolerance_m:
            held_since = None
            return False
        held_since = now_s if held_since is None else held_since
        return now_s - held_since >= dwell_s

    try:
        async with asyncio.timeout(f.clock.wall_s(deadline_s)):
            return await until(f, m, within)
    except TimeoutError:
        m.tell(
            f.clock.now_s(),
            f"drop not held within {tolerance_m:g} m in {deadline_s:.0f} s: sensor kept",
        )
        return False


def _record(f: Flight, s: SortieState, m: Member, row: int, tries: int) -> None:
    """The accepted release: the drop point is where telemetry has the vehicle now."""
    st = m.link.state
    now_s = f.clock.now_s()
    if st.lat_deg is None or st.lon_deg is None:
        return
    xy = wgs84_to_cell(f.mission, st.lat_deg, st.lon_deg).reshape(2)
    f.coverage = cov.with_release(f.coverage, row, vehicle=m.index, xy=xy, t_s=now_s, step=f.step)
    s.sensors_left[m.index] -= 1
    listed = 0 if f.coverage.search is None else int(np.count_nonzero(f.coverage.listed[:row]))
    drop = Drop(m.index, int(s.sortie[m.index]), row - listed, float(xy[0]), float(xy[1]), now_s)
    s.drops.append(drop)
    error_m = math.hypot(*(xy - f.coverage.hotspots_xy[row])) * f.mission.grid.cell_m
    log.info(
        "vehicle %d: sensor released over hotspot %d (%.1f m off, sortie %d, %d tr%s); %d left",
        m.sysid, drop.hotspot, error_m, drop.sortie, tries, "y" if tries == 1 else "ies",
        s.sensors_left[m.index],
        extra={"vehicle_id": m.sysid},
    )  # fmt: skip
    if f.bridge is not None:
        f.bridge.event(
            "sensor_released",
            t_s=now_s,
            sysid=m.sysid,
            message=f"sensor released over hotspot {drop.hotspot}",
            data={"hotspot": drop.hotspot, "sortie": drop.sortie, "lat": st.lat_deg,
                  "lon": st.lon_deg, "error_m": round(error_m, 2),
                  "sensors_left": int(s.sensors_left[m.index])},
        )  # fmt: skip


async def _turnaround(f: Flight, s: SortieState, m: Member, *, landed: bool = False) -> None:
    """Home, down, swapped (and confirmed), checked, armed, airborne: the next sortie.
    `landed`: it is down already (a resumed flight found it on the ground)."""
    i, battery = m.index, f.mission.vehicles.battery
    s.turning.add(i)
    try:
        if not landed:
            m.role = Role.RETURNING
            await actions.send_home(m)
            if not await _down(f, m):
                return  # taken by its pilot or autopilot on the way: out of the plan
            log.info(
                "vehicle %d: sortie %d over, down after %.0f s airborne",
                m.sysid, s.sortie[i], f.clock.now_s() - s.takeoff_s[i],
                extra={"vehicle_id": m.sysid},
            )  # fmt: skip
        swap_s = 0.0 if battery is None else battery.swap_s
        await asyncio.sleep(f.clock.wall_s(swap_s))
        if battery is not None and battery.confirm_swap:
            event = s.reloaded.setdefault(m.sysid, asyncio.Event())
            m.tell(
                f.clock.now_s(),
                "swapped: waiting for the operator's `reloaded`",
                kind="sortie_changed",
            )
            s.awaiting.add(m.sysid)
            try:
                # No deadline of its own: the crew may take as long as the flight allows,
                # and the survey's end (its time limit, an abort) cancels this wait.
                await event.wait()
            finally:
                s.awaiting.discard(m.sysid)
            event.clear()
        if m.role not in _DOWN_AS_ASKED:
            return
        await _ready(f, m)
        s.sensors_left[i] = s.capacity
        s.sortie[i] += 1
        await phases.relaunch(f, m)
        s.takeoff_s[i] = f.clock.now_s()
        if m.role is Role.PLAN:
            log.info(
                "vehicle %d: sortie %d airborne",
                m.sysid,
                s.sortie[i],
                extra={"vehicle_id": m.sysid},
            )
    except LinkError as exc:
        m.tell(f.clock.now_s(), f"turnaround given up ({exc})")
    finally:
        s.turning.discard(i)


def resume_grounded(f: Flight, s: SortieState, tg: asyncio.TaskGroup) -> None:
    """fly --resume --take-back: each vehicle found on the ground is between sorties; it
    gets its swap (and the operator's `reloaded`) before it flies its next one."""
    resumed = f.options.resume
    if resumed is None or not resumed.take_back:
        return
    for m in f.members:
        if m.role is Role.DOWN and m.index not in s.busy:
            _start(s, m, tg, _turnaround(f, s, m, landed=True), "turnaround")


async def _down(f: Flight, m: Member) -> bool:
    """Until it is landed and disarmed (True), or someone else has it (False).

    The watch makes a vehicle home as we asked `down`: that is still ours to relaunch.
    """
    st = await m.link.wait_for(
        lambda st: (st.on_ground and not st.armed) or m.role not in _DOWN_AS_ASKED,
        timeout_s=f.mission.timeouts.return_s,
    )
    return st.on_ground and not st.armed and m.role in _DOWN_AS_ASKED


async def _ready(f: Flight, m: Member) -> None:
    """Until the pre-flight checks pass again (a full battery among them)."""
    await m.link.wait_for(
        lambda st: not phases.not_ready(f, st), timeout_s=f.mission.timeouts.preflight_s
    )
