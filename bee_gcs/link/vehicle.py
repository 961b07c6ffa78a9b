"""One link per vehicle: telemetry state, commands matched to COMMAND_ACK, a setpoint slot.

The receive loop (the router) calls `handle(frame)`; everything that waits for
the vehicle (a COMMAND_ACK, a mode or arming seen in HEARTBEAT) is a future
resolved from there, never a polling loop. ArduPilot and PX4 differ in mode
numbers and in what they stream unasked; the dialect comes from HEARTBEAT.autopilot.
"""

from __future__ import annotations

import asyncio
import logging
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

from bee_gcs.errors import LinkTimeoutError
from bee_gcs.link import codec as mav
from bee_gcs.link.codec import Codec, Frame, FrameKind
from bee_gcs.link.commands import CommandParams, VehicleCommands
from bee_gcs.link.identity import IdentityConflict, SequenceWatch
from bee_gcs.link.modes import (
    LAND_MODE,
    PLAN_MODE,
    RTL_MODE,
    custom_mode_of,
    mode_name,
)
from bee_gcs.link.parameters import ParamValue, VehicleParameters
from bee_gcs.link.statustext import StatustextChunks
from bee_gcs.model import (
    Autopilot,
    GlobalSetpoint,
    LandedState,
    LinkQuality,
    MissionClock,
    VehicleState,
)

__all__ = [  # with the mode tables the flight and replay take from here
    "ESTIMATOR_MESSAGE",
    "LAND_MODE",
    "PLAN_MODE",
    "RTL_MODE",
    "TELEMETRY_MESSAGES",
    "UNUSED_MESSAGES",
    "CommandParams",
    "ParamValue",
    "Peer",
    "VehicleLink",
    "custom_mode_of",
    "mode_name",
]

log = logging.getLogger(__name__)

# What the flight needs streamed (ArduPilot sends nothing but HEARTBEAT unasked):
# the position at the telemetry rate, the rest slowly (hundreds of vehicles share
# one GCS core, and decoding is most of its work). Rates in Hz, None: the telemetry rate.
TELEMETRY_MESSAGES: dict[str, float | None] = {
    "GLOBAL_POSITION_INT": None,
    "SYS_STATUS": 1.0,
    "GPS_RAW_INT": 1.0,
    "EXTENDED_SYS_STATE": 1.0,
    "HOME_POSITION": 0.5,
}
# PX4 streams its estimator state unasked (and GLOBAL_POSITION_INT only with a valid one).
ESTIMATOR_MESSAGE = {Autopilot.ARDUPILOT: "EKF_STATUS_REPORT"}
# Streams PX4 sends by default that the flight does not use: switched off.
UNUSED_MESSAGES = {Autopilot.PX4: ("ATTITUDE", "LOCAL_POSITION_NED", "VFR_HUD")}

_STATUSTEXT_KEPT = 8
# The mission protocol's answers, for the plan transfer under way (link/plans.py).
_PLAN_MESSAGES = (
    "MISSION_REQUEST_INT",
    "MISSION_REQUEST",
    "MISSION_COUNT",
    "MISSION_ITEM_INT",
    "MISSION_ACK",
)
# Gaps in our setpoint stream this long (mission seconds) are recorded: PX4
# wants more than 2 Hz, so a shorter one is jitter (and a COM_OF_LOSS_T below it is
# never blamed on us).
SETPOINT_GAP_S = 0.5


@dataclass
class _Waiter:
    predicate: Callable[[VehicleState], bool]
    future: asyncio.Future[VehicleState]


@dataclass(eq=False)
class Peer:
    """Where a vehicle's packets came from, with that peer's codec; replies go back there."""

    send: Callable[[bytes], None]
    codec: Codec
    label: str  # "URL ADDRESS"
    connection: int = 0  # the transport's index
    address: str = ""


