"""The contract every registered planner keeps, checked over random missions (hypothesis)."""

from __future__ import annotations

import importlib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import bee_gcs.optimiser
from bee_gcs import coverage as cov
from bee_gcs.errors import ParamsError
from bee_gcs.mission import Algorithm, Grid, Hotspot, Mission, Safety, Vehicles
from bee_gcs.optimiser import ALGORITHMS, make_planner

EPS = 1e-9


@st.composite
def missions(draw: st.DrawFn) -> Mission:
    size_x = draw(st.integers(1, 60))
    size_y = draw(st.integers(1, 60))
    n_hot = draw(st.integers(1, 12))
    coords = st.tuples(st.floats(0, size_x - 1), st.floats(0, size_y - 1))
    spots = draw(st.lists(coords, min_size=n_hot, max_size=n_hot, unique=True))
    weights = draw(st.lists(st.floats(0.1, 5.0), min_size=n_hot, max_size=n_hot))
    start = draw(coords)
    return Mission(
        name="prop",
        path="<hypothesis>",
        grid=Grid(size_x, size_y, cell_m=draw(st.floats(1.0, 20.0))),
        start=start,
        hotspots=tuple(Hotspot(x, y, w) for (x, y), w in zip(spots, weights, strict=True)),
        vehicles=Vehicles(count=draw(st.integers(1, 8))),
        cover_radius=draw(st.floats(0.5, 5.0)),
        max_step=draw(st.floats(0.3, 8.0)),
        safety=Safety(min_separation_m=draw(st.floats(0.0, 15.0))),
    )


