"""The payload (a gripper with N sensors), the release commands, and the battery swap.

`--payload N` fits every vehicle with a gripper holding N sensors. A release is
MAV_CMD_DO_GRIPPER (param2 0) or MAV_CMD_DO_SET_SERVO; how it is answered follows
the dialect's real autopilot where that one is known (docs/STUB.md):

- PX4 (payload_deliverer): IN_PROGRESS at once, ACCEPTED when the gripper has
  opened (`RELEASE_S` later, its PD_GRIPPER_TO). The stub counts the sensors: a
  release with none left is DENIED (the real one cannot tell).
- ArduPilot (AP_Gripper): ACCEPTED at once, and it does not count: a release with
  none left is ACCEPTED too and drops nothing (`empty_releases` counts them).

Without `--payload` DO_GRIPPER is FAILED, as both answer with no gripper enabled
(GRIP_ENABLE 0, PD_GRIPPER_EN 0). `--gripper-fail P` makes a release FAILED with
probability P (seeded), the sensor kept. `--release-ack-loss P`: with probability P
a sensor falls but no ACK of its release ever arrives, nor of any retransmission (a
downlink fade over the drop). `--swap-s S`: S seconds disarmed on the ground reload
the battery and the payload (the crew swapped them).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from sitl_stub.config import FleetConfig
from sitl_stub.link import Link

M = mavlink2
ACCEPTED: int = M.MAV_RESULT_ACCEPTED
DENIED: int = M.MAV_RESULT_DENIED
FAILED: int = M.MAV_RESULT_FAILED
GRIPPER_RELEASE = 0  # DO_GRIPPER param2: GRIPPER_ACTION_RELEASE
RELEASE_S = 1.0  # the gripper takes this long to open (PX4's PD_GRIPPER_TO, sim seconds)
# ArduCopter hovers the stub's battery at 14 A (failsafes.drain_battery): an endurance
# of S seconds is a pack of 14 A x S.
HOVER_A = 14.0


@dataclass(frozen=True)
class PayloadParams:
    sensors: int
    fail_p: float = 0.0
    ack_loss_p: float = 0.0


@dataclass
class PendingRelease:
    """A release under way (PX4): its final ACK goes to `source` over `link` at `due_s`."""

    due_s: float
    link: Link
    source: tuple[int, int]
    result: int


@dataclass
class Payload:
    params: PayloadParams
    rng: np.random.Generator
    sensors_left: int = 0
    released: int = 0
    failed: int = 0
    denied: int = 0
    empty_releases: int = 0
    acks_lost: int = 0
    pending: PendingRelease | None = None
    reloads: int = 0
    drops: list[tuple[float, float, float]] = field(default_factory=list)  # (t_s, lat, lon)

    def __post_init__(self) -> None:
        self.sensors_left = self.params.sensors


def release(
    payload: Payload | None,
    *,
    counts: bool,
    now_s: float,
    where: tuple[float, float],
) -> int:
    """The result of one release now: ACCEPTED (a sensor fell), DENIED or FAILED."""
    if payload is None:
        return FAILED
    if payload.params.fail_p > 0.0 and payload.rng.random() < payload.params.fail_p:
        payload.failed += 1
        return FAILED
    if payload.sensors_left <= 0:
        if counts:
            payload.denied += 1
            return DENIED
        payload.empty_releases += 1
        return ACCEPTED
    payload.sensors_left -= 1
    payload.released += 1
    payload.drops.append((now_s, where[0], where[1]))
    return ACCEPTED


def ack_lost(payload: Payload) -> bool:
    """`--release-ack-loss`: this release's ACK never arrives (drawn after it fell)."""
    if payload.params.ack_loss_p <= 0.0 or payload.rng.random() >= payload.params.ack_loss_p:
        return False
    payload.acks_lost += 1
    return True


def due_ack(payload: Payload | None, now_s: float) -> PendingRelease | None:
    """The release whose final ACK is due now, taken off the payload."""
    if payload is None or payload.pending is None or now_s < payload.pending.due_s:
        return None
    pending, payload.pending = payload.pending, None
    return pending


@dataclass
class Swap:
    """`--swap-s`: how long the crew needs; since when the vehicle has been down, disarmed."""

    swap_s: float
    down_since_s: float | None = 0.0

    def due(self, *, armed: bool, in_air: bool, now_s: float) -> bool:
        """True once per stay on the ground, `swap_s` after the disarm."""
        if armed or in_air:
            self.down_since_s = None
            return False
        if self.down_since_s is None:
            self.down_since_s = now_s
        if now_s - self.down_since_s >= self.swap_s:
            self.down_since_s = math.inf  # reloaded: not again until it has flown
            return True
        return False


def capacity_mah(endurance_s: float) -> float:
    """The pack that hovers for `endurance_s` seconds."""
    return HOVER_A * endurance_s / 3.6


def fitted(
    cfg: FleetConfig, count: int, i: int
) -> tuple[Payload | None, float | None, Swap | None]:
    """Vehicle i's payload, pack (mAh) and swap, from the flags; `count` seeds a duplicate."""
    load = None
    if cfg.payload is not None:
        seed = np.random.SeedSequence([cfg.seed, 0x6A, count, i])
        params = PayloadParams(cfg.payload, cfg.gripper_fail_p, cfg.release_ack_loss_p)
        load = Payload(params, np.random.default_rng(seed))
    pack = None if cfg.endurance_s is None else capacity_mah(cfg.endurance_s)
    return load, pack, None if cfg.swap_s is None else Swap(cfg.swap_s)