class VehicleLink(VehicleCommands, VehicleParameters):
    """Our MAVLink session with one vehicle (sysid, autopilot component).

    Let go (`let_go`), it is sent nothing at all: no setpoint, no command, no
    resend, no parameter read (the router's HEARTBEATs go to its peer, not through
    here), until `take_back`.
    """

    def __init__(
        self,
        sysid: int,
        *,
        clock: MissionClock,
        gcs_sysid: int = 255,
        compid: int = mav.MAV_COMP_ID_AUTOPILOT1,
        command_params: CommandParams | None = None,
        vehicle_id: int | None = None,
        connection: str = "",
    ) -> None:
        self.sysid = sysid
        self.vehicle_id = sysid if vehicle_id is None else vehicle_id  # (connection, sysid)
        self.connection = connection
        self.conflict: IdentityConflict | None = None  # a second source claims our sysid
        self.compid = compid
        self._clock = clock
        self._gcs_sysid = gcs_sysid
        self._params = command_params or CommandParams()
        self._state = VehicleState(sysid=self.vehicle_id)  # shown and published by it
        self._dirty: dict[str, Any] = {}
        self._quality = LinkQuality()
        self._sequence = SequenceWatch()
        self.resends = []
        self._next_resend_s = 0.0
        self._acks: dict[int, asyncio.Queue[int]] = {}
        self._locks: dict[int, asyncio.Lock] = {}
        self._waiters: list[_Waiter] = []
        self.params_heard = {}
        self._param_waiters = {}
        self._param_locks = {}
        self.peer: Peer | None = None
        self._setpoint: GlobalSetpoint | None = None  # latest-value slot, streamed by the router
        self.setpoints_sent = 0
        # Our own stream: when the last setpoint went, or the slot was filled (None: it is
        # empty), and the gaps of at least SETPOINT_GAP_S since (when each ended, its
        # length), mission seconds.
        self.setpoint_sent_s: float | None = None
        self.setpoint_gaps: deque[tuple[float, float]] = deque(maxlen=16)
        self.setpoint_gap_count = 0  # all recorded, kept or not
        self.released = False
        self.statustexts: deque[str] = deque(maxlen=_STATUSTEXT_KEPT)  # whole messages
        self._chunks = StatustextChunks()
        self._dispatch: dict[str, Callable[[Any], None]] = {
            "HEARTBEAT": self._on_heartbeat,
            "GLOBAL_POSITION_INT": self._on_global_position,
            "SYS_STATUS": self._on_sys_status,
            "BATTERY_STATUS": self._on_battery_status,
            "GPS_RAW_INT": self._on_gps_raw,
            "EKF_STATUS_REPORT": self._on_ekf_status,
            "ESTIMATOR_STATUS": self._on_estimator_status,
            "EXTENDED_SYS_STATE": self._on_extended_sys_state,
            "HOME_POSITION": self._on_home_position,
            "VFR_HUD": self._on_vfr_hud,
            "COMMAND_ACK": self._on_command_ack,
            "STATUSTEXT": self._on_statustext,
            "PARAM_VALUE": self.on_param_value,
        }
        for name in _PLAN_MESSAGES:
            self._dispatch[name] = self._on_plan_message
        self.plan_inbox: asyncio.Queue[Any] | None = None  # a plan transfer's (link/plans.py)
        self.plan_lock = asyncio.Lock()
        self._unhandled: set[str] = set()
        self._estimator_heard = False

    def renumber(self, vehicle_id: int) -> None:
        """The router's new id for this vehicle (before the flight knows it)."""
        self.vehicle_id = vehicle_id
        self._dirty["sysid"] = vehicle_id

    # -- state -----------------------------------------------------------------------------

    @property
    def state(self) -> VehicleState:
        """The latest telemetry as one frozen value."""
        if self._dirty:
            self._state = self._state.updated(self._dirty)
            self._dirty = {}
        return self._state

    @property
    def clock(self) -> MissionClock:
        return self._clock

    @property
    def autopilot(self) -> Autopilot:
        return self._dirty.get("autopilot", self._state.autopilot)  # type: ignore[no-any-return]

    def handle(self, frame: Frame) -> None:
        """Take in one frame from this vehicle (called from the receive path)."""
        if frame.kind is not FrameKind.MESSAGE:
            self._count_error(frame.kind)
            return
        if not self._count_sequence(frame.seq):
            return  # late, or another stream's (identity.SequenceWatch): not our state
        self._dirty["last_heard_s"] = self._clock.now_s()
        handler = self._dispatch.get(frame.type)
        if handler is None:
            if frame.type not in self._unhandled:
                self._unhandled.add(frame.type)
                log.debug("vehicle %d: %s not used", self.sysid, frame.type)
        else:
            try:
                handler(frame.msg)
            except (AttributeError, TypeError, ValueError) as exc:
                # One malformed message must not kill the receive loop.
                log.warning("vehicle %d: bad %s: %s", self.sysid, frame.type, exc)
        self._wake()

    def _count_error(self, kind: FrameKind) -> None:
        q = self._quality
        if kind is FrameKind.CRC_ERROR:
            self._quality = replace(q, crc_errors=q.crc_errors + 1)
        elif kind is FrameKind.BAD_SIGNATURE:
            self._quality = replace(q, bad_signatures=q.bad_signatures + 1)
        elif kind is FrameKind.REPLAYED:
            self._quality = replace(q, replayed=q.replayed + 1)
        else:
            return
        self._dirty["link"] = self._quality

    def _count_sequence(self, seq: int) -> bool:
        """Count one frame; True if it continues the vehicle's sequence stream."""
        gap = self._sequence.step(seq)
        q = self._quality
        self._quality = LinkQuality(
            received=q.received + 1,
            sequence_gaps=q.sequence_gaps + (gap or 0),
            crc_errors=q.crc_errors,
            bad_signatures=q.bad_signatures,
            replayed=q.replayed,
        )
        self._dirty["link"] = self._quality
        return gap is not None

    @property
    def sequence_interleaved(self) -> bool:
        """Do this vehicle's frames look like two sequence streams (two vehicles, one sysid)?"""
        return self._sequence.interleaved

    def _wake(self) -> None:
        if not self._waiters:
            return
        state = self.state
        still: list[_Waiter] = []
        for w in self._waiters:
            if w.future.done():
                continue
            if w.predicate(state):
                w.future.set_result(state)
            else:
                still.append(w)
        self._waiters = still

    async def wait_for(
        self, predicate: Callable[[VehicleState], bool], *, timeout_s: float | None
    ) -> VehicleState:
        """The first state, now or later, where `predicate` holds; None: no timeout here."""
        state = self.state
        if predicate(state):
            return state
        future: asyncio.Future[VehicleState] = asyncio.get_running_loop().create_future()
        self._waiters.append(_Waiter(predicate, future))
        if timeout_s is None:
            return await future
        try:
            async with asyncio.timeout(self._clock.wall_s(timeout_s)):
                return await future
        except TimeoutError as exc:
            raise LinkTimeoutError(self.vehicle_id, timeout_s) from exc

    # -- dispatch --------------------------------------------------------------------------

    def _on_heartbeat(self, m: Any) -> None:
        if m.autopilot == mav.MAV_AUTOPILOT_ARDUPILOTMEGA:
            autopilot = Autopilot.ARDUPILOT
        elif m.autopilot == mav.MAV_AUTOPILOT_PX4:
            autopilot = Autopilot.PX4
        else:
            return  # a component without an autopilot (camera, gimbal): not the vehicle's state
        armed = bool(m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
        d = self._dirty
        d["autopilot"] = autopilot
        d["custom_mode"] = int(m.custom_mode)
        mode = mode_name(autopilot, int(m.custom_mode))
        if mode != d.get("mode", self._state.mode):
            d["mode_since_s"] = d["last_heard_s"]
        d["mode"] = mode
        d["armed"] = armed

    def _on_global_position(self, m: Any) -> None:
        if m.lat == 0 and m.lon == 0:
            return  # ArduPilot's placeholder before its EKF has a position
        d = self._dirty
        if self.autopilot is Autopilot.PX4 and not self._estimator_heard:
            # PX4 sends GLOBAL_POSITION_INT only with a valid global estimate.
            d["estimator_ready"] = True
        d["lat_deg"] = m.lat * 1e-7
        d["lon_deg"] = m.lon * 1e-7
        d["alt_amsl_m"] = m.alt * 1e-3
        d["rel_alt_m"] = m.relative_alt * 1e-3
        d["velocity_ned_m_s"] = (m.vx * 0.01, m.vy * 0.01, m.vz * 0.01)
        if m.hdg != 0xFFFF:
            d["heading_deg"] = m.hdg * 0.01
        d["position_t_s"] = d["last_heard_s"]
        d["vehicle_clock_s"] = mav.boot_clock_s(m)

    def _on_sys_status(self, m: Any) -> None:
        if m.battery_remaining >= 0:
            self._dirty["battery_pct"] = float(m.battery_remaining)

    def _on_battery_status(self, m: Any) -> None:
        if m.battery_remaining >= 0:
            self._dirty["battery_pct"] = float(m.battery_remaining)

    def _on_gps_raw(self, m: Any) -> None:
        self._dirty["gps_fix"] = int(m.fix_type)
        self._dirty["satellites"] = int(m.satellites_visible)

    def _on_ekf_status(self, m: Any) -> None:
        # ArduPilot's EKF is usable for position control with an absolute horizontal position.
        self._dirty["estimator_ready"] = bool(m.flags & mav.EKF_POS_HORIZ_ABS)

    def _on_estimator_status(self, m: Any) -> None:
        self._estimator_heard = True
        self._dirty["estimator_ready"] = bool(m.flags & mav.ESTIMATOR_POS_HORIZ_ABS)

    def _on_extended_sys_state(self, m: Any) -> None:
        try:
            self._dirty["landed"] = LandedState(int(m.landed_state))
        except ValueError:
            self._dirty["landed"] = LandedState.UNKNOWN

    def _on_home_position(self, m: Any) -> None:
        self._dirty["home_lat_deg"] = m.latitude * 1e-7
        self._dirty["home_lon_deg"] = m.longitude * 1e-7

    def _on_vfr_hud(self, m: Any) -> None:
        self._dirty["heading_deg"] = float(m.heading)

    def _on_command_ack(self, m: Any) -> None:
        if m.target_system not in (0, self._gcs_sysid):
            return  # another ground station's answer
        queue = self._acks.get(int(m.command))
        if queue is None:
            return
        if queue.full():
            queue.get_nowait()  # keep the newest answers
        queue.put_nowait(int(m.result))

    def _on_plan_message(self, m: Any) -> None:
        queue = self.plan_inbox
        if queue is None or m.target_system not in (0, self._gcs_sysid):
            return  # no transfer of ours under way, or another ground station's
        if queue.full():
            queue.get_nowait()  # keep the newest answers
        queue.put_nowait(m)

    def _on_statustext(self, m: Any) -> None:
        text = m.text if isinstance(m.text, str) else bytes(m.text).decode(errors="replace")
        text = text.split("\x00", 1)[0]
        whole = self._chunks.add(
            text,
            severity=int(m.severity),
            msg_id=int(getattr(m, "id", 0) or 0),  # MAVLink 1 has no chunks
            chunk_seq=int(getattr(m, "chunk_seq", 0) or 0),
            now_s=self._clock.now_s(),
        )
        for severity, message in whole:
            self.statustexts.append(message)
            level = logging.WARNING if severity <= 4 else logging.INFO
            log.log(
                level,
                "vehicle %d says: %s",
                self.vehicle_id,
                message,
                extra={"vehicle_id": self.vehicle_id},
            )

    # -- sending ---------------------------------------------------------------------------

    @property
    def setpoint(self) -> GlobalSetpoint | None:
        """The setpoint the router streams to it (None: nothing)."""
        return self._setpoint

    @setpoint.setter
    def setpoint(self, sp: GlobalSetpoint | None) -> None:
        if sp is None:
            self.setpoint_sent_s = None  # not meant to stream: no gap
        elif self._setpoint is None:
            self.setpoint_sent_s = self._clock.now_s()  # meant to stream from now on
        self._setpoint = sp

    def let_go(self) -> None:
        """Out of our hands: nothing is sent to it from now on, queued resends included."""
        self.released = True
        self.setpoint = None
        self.resends.clear()

    def take_back(self) -> None:
        """Ours again (the operator's rejoin): it may be sent setpoints and commands."""
        self.released = False

    def transmit(self, encode: Callable[[Codec], bytes]) -> bool:
        """Encode with the vehicle's peer codec and send; False while no peer is known,
        and for a released vehicle."""
        peer = self.peer
        if peer is None or self.released:
            return False
        peer.send(encode(peer.codec))
        return True

    def send_setpoint(self) -> bool:
        """Send the slot's setpoint once (the router calls this at the setpoint rate)."""
        sp = self._setpoint
        if sp is None:
            return False
        sent = self.transmit(
            lambda c: c.position_target_global(
                target_system=self.sysid,
                target_component=self.compid,
                lat_deg=sp.lat_deg,
                lon_deg=sp.lon_deg,
                rel_alt_m=sp.rel_alt_m,
            )
        )
        self.setpoints_sent += sent
        if sent:
            now_s = self._clock.now_s()
            last_s = self.setpoint_sent_s
            if last_s is not None and now_s - last_s >= SETPOINT_GAP_S:
                self.setpoint_gaps.append((now_s, now_s - last_s))
                self.setpoint_gap_count += 1
            self.setpoint_sent_s = now_s
        return sent

    def setpoint_lapse_s(self, at_s: float, *, window_s: float) -> float:
        """The longest gap in our setpoint stream to it as it stood at `at_s`: one going on
        then (as long as it had lasted by then), or one ended within `window_s` before."""
        last_s = self.setpoint_sent_s
        going_on_s = at_s - last_s if self.setpoint is not None and last_s is not None else 0.0
        ended = (
            min(gap_s, at_s - (end_s - gap_s))
            for end_s, gap_s in self.setpoint_gaps
            if at_s - end_s <= window_s
        )
        return max(going_on_s, *ended, 0.0)
