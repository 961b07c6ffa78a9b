"""Point-mass multirotor kinematics, vectorised over vehicles (pure: no clocks, no I/O).

Positions are north/east/down metres in one shared frame whose origin is the fleet home
on flat ground (down = 0 is the ground). Each row of every array is one vehicle.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int8]

# Setpoint kinds, one per vehicle.
MOTORS_OFF = 0  # disarmed or crashed: on the ground it stays, in the air it falls
IDLE = 1  # armed on the ground, spinning but not lifting
POSITION = 2  # track setpoint.pos_ned
VELOCITY = 3  # track setpoint.vel_ned

GRAVITY_M_S2 = 9.80665


@dataclass(frozen=True)
class DynamicsParams:
    """Limits and gains shared by all vehicles (ArduCopter/PX4 defaults, rounded)."""

    max_accel_m_s2: float = 3.0
    max_accel_z_m_s2: float = 2.0
    position_gain_per_s: float = 1.0
    wind_gust_m_s: float = 0.0  # standard deviation of the gust about the steady wind
    wind_gust_time_constant_s: float = 5.0
    crash_speed_m_s: float = 3.0  # hitting the ground faster than this breaks the vehicle


@dataclass(frozen=True)
class DynamicsState:
    pos_ned: FloatArray  # (N, 3)
    vel_ned: FloatArray  # (N, 3)
    gust_ned: FloatArray  # (N, 3) wind disturbance the position controller must reject
    broken: npt.NDArray[np.bool_]  # (N,) hit the ground too hard


@dataclass(frozen=True)
class Setpoint:
    kind: IntArray  # (N,) MOTORS_OFF | IDLE | POSITION | VELOCITY
    pos_ned: FloatArray  # (N, 3)
    vel_ned: FloatArray  # (N, 3)
    max_speed_h_m_s: FloatArray  # (N,)
    max_climb_m_s: FloatArray  # (N,)
    max_descent_m_s: FloatArray  # (N,)


def initial(pos_ned: FloatArray) -> DynamicsState:
    """Vehicles at rest at `pos_ned` (N, 3)."""
    n = pos_ned.shape[0]
    return DynamicsState(
        pos_ned=np.array(pos_ned, dtype=np.float64),
        vel_ned=np.zeros((n, 3)),
        gust_ned=np.zeros((n, 3)),
        broken=np.zeros(n, dtype=np.bool_),
    )


def _limit_norm(vec: FloatArray, limit: FloatArray) -> FloatArray:
    """Scale each row of `vec` (N, k) down to at most `limit` (N,) in length."""
    norm = np.sqrt(np.einsum("ij,ij->i", vec, vec))
    scale = np.minimum(1.0, limit / np.maximum(norm, 1e-9))
    limited: FloatArray = vec * scale[:, None]
    return limited


def _desired_velocity(
    state: DynamicsState, setpoint: Setpoint, params: DynamicsParams
) -> FloatArray:
    """Velocity each vehicle's controller asks for: a braking-curve position controller
    (speed limited so it can still stop at the setpoint) or the velocity setpoint."""
    err = setpoint.pos_ned - state.pos_ned
    # Brake at half the available deceleration so discrete steps do not overshoot.
    brake_h = 0.5 * params.max_accel_m_s2
    brake_z = 0.5 * params.max_accel_z_m_s2
    dist_h = np.sqrt(err[:, 0] ** 2 + err[:, 1] ** 2)
    speed_h = np.minimum(
        np.minimum(setpoint.max_speed_h_m_s, params.position_gain_per_s * dist_h),
        np.sqrt(2.0 * brake_h * dist_h),
    )
    pos_vel = np.empty_like(err)
    pos_vel[:, :2] = err[:, :2] * (speed_h / np.maximum(dist_h, 1e-9))[:, None]
    dist_z = np.abs(err[:, 2])
    speed_z = np.minimum(params.position_gain_per_s * dist_z, np.sqrt(2.0 * brake_z * dist_z))
    pos_vel[:, 2] = np.sign(err[:, 2]) * speed_z
    vel = np.where((setpoint.kind == POSITION)[:, None], pos_vel, setpoint.vel_ned)
    vel[:, :2] = _limit_norm(vel[:, :2], setpoint.max_speed_h_m_s)
    vel[:, 2] = np.clip(vel[:, 2], -setpoint.max_climb_m_s, setpoint.max_descent_m_s)
    return vel


def step(
    state: DynamicsState,
    setpoint: Setpoint,
    dt_s: float,
    params: DynamicsParams,
    rng: np.random.Generator,
) -> DynamicsState:
    """Advance every vehicle by `dt_s` towards its setpoint."""
    flying = (setpoint.kind == POSITION) | (setpoint.kind == VELOCITY)
    flying &= ~state.broken
    v_des = _desired_velocity(state, setpoint, params)
    dv = v_des - state.vel_ned
    dv[:, :2] = _limit_norm(dv[:, :2], np.full(dv.shape[0], params.max_accel_m_s2 * dt_s))
    dv[:, 2] = np.clip(dv[:, 2], -params.max_accel_z_m_s2 * dt_s, params.max_accel_z_m_s2 * dt_s)
    powered_vel = state.vel_ned + dv
    # Unpowered: fall, and let air drag bleed off horizontal speed.
    falling_vel = state.vel_ned * np.array([1.0 - 0.5 * dt_s, 1.0 - 0.5 * dt_s, 1.0])
    falling_vel[:, 2] += GRAVITY_M_S2 * dt_s
    vel = np.where(flying[:, None], powered_vel, falling_vel)

    gust = state.gust_ned
    if params.wind_gust_m_s > 0.0:
        tau = params.wind_gust_time_constant_s
        noise = rng.standard_normal(gust.shape)
        gust = gust - gust * (dt_s / tau) + params.wind_gust_m_s * np.sqrt(2 * dt_s / tau) * noise
        gust[:, 2] *= 0.2  # gusts are mostly horizontal

    airborne = state.pos_ned[:, 2] < 0.0
    drift = np.where((flying & airborne)[:, None], gust, 0.0)
    pos = state.pos_ned + (vel + drift) * dt_s

    # Ground contact: nothing goes below down = 0, and nothing moves along it.
    on_ground = pos[:, 2] >= 0.0
    impact_speed = np.where(on_ground, vel[:, 2], 0.0)
    broken = state.broken | (impact_speed > params.crash_speed_m_s)
    pos[:, 2] = np.minimum(pos[:, 2], 0.0)
    grounded = on_ground & ((vel[:, 2] >= 0.0) | ~flying)
    vel = np.where(grounded[:, None], 0.0, vel)
    return replace(state, pos_ned=pos, vel_ned=vel, gust_ned=gust, broken=broken)
