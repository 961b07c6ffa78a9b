"""Two sources claiming one sysid on one connection (link/identity.py finds them).

Before take-off the flight stops (MissionFailedError, exit 1) with one line
naming the sysid and both sources: nothing has flown, and which of the two
would obey is a coin toss. In flight that vehicle is quarantined: role
"quarantined", its setpoint slot emptied, no command sent to it again (not even
RTL at the end: a command could reach either vehicle), the operator told, and
its share re-planned to the others like any vehicle out of the plan. An autopilot
of a type the mission does not fly (`vehicles.allowed_types`) stops the flight
before take-off the same way; later it is only kept out (the router never admits it).
"""

from __future__ import annotations

from bee_gcs.errors import MissionFailedError, VehicleTypeError
from bee_gcs.flight.actions import release
from bee_gcs.flight.context import Flight
from bee_gcs.flight.failsafes import Role
from bee_gcs.link.identity import IdentityConflict

_BEFORE_TAKEOFF = ("connect", "preflight")


async def watch(f: Flight) -> None:
    """Act on every conflict the router records, as it is recorded (a background task)."""
    done = 0
    while True:
        f.router.conflict_heard.clear()
        for conflict in f.router.conflicts[done:]:
            act(f, conflict)
        done = len(f.router.conflicts)
        if _before_takeoff(f):
            try:
                f.router.check_types()
            except VehicleTypeError as exc:
                raise MissionFailedError(f.phase, str(exc)) from None
        await f.router.conflict_heard.wait()


def _before_takeoff(f: Flight) -> bool:
    """Nothing has flown: before take-off, or in it with nobody armed yet (the take-off
    may have begun between the conflict and this task's turn)."""
    if f.phase in _BEFORE_TAKEOFF:
        return True
    return f.phase == "takeoff" and not any(m.link.state.armed for m in f.members)


def act(f: Flight, conflict: IdentityConflict) -> None:
    if _before_takeoff(f):
        raise MissionFailedError(f.phase, str(conflict))
    for m in f.members:
        if m.link.vehicle_id == conflict.vehicle_id and m.role is not Role.QUARANTINED:
            release(m)
            m.role, m.role_mode = Role.QUARANTINED, ""
            m.home_commanded = True  # never commanded again, not even at the end
            m.note(f.clock.now_s(), f"quarantined: {conflict}", kind="vehicle_quarantined")