@pytest.mark.parametrize("algorithm", ALGORITHMS)
@settings(
    max_examples=100,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
@given(mission=missions(), seed=st.integers(0, 2**32 - 1), data=st.data())
def test_every_setpoint_is_within_max_step_and_the_grid(
    algorithm: str, mission: Mission, seed: int, data: st.DataObject
) -> None:
    rng = np.random.default_rng(seed)
    planner = make_planner(algorithm, mission, np.random.default_rng(seed))
    n = mission.vehicles.count
    hi = np.array([mission.grid.size_x - 1, mission.grid.size_y - 1], dtype=np.float64)
    positions = np.tile(np.asarray(mission.start, dtype=np.float64), (n, 1))
    state = cov.for_mission(mission)
    active = np.ones(n, dtype=bool)
    for step in range(1, data.draw(st.integers(1, 25), label="steps") + 1):
        event = rng.random()
        if event < 0.15:
            active = rng.random(n) < 0.7  # vehicles leave the plan and come back
        elif event < 0.25:
            positions = rng.uniform(0.0, hi, (n, 2))  # telemetry, not the plan, decides
        elif event < 0.3:
            x, y = rng.uniform(0.0, hi)
            state = cov.with_hotspot(state, float(x), float(y), 1.0)
        elif event < 0.35 and state.n_hotspots > 1:
            state = cov.without_hotspot(state, int(rng.integers(state.n_hotspots)))
        out = planner.step(positions.copy(), state, active.copy())
        assert out.shape == (n, 2)
        assert np.all(np.isfinite(out))
        assert np.all(np.linalg.norm(out - positions, axis=1) <= mission.max_step + EPS)
        assert np.all(out >= -EPS)
        assert np.all(out <= hi + EPS)
        np.testing.assert_array_equal(out[~active], positions[~active])
        state = cov.advance(state, positions, out, t_s=float(step), step=step, active=active)
        positions = np.where(active[:, None], out, positions)


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_setpoints_keep_the_safe_separation_once_spread(algorithm: str) -> None:
    mission = paper_mission()
    sep = mission.safety.min_separation_m / mission.grid.cell_m
    planner = make_planner(algorithm, mission, np.random.default_rng(4))
    positions = np.tile(np.asarray(mission.start, dtype=np.float64), (5, 1))
    state = cov.for_mission(mission)
    active = np.ones(5, dtype=bool)
    for step in range(1, 60):
        out = planner.step(positions, state, active)
        gaps = np.linalg.norm(out[:, None] - out[None, :], axis=2) + np.eye(5) * 1e9
        assert gaps.min() >= sep - EPS, step
        state = cov.advance(state, positions, out, t_s=float(step), step=step)
        positions = out


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_the_same_seed_gives_the_same_flight(algorithm: str) -> None:
    mission = paper_mission()

    def fly(seed: int) -> np.ndarray:
        planner = make_planner(algorithm, mission, np.random.default_rng(seed))
        positions = np.tile(np.asarray(mission.start, dtype=np.float64), (5, 1))
        state = cov.for_mission(mission)
        track = []
        for step in range(1, 80):
            active = np.arange(5) != (step // 20) % 5  # one vehicle out at a time
            out = planner.step(positions, state, active)
            state = cov.advance(state, positions, out, t_s=float(step), step=step, active=active)
            positions = out
            track.append(out)
        return np.array(track)

    np.testing.assert_array_equal(fly(7), fly(7))


def paper_mission() -> Mission:
    rng = np.random.default_rng(2024)
    spots = rng.uniform(0.0, 99.0, (20, 2))
    return Mission(
        name="paper",
        path="<code>",
        grid=Grid(100, 100, cell_m=10.0),
        start=(50.0, 0.0),
        hotspots=tuple(Hotspot(float(x), float(y), 1.0) for x, y in spots),
        vehicles=Vehicles(count=5),
        cover_radius=3.0,
        max_step=5.0,
        algorithm=Algorithm(name="abc-levy", levy_weight=3.0),
    )


def test_the_registry_lists_every_algorithm_with_the_default_first() -> None:
    assert ALGORITHMS == (
        "abc-search",
        "abc-levy-assign",
        "abc-levy",
        "abc",
        "pso",
        "pso-levy",
        "lawnmower",
        "greedy",
    )
    for name in ALGORITHMS:
        planner = make_planner(name, paper_mission(), np.random.default_rng(0))
        assert planner.name == name


def test_every_planner_has_one_module_named_for_it() -> None:
    root = Path(bee_gcs.optimiser.__file__).parent
    named = {}
    for path in sorted(root.glob("*.py")):
        module = importlib.import_module(f"bee_gcs.optimiser.{path.stem}")
        if hasattr(module, "NAME"):
            named[path.stem] = module.NAME
            assert module.make.__module__ == module.__name__
    assert named == {name.replace("-", "_"): name for name in ALGORITHMS}


def test_an_unknown_algorithm_is_a_params_error_naming_the_field() -> None:
    with pytest.raises(ParamsError) as info:
        make_planner("bees", paper_mission(), np.random.default_rng(0))
    assert info.value.field == "algorithm.name"
    assert "(got bees)" in str(info.value)


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_an_unknown_knob_is_a_params_error_naming_it(algorithm: str) -> None:
    with pytest.raises(ParamsError) as info:
        make_planner(algorithm, paper_mission(), np.random.default_rng(0), params={"nope": 1.0})
    assert info.value.field == "algorithm.params.nope"


@pytest.mark.parametrize(
    ("knobs", "field", "got"),
    [
        ({"alpha": 2.0}, "algorithm.params.alpha", "(got 2.0)"),
        ({"levy_beta": 2.5}, "algorithm.params.levy_beta", "(got 2.5)"),
        ({"stagnation_limit": 2.5}, "algorithm.params.stagnation_limit", "(got 2.5)"),
        ({"safe_radius": float("nan")}, "algorithm.params.safe_radius", "(got nan)"),
    ],
)
def test_a_bad_knob_value_is_a_params_error(knobs: dict[str, float], field: str, got: str) -> None:
    with pytest.raises(ParamsError) as info:
        make_planner("abc-levy", paper_mission(), np.random.default_rng(0), params=knobs)
    assert info.value.field == field
    assert got in str(info.value)


def test_a_negative_levy_weight_is_a_params_error() -> None:
    with pytest.raises(ParamsError) as info:
        make_planner("abc-levy", paper_mission(), np.random.default_rng(0), levy_weight=-1.0)
    assert info.value.field == "algorithm.levy_weight"


def test_levy_weight_is_not_a_knob_of_its_own() -> None:
    with pytest.raises(ParamsError) as info:
        make_planner(
            "abc-levy", paper_mission(), np.random.default_rng(0), params={"levy_weight": 2.0}
        )
    assert info.value.field == "algorithm.params.levy_weight"


def test_explicit_knobs_override_the_missions() -> None:
    base = paper_mission()
    mission = replace(
        base, algorithm=Algorithm(name="abc-levy", levy_weight=2.0, params=(("alpha", 0.9),))
    )
    from_mission = make_planner("abc-levy", mission, np.random.default_rng(0))
    overridden = make_planner(
        "abc-levy", mission, np.random.default_rng(0), levy_weight=4.0, params={"alpha": 0.1}
    )
    assert from_mission._p.alpha == 0.9  # type: ignore[attr-defined]
    assert from_mission._p.levy_weight == 2.0  # type: ignore[attr-defined]
    assert overridden._p.alpha == 0.1  # type: ignore[attr-defined]
    assert overridden._p.levy_weight == 4.0  # type: ignore[attr-defined]
    with pytest.raises(ParamsError) as info:
        bad = replace(base, algorithm=Algorithm(name="pso", params=(("omega", 3.0),)))
        make_planner("pso", bad, np.random.default_rng(0))
    assert info.value.field == "algorithm.params.omega"
