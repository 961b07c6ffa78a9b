"""Commands to one vehicle: COMMAND_LONG matched to COMMAND_ACK, modes, arming, resends.

`VehicleCommands` is the command half of `VehicleLink` (link/vehicle.py), which
holds the state these methods read and resolves their ACK queues and state
waits from the receive path. One retry loop per command, each try confirmed
from telemetry where the command changes what HEARTBEAT shows.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable
from dataclasses import dataclass

from bee_gcs.errors import (
    CommandRejectedError,
    CommandTimeoutError,
    CommandWithheldError,
    ReleaseFailedError,
)
from bee_gcs.link import codec as mav
from bee_gcs.link.codec import Codec
from bee_gcs.link.modes import PX4_MODES, custom_mode_of
from bee_gcs.model import Autopilot, MissionClock, VehicleState

log = logging.getLogger(__name__)

# A mode change nobody will confirm (a silent vehicle, the second Ctrl-C) is said
# again this often, one a setpoint tick at most: a fading link may pass one of them.
_RESEND_SPACING_S = 0.5
# After an ACCEPTED, the state must show the change within the ACK timeout plus two
# HEARTBEAT periods (1 Hz).
_CONFIRM_S = 2.0


@dataclass(frozen=True)
class CommandParams:
    """How long to wait for a COMMAND_ACK (mission seconds) and how often to retry."""

    timeout_s: float = 1.5
    retries: int = 3


@dataclass(frozen=True)
class Release:
    """How one sensor is released: MAV_CMD_DO_GRIPPER (`gripper` is its instance, 1 the
    first) or, with `gripper` None, MAV_CMD_DO_SET_SERVO `servo_channel` to `servo_pwm`."""

    gripper: int | None = 1
    servo_channel: int = 0
    servo_pwm: int = 0

    @property
    def command(self) -> int:
        return int(mav.MAV_CMD_DO_GRIPPER if self.gripper is not None else mav.MAV_CMD_DO_SET_SERVO)


# A DENIED or FAILED release is tried once more (a gripper that stuck may open on the
# second pulse); after that the sensor counts as kept.
RELEASE_TRIES = 2


class VehicleCommands:
    """The commands of a `VehicleLink`; the attributes below are the link's."""

    sysid: int
    compid: int
    vehicle_id: int
    _clock: MissionClock
    _params: CommandParams
    _acks: dict[int, asyncio.Queue[int]]
    _locks: dict[int, asyncio.Lock]
    resends: list[tuple[Callable[[Codec], bytes], int]]  # (encode, times left)
    _next_resend_s: float
    released: bool  # out of our hands: nothing is sent (VehicleLink.let_go)

    @property
    def autopilot(self) -> Autopilot:
        raise NotImplementedError

    @property
    def state(self) -> VehicleState:
        raise NotImplementedError

    def transmit(self, encode: Callable[[Codec], bytes]) -> bool:
        raise NotImplementedError

    async def wait_for(
        self, predicate: Callable[[VehicleState], bool], *, timeout_s: float | None
    ) -> VehicleState:
        raise NotImplementedError

    async def command(
        self,
        command: int,
        *,
        param1: float = 0.0,
        param2: float = 0.0,
        param3: float = 0.0,
        param4: float = 0.0,
        param5: float = 0.0,
        param6: float = 0.0,
        param7: float = 0.0,
        params: CommandParams | None = None,
        confirm: Callable[[VehicleState], bool] | None = None,
        what: str | None = None,
    ) -> None:
        """COMMAND_LONG until ACCEPTED and, with `confirm`, until the telemetry shows it.

        One retry loop, at most `retries + 1` sends: a try ends when no ACK came
        within `timeout_s` of the send or of the last IN_PROGRESS, or when an
        ACCEPTED one is not confirmed within `timeout_s` plus two HEARTBEAT
        periods (PX4 can accept a mode it will not fly). The ACK queue is
        registered before the first send; each retry increments `confirmation`.
        CommandRejectedError on a refusal; CommandTimeoutError naming the tries
        and the mission seconds they took; CommandWithheldError, and no more
        tries, once the vehicle is released.
        """
        p = params or self._params
        name = what or mav.command_name(command)
        lock = self._locks.setdefault(command, asyncio.Lock())
        async with lock:
            started_s = self._clock.now_s()
            queue: asyncio.Queue[int] = asyncio.Queue(maxsize=4)
            self._acks[command] = queue
            try:
                for confirmation in range(p.retries + 1):

                    def encode(c: Codec, n: int = confirmation) -> bytes:
                        return c.command_long(
                            target_system=self.sysid,
                            target_component=self.compid,
                            command=command,
                            confirmation=n,
                            param1=param1,
                            param2=param2,
                            param3=param3,
                            param4=param4,
                            param5=param5,
                            param6=param6,
                            param7=param7,
                        )

                    if self.released:
                        raise CommandWithheldError(self.vehicle_id, name)
                    self.transmit(encode)
                    result = await self._await_result(queue, p.timeout_s)
                    if result is None:
                        log.debug(
                            "vehicle %d: %s: no ACK (try %d)",
                            self.vehicle_id,
                            name,
                            confirmation + 1,
                        )
                        continue
                    if result != mav.MAV_RESULT_ACCEPTED:
                        raise CommandRejectedError(self.vehicle_id, name, mav.result_name(result))
                    if confirm is None:
                        return
                    try:
                        await self.wait_for(confirm, timeout_s=p.timeout_s + _CONFIRM_S)
                        return
                    except TimeoutError:
                        log.warning(
                            "vehicle %d: %s accepted but not shown (try %d; %s)",
                            self.vehicle_id,
                            name,
                            confirmation + 1,
                            self.state.mode,
                        )
            finally:
                del self._acks[command]
        raise CommandTimeoutError(
            self.vehicle_id, name, self._clock.now_s() - started_s, tries=p.retries + 1
        )

    async def _await_result(self, queue: asyncio.Queue[int], timeout_s: float) -> int | None:
        """The final result within `timeout_s` of the last sign of life; None on silence."""
        while True:
            try:
                async with asyncio.timeout(self._clock.wall_s(timeout_s)):
                    result = await queue.get()
            except TimeoutError:
                return None
            if result != mav.MAV_RESULT_IN_PROGRESS:
                return result

    async def release(self, how: Release, *, params: CommandParams | None = None) -> int:
        """Release one sensor; returns the tries it took (1 or 2).

        Success is an ACCEPTED (after any IN_PROGRESS: PX4's gripper answers that first
        and ACCEPTED once it has opened). A DENIED or FAILED is tried once more, a new
        command (confirmation 0 again); ReleaseFailedError with both results after
        that. No answer at all is CommandTimeoutError, as for every command.
        """
        if how.gripper is not None:
            param1, param2 = float(how.gripper), float(mav.GRIPPER_ACTION_RELEASE)
        else:
            param1, param2 = float(how.servo_channel), float(how.servo_pwm)
        results: list[str] = []
        for tries in range(1, RELEASE_TRIES + 1):
            try:
                await self.command(how.command, param1=param1, param2=param2, params=params)
            except CommandRejectedError as exc:
                results.append(exc.result)
                log.warning(
                    "vehicle %d: release %s (try %d of %d)",
                    self.vehicle_id, exc.result, tries, RELEASE_TRIES,
                )  # fmt: skip
                continue
            return tries
        raise ReleaseFailedError(self.vehicle_id, mav.command_name(how.command), tuple(results))

    # -- high-level commands (each confirmed from HEARTBEAT) --------------------------------

    def _mode_args(self, name: str) -> tuple[float, float]:
        """DO_SET_MODE's param2 and param3 for mode `name` of this vehicle's autopilot."""
        autopilot = self.autopilot
        if autopilot is Autopilot.ARDUPILOT:
            return float(custom_mode_of(autopilot, name)), 0.0
        main, sub = PX4_MODES[name]
        return float(main), float(sub)

    async def set_mode(self, name: str, *, params: CommandParams | None = None) -> None:
        """Switch mode and wait until HEARTBEAT shows it."""
        wanted = custom_mode_of(self.autopilot, name)
        param2, param3 = self._mode_args(name)
        await self.command(
            mav.MAV_CMD_DO_SET_MODE,
            param1=float(mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED),
            param2=param2,
            param3=param3,
            params=params,
            confirm=lambda s: s.custom_mode == wanted,
            what=f"set mode {name}",
        )

    async def arm(self, *, params: CommandParams | None = None) -> None:
        """Arm and wait until HEARTBEAT says armed."""
        await self.command(
            mav.MAV_CMD_COMPONENT_ARM_DISARM,
            param1=1.0,
            params=params,
            confirm=lambda s: s.armed,
            what="arm",
        )

    async def disarm(self, *, params: CommandParams | None = None) -> None:
        """Disarm (refused by both autopilots in the air) and wait until HEARTBEAT says so."""
        await self.command(
            mav.MAV_CMD_COMPONENT_ARM_DISARM,
            param1=0.0,
            params=params,
            confirm=lambda s: not s.armed,
            what="disarm",
        )

    async def takeoff(self, rel_alt_m: float, *, params: CommandParams | None = None) -> None:
        """MAV_CMD_NAV_TAKEOFF to `rel_alt_m` above home (ArduPilot GUIDED)."""
        await self.command(mav.MAV_CMD_NAV_TAKEOFF, param7=rel_alt_m, params=params)

    async def change_speed(self, speed_m_s: float, *, params: CommandParams | None = None) -> None:
        """MAV_CMD_DO_CHANGE_SPEED: ground speed (param1 1) `speed_m_s`, throttle as it is.

        Both autopilots drop it at the next mode change: say it again after each one.
        """
        await self.command(
            mav.MAV_CMD_DO_CHANGE_SPEED, param1=1.0, param2=speed_m_s, param3=-1.0, params=params
        )

    async def request_interval(
        self, message: str, rate_hz: float, *, params: CommandParams | None = None
    ) -> None:
        """MAV_CMD_SET_MESSAGE_INTERVAL for one message at `rate_hz`."""
        await self.command(
            mav.MAV_CMD_SET_MESSAGE_INTERVAL,
            param1=float(mav.message_id(message)),
            param2=1e6 / rate_hz,
            params=params,
        )

    async def stop_stream(self, message: str, *, params: CommandParams | None = None) -> None:
        """MAV_CMD_SET_MESSAGE_INTERVAL -1: the vehicle stops sending `message`."""
        await self.command(
            mav.MAV_CMD_SET_MESSAGE_INTERVAL,
            param1=float(mav.message_id(message)),
            param2=-1.0,
            params=params,
        )

    def send_mode_unconfirmed(self, name: str, *, times: int = 1) -> None:
        """Send a mode change without waiting, `times` times: now, then spaced across ticks.

        For when nobody would confirm it (a silent vehicle, the second Ctrl-C).
        """
        if self.autopilot is Autopilot.UNKNOWN or self.released:
            return
        param2, param3 = self._mode_args(name)

        def encode(c: Codec) -> bytes:
            return c.command_long(
                target_system=self.sysid,
                target_component=self.compid,
                command=mav.MAV_CMD_DO_SET_MODE,
                param1=float(mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED),
                param2=param2,
                param3=param3,
            )

        self.transmit(encode)
        if times > 1:
            self.resends.append((encode, times - 1))
            self._next_resend_s = self._clock.now_s() + _RESEND_SPACING_S

    def send_resends(self, now_s: float) -> None:
        """The next spaced resend, if its time has come (the router calls this each tick)."""
        if not self.resends or now_s < self._next_resend_s:
            return
        encode, left = self.resends[0]
        self.transmit(encode)
        if left > 1:
            self.resends[0] = (encode, left - 1)
        else:
            self.resends.pop(0)
        self._next_resend_s = now_s + _RESEND_SPACING_S
