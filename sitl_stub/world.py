"""What all vehicles of one stub share: the dynamics state, the setpoint rows, the frame.

The fleet steps `World.state`; each vehicle writes its own row of `World.setpoint`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sitl_stub import dynamics

EARTH_RADIUS_M = 6378137.0
_STATE_FIELDS = tuple(dynamics.DynamicsState.__dataclass_fields__)


@dataclass(frozen=True)
class BootParams:
    """How long the sensors take to come up after power-on (sim seconds)."""

    gps_fix_s: float = 8.0
    position_ok_s: float = 20.0

    @classmethod
    def fast(cls) -> BootParams:
        return cls(gps_fix_s=0.3, position_ok_s=0.6)


class World:
    """State shared by all vehicles: the dynamics state and one setpoint row each.

    The fleet steps `state`; vehicles write their own row of `setpoint`. `pos`, `vel`
    and `broken` hold the latest state as Python values for cheap per-message reads.
    """

    def __init__(self, home: tuple[float, float, float], spawn_ned: np.ndarray) -> None:
        self.home_lat_deg, self.home_lon_deg, self.home_alt_m = home
        n = spawn_ned.shape[0]
        self.state = dynamics.initial(spawn_ned)
        self.setpoint = dynamics.Setpoint(
            kind=np.full(n, dynamics.MOTORS_OFF, dtype=np.int8),
            pos_ned=np.array(spawn_ned, dtype=np.float64),
            vel_ned=np.zeros((n, 3)),
            max_speed_h_m_s=np.full(n, 10.0),
            max_climb_m_s=np.full(n, 2.5),
            max_descent_m_s=np.full(n, 1.5),
        )
        self._m_per_deg_lat = math.radians(1.0) * EARTH_RADIUS_M
        self._m_per_deg_lon = self._m_per_deg_lat * math.cos(math.radians(self.home_lat_deg))
        self.refresh()

    def add(self, spawn_ned: tuple[float, float, float]) -> int:
        """One more vehicle at rest at `spawn_ned`; returns its row."""
        row = np.array([spawn_ned], dtype=np.float64)
        new = dynamics.initial(row)
        s, sp = self.state, self.setpoint
        self.state = dynamics.DynamicsState(
            **{k: np.concatenate([getattr(s, k), getattr(new, k)]) for k in _STATE_FIELDS}
        )
        self.setpoint = dynamics.Setpoint(
            kind=np.append(sp.kind, np.int8(dynamics.MOTORS_OFF)),
            pos_ned=np.concatenate([sp.pos_ned, row]),
            vel_ned=np.concatenate([sp.vel_ned, np.zeros((1, 3))]),
            max_speed_h_m_s=np.append(sp.max_speed_h_m_s, 10.0),
            max_climb_m_s=np.append(sp.max_climb_m_s, 2.5),
            max_descent_m_s=np.append(sp.max_descent_m_s, 1.5),
        )
        self.refresh()
        return len(self.pos) - 1

    def refresh(self) -> None:
        s = self.state
        self.pos: list[list[float]] = s.pos_ned.tolist()
        self.vel: list[list[float]] = s.vel_ned.tolist()
        self.broken: list[bool] = s.broken.tolist()

    def to_wgs84(self, north_m: float, east_m: float) -> tuple[float, float]:
        return (
            self.home_lat_deg + north_m / self._m_per_deg_lat,
            self.home_lon_deg + east_m / self._m_per_deg_lon,
        )

    def to_ned(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        return (
            (lat_deg - self.home_lat_deg) * self._m_per_deg_lat,
            (lon_deg - self.home_lon_deg) * self._m_per_deg_lon,
        )
