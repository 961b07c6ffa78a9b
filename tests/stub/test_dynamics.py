"""The pure kinematics: limits respected, setpoints reached without overshoot, ground."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from sitl_stub import dynamics

DT = 0.02


def _setpoint(
    n: int, kind: int, pos: np.ndarray, vel: np.ndarray | None = None
) -> dynamics.Setpoint:
    return dynamics.Setpoint(
        kind=np.full(n, kind, dtype=np.int8),
        pos_ned=pos,
        vel_ned=np.zeros((n, 3)) if vel is None else vel,
        max_speed_h_m_s=np.full(n, 10.0),
        max_climb_m_s=np.full(n, 2.5),
        max_descent_m_s=np.full(n, 1.5),
    )


def _fly(state: dynamics.DynamicsState, sp: dynamics.Setpoint, seconds: float, **kw: float):
    params = dynamics.DynamicsParams(**kw)
    rng = np.random.default_rng(0)
    track = []
    for _ in range(int(seconds / DT)):
        state = dynamics.step(state, sp, DT, params, rng)
        track.append(state.pos_ned.copy())
    return state, np.array(track)


coord = st.floats(-200.0, 200.0)


@settings(max_examples=10, deadline=None)
@given(n=coord, e=coord, alt=st.floats(1.0, 60.0))
def test_position_setpoint_is_reached_overshooting_by_under_a_metre(
    n: float, e: float, alt: float
) -> None:
    start = np.array([[0.0, 0.0, -10.0]])
    target = np.array([[n, e, -alt]])
    state, track = _fly(dynamics.initial(start), _setpoint(1, dynamics.POSITION, target), 60.0)
    assert np.allclose(state.pos_ned, target, atol=0.1)
    direction = (target - start)[0]
    dist = np.linalg.norm(direction)
    if dist > 1e-6:
        along = (track - start) @ (direction / dist)
        assert along.max() <= dist + 1.0


def test_speed_and_climb_limits_hold_for_every_vehicle() -> None:
    n = 4
    start = np.zeros((n, 3))
    target = np.array([[500.0, 0, -100], [0, 500.0, -100], [-500.0, 0, -50], [0, 0, -80]])
    state = dynamics.initial(start)
    sp = _setpoint(n, dynamics.POSITION, target)
    params = dynamics.DynamicsParams()
    rng = np.random.default_rng(0)
    for _ in range(2000):
        state = dynamics.step(state, sp, DT, params, rng)
        speed_h = np.hypot(state.vel_ned[:, 0], state.vel_ned[:, 1])
        assert (speed_h <= 10.0 + 1e-9).all()
        assert (state.vel_ned[:, 2] >= -2.5 - 1e-9).all()


def test_velocity_setpoint_is_followed() -> None:
    vel = np.array([[3.0, -4.0, 0.0]])
    state, _ = _fly(
        dynamics.initial(np.array([[0.0, 0.0, -10.0]])),
        _setpoint(1, dynamics.VELOCITY, np.zeros((1, 3)), vel),
        10.0,
    )
    assert np.allclose(state.vel_ned, vel, atol=1e-6)


def test_nothing_goes_below_the_ground_and_idle_stays_put() -> None:
    state, track = _fly(
        dynamics.initial(np.zeros((2, 3))),
        _setpoint(2, dynamics.IDLE, np.array([[0.0, 0, 5], [0, 0, 5]])),
        5.0,
    )
    assert (track[:, :, 2] <= 0.0).all()
    assert np.allclose(state.pos_ned, 0.0)


def test_motors_off_in_the_air_falls_and_breaks() -> None:
    state, _ = _fly(
        dynamics.initial(np.array([[0.0, 0.0, -30.0]])),
        _setpoint(1, dynamics.MOTORS_OFF, np.zeros((1, 3))),
        5.0,
    )
    assert state.pos_ned[0, 2] == 0.0 and state.broken[0]


def test_gusts_push_but_the_controller_holds_position_within_metres() -> None:
    target = np.array([[0.0, 0.0, -20.0]])
    _, track = _fly(
        dynamics.initial(target), _setpoint(1, dynamics.POSITION, target), 60.0, wind_gust_m_s=2.0
    )
    err = np.linalg.norm(track - target, axis=2)
    assert err.max() > 0.05  # the wind did something
    assert err.max() < 2.0


def test_step_is_pure_and_seeded() -> None:
    start = np.array([[0.0, 0.0, -20.0]])
    sp = _setpoint(1, dynamics.POSITION, np.array([[10.0, 0.0, -20.0]]))
    s0 = dynamics.initial(start)
    params = dynamics.DynamicsParams(wind_gust_m_s=1.0)
    a = dynamics.step(s0, sp, DT, params, np.random.default_rng(5))
    b = dynamics.step(s0, sp, DT, params, np.random.default_rng(5))
    assert np.array_equal(a.pos_ned, b.pos_ned) and np.array_equal(s0.pos_ned, start)
