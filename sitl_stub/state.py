"""One vehicle's state: what its modes, commands, failsafes and telemetry read and write.

`VehicleState` holds data and a few questions about it; the behaviour lives in modules
named for it (modes, arming, commands, parameters, setpoints, failsafes, telemetry), each
a set of functions over this state, and `vehicle.Vehicle` ties them together.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from sitl_stub.camera import Camera
from sitl_stub.dialect import Dialect, ModeSpec, ParamSpec, Tunables, mode_by_name
from sitl_stub.faults import FaultState
from sitl_stub.link import Link
from sitl_stub.payload import Payload, Swap
from sitl_stub.plans import PlanItem, Shape, Upload
from sitl_stub.world import BootParams, World

M = mavlink2
Ned = tuple[float, float, float]


class OnboardLog(Protocol):
    """A vehicle's onboard log (sitl_stub.onboard_log): sampled every logic tick."""

    def sample(self, v: VehicleState, now_s: float) -> None: ...

    def close(self) -> None: ...


class VehicleState:
    """One simulated autopilot's state; index `i` is its row in `World`."""

    def __init__(
        self,
        i: int,
        *,
        sysid: int,
        dialect: Dialect,
        world: World,
        boot: BootParams,
        faults: FaultState,
        rng: np.random.Generator,
    ) -> None:
        self.i = i
        self.sysid = sysid
        self.dialect = dialect
        self.world = world
        self.faults = faults
        self.links: list[Link] = []
        self.params: dict[str, float] = {p.name: float(p.default) for p in dialect.params}
        self.params[dialect.sysid_param] = float(sysid)
        self.param_specs: dict[str, ParamSpec] = {p.name: p for p in dialect.params}
        self.param_names = sorted(self.params)
        self.tun: Tunables = dialect.tunables(self.params)
        jitter = float(rng.uniform(0.9, 1.1))
        self.gps_fix_at_s = boot.gps_fix_s * jitter
        self.position_ok_at_s = boot.position_ok_s * jitter
        self.gps_ok = False
        self.position_ok = False
        self.boot_ned: Ned = (world.pos[i][0], world.pos[i][1], world.pos[i][2])
        self.home_ned: Ned | None = None  # LOCAL_POSITION_NED origin is boot_ned

        self.mode: ModeSpec = mode_by_name(dialect, dialect.boot_mode)
        self.armed = False
        self.in_air = False
        self.landed_at_s: float | None = None
        self.on_ground_since_s: float | None = 0.0
        self.crashed = False
        self.failsafe: str | None = None
        self.battery_pct = 100.0
        self.consumed_mah = 0.0
        self.current_a = 0.0
        self.yaw_rad = 0.0
        self.yaw_from_setpoint = False

        # Targets, in the fleet NED frame.
        self.hold_ned: Ned | None = None
        self.guided_pos: Ned | None = None
        self.guided_vel: Ned | None = None
        self.guided_at_s = -math.inf
        self.setpoint_at_s = -math.inf  # last SET_POSITION_TARGET_* (PX4 offboard signal)
        self.target_speed_m_s: float | None = None
        self.takeoff_alt_m = 0.0
        self.takeoff_pending = False  # ArduCopter: NAV_TAKEOFF accepted, not yet airborne
        self.rtl_phase = ""
        self.rtl_phase_at_s = 0.0
        # SMART_RTL's path: points 2 m apart from arming on, at most PATH_POINTS of them
        # (ArduCopter's SRTL_ACCURACY and SRTL_POINTS); None once full (it is unavailable).
        self.path_ned: list[Ned] | None = []

        self.rc_present = False  # an RC pilot has been heard (faults: pilot)
        self.pilot_return_mode: str | None = None  # the pilot hands back to this mode
        self.gcs_seen = False
        self.gcs_heartbeat_at_s = -math.inf
        # Sim time its sockets were last read: what it could not hear while the process
        # was descheduled (sim time caught up in a burst) is no silence of the GCS's.
        self.inputs_read_s = 0.0
        self.gcs_lost = False
        self.battery_stage = 0  # 0 ok, 1 low handled, 2 critical handled
        self.fence_breached = False
        # The mission protocol's plans (FENCE, RALLY), the upload under way, the last
        # upload's (type, source, last seq, result), and what the plans mean in NED.
        self.plans: dict[int, tuple[PlanItem, ...]] = {}
        self.upload: Upload | None = None
        self.last_upload: tuple[int, tuple[int, int], int, int] | None = None
        self.fence_shapes: tuple[Shape, ...] = ()
        self.rally_ned: tuple[Ned, ...] = ()
        self.rtl_target_ned: Ned | None = None  # where RTL goes (home or a rally point)

        self.last_command: tuple[int, tuple[float, ...], int] | None = None
        self.after_ack: list[int] = []  # message ids to send after the current ACK
        self.unknown_logged: set[str] = set()
        self.onboard_log: OnboardLog | None = None  # --onboard-log: its own log
        self.text_queue: list[tuple[int, str]] = []
        self.text_id = 0  # the id of the last STATUSTEXT sent in chunks
        self.now_s = 0.0
        self.camera: Camera | None = None  # with --truth: a downward camera
        self.payload: Payload | None = None  # with --payload: a gripper and its sensors
        self.swap: Swap | None = None  # with --swap-s: the crew reloads it on the ground
        self.endurance_mah: float | None = None  # with --endurance-s: the pack it carries
        self.write_limits()

    @property
    def alt_m(self) -> float:
        return -self.world.pos[self.i][2]

    @property
    def home_or_boot_ned(self) -> Ned:
        return self.home_ned or self.boot_ned

    def write_limits(self) -> None:
        """Write the speed limits of the parameters into this vehicle's setpoint row."""
        sp = self.world.setpoint
        sp.max_climb_m_s[self.i] = self.tun.climb_m_s
        sp.max_descent_m_s[self.i] = self.tun.descent_m_s
        sp.max_speed_h_m_s[self.i] = self.target_speed_m_s or self.tun.max_speed_m_s

    def statustext(self, severity: int, text: str) -> None:
        self.text_queue.append((severity, text))

    def setpoints_streaming(self) -> bool:
        return self.now_s - self.setpoint_at_s <= self.tun.offboard_loss_s or (
            self.tun.offboard_loss_s == math.inf and self.setpoint_at_s > -math.inf
        )

    def taking_off(self) -> bool:
        return self.takeoff_pending and self.armed

    def truth(self) -> dict[str, object]:
        """The vehicle's true state, for tests (stub.query)."""
        n, e, d = self.world.pos[self.i]
        lat, lon = self.world.to_wgs84(n, e)
        home = self.home_or_boot_ned
        home_lat, home_lon = self.world.to_wgs84(home[0], home[1])
        b = self.boot_ned
        return {
            "sysid": self.sysid,
            "autopilot": self.dialect.name,
            "mode": self.mode.name,
            "armed": self.armed,
            "in_air": self.in_air,
            "landed": not self.in_air,
            "crashed": self.crashed,
            "lat_deg": lat,
            "lon_deg": lon,
            "alt_m": -d,
            "alt_amsl_m": self.world.home_alt_m - d,
            "north_m": n,
            "east_m": e,
            "local_ned_m": [n - b[0], e - b[1], d - b[2]],
            "vel_ned_m_s": list(self.world.vel[self.i]),
            "speed_limit_m_s": float(self.world.setpoint.max_speed_h_m_s[self.i]),
            "changed_speed_m_s": self.target_speed_m_s,
            "home_lat_deg": home_lat,
            "home_lon_deg": home_lon,
            "battery_pct": self.battery_pct,
            "gps_ok": self.gps_ok,
            "position_ok": self.position_ok,
            "failsafe": self.failsafe,
            "rtl_phase": self.rtl_phase,
            "path_points": None if self.path_ned is None else len(self.path_ned),
            "silent": self.faults.silent(self.now_s),
            "rc_present": self.rc_present,
            "mavlink1": self.faults.mavlink1,
            "rejected_v2": sum(link.rejected_v2 for link in self.links),
            "camera_passes": 0 if self.camera is None else self.camera.passes,
            "detections": 0 if self.camera is None else self.camera.detections,
            "rejected_unsigned": sum(link.rejected for link in self.links),
            "dropped_in": self.faults.dropped_in,
            "dropped_out": self.faults.dropped_out,
            "corrupted": self.faults.corrupted,
            "sim_time_s": self.now_s,
            "setpoint_age_s": (
                None if self.setpoint_at_s == -math.inf else self.now_s - self.setpoint_at_s
            ),
            "params": dict(self.params),
            "fence_items": len(self.plans.get(M.MAV_MISSION_TYPE_FENCE, ())),
            "rally_items": len(self.plans.get(M.MAV_MISSION_TYPE_RALLY, ())),
            "fence_breached": self.fence_breached,
            "consumed_mah": self.consumed_mah,
            "payload": None if self.payload is None else self._payload_truth(),
        }

    def _payload_truth(self) -> dict[str, object]:
        p = self.payload
        assert p is not None
        return {
            "sensors_left": p.sensors_left,
            "released": p.released,
            "failed": p.failed,
            "denied": p.denied,
            "empty_releases": p.empty_releases,
            "acks_lost": p.acks_lost,
            "reloads": p.reloads,
            "drops": [list(d) for d in p.drops],
        }
