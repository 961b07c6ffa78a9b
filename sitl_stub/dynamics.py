"""Point-mass multirotor kinematics, vectorised over vehicles (pure: no clocks, no I/O).

Positions are north/east/down metres in one shared frame whose origin is the fleet home
on flat ground (down = 0 is the ground). Each row of every array is one vehicle.
"""

from __future__ import annotations

from dataclasses import dataclass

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
    wind_rejection_time_constant_s: float = 1.0  # how fast the velocity loop learns the wind
    crash_speed_m_s: float = 3.0  # hitting the ground faster than this breaks the vehicle


@dataclass(frozen=True)
class DynamicsState:
    pos_ned: FloatArray  # (N, 3)
    vel_ned: FloatArray  # (N, 3)
    gust_ned: FloatArray  # (N, 3) wind disturbance
    gust_est_ned: FloatArray  # (N, 3) the part of it the velocity loop has learnt to cancel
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
        gust_est_ned=np.zeros((n, 3)),
        broken=np.zeros(n, dtype=np.bool_),
    )


def _scale_to(vec_h: FloatArray, norm: FloatArray, limit: FloatArray | float) -> FloatArray:
    """Rows of `vec_h` (N, 2), whose lengths are `norm`, scaled down to at most `limit`."""
    scale: FloatArray = np.minimum(1.0, limit / np.maximum(norm, 1e-9))
    return vec_h * scale[:, None]


def _norm_h(vec_h: FloatArray) -> FloatArray:
    norm: FloatArray = np.hypot(vec_h[:, 0], vec_h[:, 1])
    return norm


def step(
    state: DynamicsState,
    setpoint: Setpoint,
    dt_s: float,
    params: DynamicsParams,
    rng: np.random.Generator,
) -> DynamicsState:
    """Advance every vehicle by `dt_s` towards its setpoint."""
    kind = setpoint.kind
    flying = (kind >= POSITION) & ~state.broken
    pos_mode = (kind == POSITION)[:, None]
    gain = params.position_gain_per_s
    # Position controller: head for the setpoint no faster than lets us stop there,
    # braking at half the available deceleration so discrete steps do not overshoot.
    err = setpoint.pos_ned - state.pos_ned
    err_h, err_z = err[:, :2], err[:, 2]
    dist_h = _norm_h(err_h)
    speed_h = np.minimum(
        np.minimum(setpoint.max_speed_h_m_s, gain * dist_h),
        np.sqrt(params.max_accel_m_s2 * dist_h),
    )
    dist_z = np.abs(err_z)
    speed_z = np.minimum(gain * dist_z, np.sqrt(params.max_accel_z_m_s2 * dist_z))
    want_h = np.where(
        pos_mode, err_h * (speed_h / np.maximum(dist_h, 1e-9))[:, None], setpoint.vel_ned[:, :2]
    )
    want_h = _scale_to(want_h, _norm_h(want_h), setpoint.max_speed_h_m_s)
    want_z = np.where(pos_mode[:, 0], np.copysign(speed_z, err_z), setpoint.vel_ned[:, 2])
    want_z = np.minimum(np.maximum(want_z, -setpoint.max_climb_m_s), setpoint.max_descent_m_s)

    vel0 = state.vel_ned
    dv_h = want_h - vel0[:, :2]
    dv_h = _scale_to(dv_h, _norm_h(dv_h), params.max_accel_m_s2 * dt_s)
    dz_max = params.max_accel_z_m_s2 * dt_s
    dv_z = np.minimum(np.maximum(want_z - vel0[:, 2], -dz_max), dz_max)
    # Unpowered: fall, and let air drag bleed off horizontal speed.
    drag = 1.0 - 0.5 * dt_s
    vel = np.empty_like(vel0)
    vel[:, :2] = np.where(flying[:, None], vel0[:, :2] + dv_h, vel0[:, :2] * drag)
    vel[:, 2] = vel0[:, 2] + np.where(flying, dv_z, GRAVITY_M_S2 * dt_s)

    gust, gust_est = state.gust_ned, state.gust_est_ned
    if params.wind_gust_m_s > 0.0:
        tau = params.wind_gust_time_constant_s
        noise = rng.standard_normal(gust.shape)
        gust = gust - gust * (dt_s / tau) + params.wind_gust_m_s * np.sqrt(2 * dt_s / tau) * noise
        gust[:, 2] *= 0.2  # gusts are mostly horizontal
        # The autopilot's velocity loop integrates the wind away; what it has not yet
        # learnt pushes the vehicle off its track.
        gust_est = gust_est + (gust - gust_est) * (dt_s / params.wind_rejection_time_constant_s)

    pos = state.pos_ned + vel * dt_s
    if params.wind_gust_m_s > 0.0:
        airborne = state.pos_ned[:, 2] < 0.0
        pos += np.where((flying & airborne)[:, None], gust - gust_est, 0.0) * dt_s

    # Ground contact: nothing goes below down = 0, and nothing moves along it.
    on_ground = pos[:, 2] >= 0.0
    broken = state.broken | (on_ground & (vel[:, 2] > params.crash_speed_m_s))
    pos[:, 2] = np.minimum(pos[:, 2], 0.0)
    grounded = on_ground & ((vel[:, 2] >= 0.0) | ~flying)
    vel[grounded] = 0.0
    return DynamicsState(
        pos_ned=pos, vel_ned=vel, gust_ned=gust, gust_est_ned=gust_est, broken=broken
    )
