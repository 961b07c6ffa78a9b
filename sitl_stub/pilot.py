"""An RC pilot who takes a vehicle over (fault `pilot`) and later hands it back.

The pilot flips the mode switch: ArduCopter goes to LOITER and PX4 to Position (POSCTL)
unless the fault names another mode, with centred sticks, so the vehicle holds where it
is. From then on the vehicle has an RC link, which PX4's manual modes and failsafe
fallbacks need. At the end of the fault's duration the pilot switches back to the mode
it took the vehicle from; PX4 refuses OFFBOARD then unless setpoints are streaming, and
the vehicle stays where the pilot left it.
"""

from __future__ import annotations

import logging
import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from sitl_stub import modes
from sitl_stub.state import VehicleState

log = logging.getLogger(__name__)

M = mavlink2


def tick(v: VehicleState, now_s: float) -> None:
    """Act on a pending takeover, or hand back when its time is up."""
    faults = v.faults
    if faults.pilot_request is not None:
        mode, until_s = faults.pilot_request
        faults.pilot_request = None
        _take_over(v, mode or v.dialect.pilot_mode, until_s)
    elif v.pilot_return_mode is not None and now_s >= faults.pilot_until_s:
        back = v.pilot_return_mode
        v.pilot_return_mode = None
        result = modes.set_mode(v, back)
        log.info("vehicle %d: pilot hands back to %s (result %d)", v.sysid, back, result)


def _take_over(v: VehicleState, mode: str, until_s: float) -> None:
    v.rc_present = True
    before = v.mode.name
    result = modes.set_mode(v, mode)
    log.info("vehicle %d: pilot switches %s -> %s (result %d)", v.sysid, before, mode, result)
    if result != modes.ACCEPTED:
        v.statustext(M.MAV_SEVERITY_WARNING, f"RC: mode {mode} refused")
        return
    v.faults.pilot_until_s = until_s
    v.pilot_return_mode = before if math.isfinite(until_s) else None
