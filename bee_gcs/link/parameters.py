"""The parameter protocol with one vehicle: PARAM_REQUEST_READ answered by PARAM_VALUE,
PARAM_SET confirmed by the value the vehicle echoes back.

`VehicleParameters` is the parameter half of `VehicleLink` (link/vehicle.py), whose
receive path calls `on_param_value`. Integers travel cast to float on ArduPilot and as
their bytes on PX4 (codec.param_to_wire); a value read here is always the number the
autopilot holds (PX4's COM_DL_LOSS_T is an INT32: 10, not 1.4e-44). One retry loop
per read or set, each try waiting `CommandParams.timeout_s` for the PARAM_VALUE.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from bee_gcs.errors import CommandTimeoutError, CommandWithheldError, ParamRejectedError
from bee_gcs.link import codec as mav
from bee_gcs.link.codec import Codec
from bee_gcs.link.commands import CommandParams
from bee_gcs.model import Autopilot, MissionClock

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ParamValue:
    """One parameter as the vehicle holds it: its value and its MAV_PARAM_TYPE."""

    name: str
    value: float
    mav_type: int

    @property
    def is_float(self) -> bool:
        return bool(self.mav_type == mav.MAV_PARAM_TYPE_REAL32)

    def same(self, value: float) -> bool:
        """Is `value` what this parameter holds, at its type's precision?"""
        if self.is_float:
            wire = mav.param_to_wire(value, self.mav_type, bytewise=False)
            return wire == mav.param_to_wire(self.value, self.mav_type, bytewise=False)
        return round(value) == round(self.value)


class VehicleParameters:
    """The parameter calls of a `VehicleLink`; the attributes below are the link's."""

    sysid: int
    compid: int
    vehicle_id: int
    _clock: MissionClock
    _params: CommandParams
    released: bool  # out of our hands: nothing is sent (VehicleLink.let_go)
    # Every parameter heard (ours or broadcast), and who waits for which name.
    params_heard: dict[str, ParamValue]
    _param_waiters: dict[str, list[asyncio.Queue[ParamValue]]]
    _param_locks: dict[str, asyncio.Lock]

    @property
    def autopilot(self) -> Autopilot:
        raise NotImplementedError

    def transmit(self, encode: Callable[[Codec], bytes]) -> bool:
        raise NotImplementedError

    @property
    def _bytewise(self) -> bool:
        # PX4 says MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE; ArduPilot, C_CAST.
        return self.autopilot is Autopilot.PX4

    def on_param_value(self, m: Any) -> None:
        """A PARAM_VALUE from the vehicle (the receive path calls this)."""
        name = mav.param_id(m.param_id)
        mav_type = int(m.param_type)
        value = mav.param_from_wire(float(m.param_value), mav_type, bytewise=self._bytewise)
        heard = ParamValue(name, value, mav_type)
        self.params_heard[name] = heard
        for queue in self._param_waiters.get(name, ()):
            if queue.full():
                queue.get_nowait()  # keep the newest
            queue.put_nowait(heard)

    async def read_param(self, name: str, *, params: CommandParams | None = None) -> ParamValue:
        """The parameter's value, asked for with PARAM_REQUEST_READ until a PARAM_VALUE comes.

        CommandTimeoutError when none came (ArduPilot and PX4 do not answer a name they
        do not have).
        """

        def encode(c: Codec) -> bytes:
            return c.param_request_read(
                target_system=self.sysid, target_component=self.compid, name=name
            )

        got = await self._exchange(name, encode, lambda _v: True, params, what=f"read {name}")
        return got[0]

    async def set_param(
        self,
        name: str,
        value: float,
        *,
        mav_type: int,
        params: CommandParams | None = None,
    ) -> ParamValue:
        """PARAM_SET until the vehicle echoes `value` back in a PARAM_VALUE.

        `mav_type` is the parameter's own (from `read_param`). ParamRejectedError when
        every echo held another value (the vehicle kept its own, or clamped ours);
        CommandTimeoutError when no echo came at all.
        """
        wire = mav.param_to_wire(value, mav_type, bytewise=self._bytewise)

        def encode(c: Codec) -> bytes:
            return c.param_set(
                target_system=self.sysid,
                target_component=self.compid,
                name=name,
                wire_value=wire,
                mav_type=mav_type,
            )

        got, echoed = await self._exchange(
            name, encode, lambda v: v.same(value), params, what=f"set {name}"
        )
        if not echoed:
            raise ParamRejectedError(self.vehicle_id, name, value, got.value)
        return got

    async def _exchange(
        self,
        name: str,
        encode: Callable[[Codec], bytes],
        wanted: Callable[[ParamValue], bool],
        params: CommandParams | None,
        *,
        what: str,
    ) -> tuple[ParamValue, bool]:
        """Send until a PARAM_VALUE for `name` satisfies `wanted`: (it, True); or, after the
        retries, the last one heard that did not: (it, False). CommandTimeoutError if none."""
        p = params or self._params
        lock = self._param_locks.setdefault(name, asyncio.Lock())
        async with lock:
            started_s = self._clock.now_s()
            queue: asyncio.Queue[ParamValue] = asyncio.Queue(maxsize=4)
            self._param_waiters.setdefault(name, []).append(queue)
            last: ParamValue | None = None
            try:
                for attempt in range(p.retries + 1):
                    if self.released:
                        raise CommandWithheldError(self.vehicle_id, what)
                    self.transmit(encode)
                    try:
                        async with asyncio.timeout(self._clock.wall_s(p.timeout_s)):
                            while True:
                                last = await queue.get()
                                if wanted(last):
                                    return last, True
                    except TimeoutError:
                        log.debug("vehicle %d: %s: try %d", self.vehicle_id, what, attempt + 1)
            finally:
                waiters = self._param_waiters[name]
                waiters.remove(queue)
                if not waiters:
                    del self._param_waiters[name]
        if last is not None:
            return last, False
        raise CommandTimeoutError(
            self.vehicle_id, what, self._clock.now_s() - started_s, tries=p.retries + 1
        )
