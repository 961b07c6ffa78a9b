"""The study file: `load_study(path) -> Study`, validated like a mission, every problem at once.

A study names missions (files, or generated families of layouts), algorithms,
parameter values (a grid of every combination, or a list of cases), values set
for every run, and seeds. Loading it builds every run, so that a bad mission, an
unknown parameter path or a bad planner knob stops the sweep before anything runs.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from bee_gcs.errors import MissionError, ParamsError, Problem, StudyError
from bee_gcs.mission import Mission
from bee_gcs.mission_file import load_mission
from bee_gcs.mission_file.document import describe, read_document
from bee_gcs.mission_file.problems import Problems, validated
from bee_gcs.optimiser import ALGORITHMS, make_planner
from bee_gcs.sweep.families import FAMILIES, family_mission
from bee_gcs.sweep.overrides import override
from bee_gcs.sweep.runs import RunSpec, run_key


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True, populate_by_name=True)


class _FileMission(_Strict):
    file: str = Field(min_length=1)


class _FamilyMission(_Strict):
    family: str
    layouts: int = Field(default=10, gt=0)
    first_layout: int = Field(default=1000, ge=0)


class _Study(_Strict):
    name: str = Field(min_length=1)
    description: str = ""
    missions: tuple[Any, ...] = Field(min_length=1)
    algorithms: tuple[str, ...] | None = Field(default=None, min_length=1)
    fixed: dict[str, Any] = Field(default_factory=dict, alias="set")
    grid: dict[str, tuple[Any, ...]] | None = None
    cases: tuple[dict[str, Any], ...] | None = Field(default=None, min_length=1)
    seeds: Any = 1  # checked by _check_seeds, for one clear message instead of a union's three
    keep_visits: bool = False
    run_timeout_s: float = Field(default=600.0, gt=0)


@dataclass(frozen=True)
class Study:
    name: str
    path: str
    description: str
    runs: tuple[RunSpec, ...]  # in the study's order, each key once
    parameters: tuple[str, ...]  # the paths that vary (grid or cases), in the file's order


@dataclass(frozen=True)
class _Source:
    label: str
    family: str | None
    missions: tuple[tuple[Mission, int | None], ...]  # (mission, layout seed)
    at: str  # field path in the study file


def load_study(path: str | Path) -> Study:
    """Read and validate a study file and build its runs; StudyError with every problem."""
    shown = str(path)
    try:
        raw, doc = read_document(Path(path), shown)
    except MissionError as exc:
        raise StudyError(list(exc.problems)) from exc
    model, problems = validated(raw, doc, shown, _Study, "study")
    if model is None:
        raise StudyError(problems.in_order())
    if model.grid is not None and model.cases is not None:
        problems.add("cases", "give a grid or a list of cases, not both")
    foreign: list[Problem] = []
    sources = _sources(model, Path(path).parent, problems, foreign)
    for i, name in enumerate(model.algorithms or ()):
        if name not in ALGORITHMS:
            problems.add(
                f"algorithms[{i}]",
                f"unknown algorithm, expected one of {', '.join(ALGORITHMS)} (got {name!r})",
            )
    cases = _cases(model)
    seeds_ok = _check_seeds(model.seeds, problems)
    if model.seeds == "layout" and any(s.family is None for s in sources):
        problems.add("seeds", "layout seeds need generated missions only (got a mission file)")
        seeds_ok = False
    if not seeds_ok:
        model = model.model_copy(update={"seeds": 1})  # to check the parameters all the same
    algorithms = tuple(a for a in model.algorithms or () if a in ALGORITHMS)
    if model.algorithms and not algorithms:
        sources = []
    model = model.model_copy(update={"algorithms": algorithms or None})
    runs = _runs(model, sources, cases, problems)
    if problems.found or foreign:
        raise StudyError(foreign + problems.in_order())
    varying = tuple(dict.fromkeys(p for case in cases for p, _, _ in case))
    return Study(model.name, shown, model.description, runs, varying)


def _sources(
    model: _Study, base: Path, problems: Problems, foreign: list[Problem]
) -> list[_Source]:
    sources: list[_Source] = []
    for i, item in enumerate(model.missions):
        at = f"missions[{i}]"
        if not isinstance(item, dict):
            problems.add(at, f"a mission is {{file}} or {{family, layouts}} (got {describe(item)})")
            continue
        try:
            if "file" in item:
                entry = _FileMission.model_validate(item)
                try:
                    mission = load_mission(base / entry.file)
                except MissionError as exc:
                    foreign.extend(exc.problems)  # located in the mission file itself
                    continue
                sources.append(_Source(entry.file, None, ((mission, None),), at))
                continue
            fam = _FamilyMission.model_validate(item)
        except ValidationError as exc:
            problems.add_validation(exc, ("missions", i))
            continue
        if fam.family not in FAMILIES:
            problems.add(
                f"{at}.family",
                f"unknown family, expected one of {', '.join(FAMILIES)} (got {fam.family!r})",
            )
            continue
        layouts = range(fam.first_layout, fam.first_layout + fam.layouts)
        missions = tuple((family_mission(fam.family, s), s) for s in layouts)
        sources.append(_Source(fam.family, fam.family, missions, at))
    return sources


# A case: (parameter path, value, where in the study file).
_Case = tuple[tuple[str, Any, str], ...]


def _cases(model: _Study) -> list[_Case]:
    if model.grid:
        axes = [[(p, v, f"grid.{p}") for v in values] for p, values in model.grid.items()]
        return [tuple(combo) for combo in itertools.product(*axes)]
    if model.cases:
        return [
            tuple((p, v, f"cases[{i}].{p}") for p, v in case.items())
            for i, case in enumerate(model.cases)
        ]
    return [()]


def _runs(
    model: _Study, sources: list[_Source], cases: list[_Case], problems: Problems
) -> tuple[RunSpec, ...]:
    fixed = tuple((p, v, f"set.{p}") for p, v in model.fixed.items())
    runs: dict[str, RunSpec] = {}
    reported: set[str] = set()

    def report(at: str, why: str | ValidationError) -> None:
        """A problem with the setting at `at`, once however many missions it fails on."""
        if at in reported:
            return
        reported.add(at)
        if isinstance(why, ValidationError):
            problems.add_validation(why, (at,))  # a bad value: at the value
        else:
            problems.add(at, why, at_key=True)  # an unknown path: at the key

    for source in sources:
        for case in cases:
            settings = fixed + case
            for index, (base, layout) in enumerate(source.missions):
                mission = _applied(base, settings, report)
                if mission is None:
                    break
                parameters = tuple((p, v) for p, v, _ in settings)
                for algorithm in model.algorithms or (mission.algorithm.name,):
                    if index == 0 and not _planner_ok(mission, algorithm, settings, source, report):
                        continue
                    for seed in _seeds(model, mission, layout):
                        key = run_key(mission, algorithm, parameters, seed)
                        runs.setdefault(
                            key,
                            RunSpec(
                                key=key,
                                study=model.name,
                                source=source.label,
                                layout=layout,
                                mission=replace(mission, locations={}),
                                algorithm=algorithm,
                                parameters=parameters,
                                seed=seed,
                                keep_visits=model.keep_visits,
                                timeout_s=model.run_timeout_s,
                            ),
                        )
    return tuple(runs.values())


def _check_seeds(seeds: Any, problems: Problems) -> bool:
    if seeds == "layout":
        return True
    if isinstance(seeds, int) and not isinstance(seeds, bool):
        if seeds < 1:
            problems.add("seeds", f"a count of seeds is at least 1 (got {seeds})")
        return seeds >= 1
    if isinstance(seeds, tuple) and seeds:
        bad = [
            i
            for i, seed in enumerate(seeds)
            if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0
        ]
        for i in bad:
            problems.add(f"seeds[{i}]", f"a seed is a whole number >= 0 (got {describe(seeds[i])})")
        return not bad
    problems.add("seeds", f"give a count, a list of seeds or 'layout' (got {describe(seeds)})")
    return False


def _applied(mission: Mission, settings: _Case, report: Any) -> Mission | None:
    """`mission` with every setting applied; None, with each bad one reported, if any fails."""
    ok = True
    for path, value, at in settings:
        try:
            mission = override(mission, path, value)
        except ParamsError as exc:
            report(at, exc.message)
            ok = False
        except ValidationError as exc:
            report(at, exc)
            ok = False
    return mission if ok else None


def _planner_ok(
    mission: Mission, algorithm: str, settings: _Case, source: _Source, report: Any
) -> bool:
    """Build the planner once per source, case and algorithm: its knobs are checked there."""
    try:
        make_planner(algorithm, mission, np.random.default_rng(0))
    except ParamsError as exc:
        at = next((where for p, _, where in settings if p == exc.field), source.at)
        report(at, f"{algorithm}: {exc.message}")
        return False
    return True


def _seeds(model: _Study, mission: Mission, layout: int | None) -> list[int]:
    if model.seeds == "layout":
        return [layout if layout is not None else mission.seed]
    if isinstance(model.seeds, int):
        return list(range(model.seeds))
    return list(model.seeds)
