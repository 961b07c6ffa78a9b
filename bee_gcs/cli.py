"""The `bee-gcs` command: subcommands, logging, exit codes; each command prints its own table."""

from __future__ import annotations

import argparse
import asyncio
import logging
import sys
from collections.abc import Callable, Sequence
from contextlib import suppress
from dataclasses import replace
from datetime import UTC, datetime
from pathlib import Path
from typing import NoReturn

from bee_gcs import __version__
from bee_gcs.display import stderr_console
from bee_gcs.errors import (
    EXIT_ABORTED,
    EXIT_BAD_INPUT,
    EXIT_FAILED,
    EXIT_OK,
    AbortedError,
    BeeGcsError,
    InputError,
    MapConfigError,
    MissionError,
    MissionFailedError,
    ParamsError,
)
from bee_gcs.map.settings import MapSettings, check_bindable, make_settings, page_urls
from bee_gcs.mission import Mission
from bee_gcs.mission_file import load_mission
from bee_gcs.optimiser import ALGORITHMS
from bee_gcs.output_paths import check_output_dir, check_output_file
from bee_gcs.truth import load_truth

log = logging.getLogger("bee_gcs")


def _number(convert: Callable[[str], float], *, low: float, strict: bool) -> Callable[[str], float]:
    """An argparse type: `convert`, then a lower bound, with a one-line reason when it fails."""
    kind = "a whole number" if convert is int else "a number"
    bound = f"greater than {low:g}" if strict else f"at least {low:g}"

    def parse(text: str) -> float:
        try:
            value = convert(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not {kind} (got {text!r})") from None
        if not (value > low if strict else value >= low):
            raise argparse.ArgumentTypeError(f"must be {bound} (got {value:g})")
        return value

    return parse


_positive_int = _number(int, low=1, strict=False)
_non_negative_int = _number(int, low=0, strict=False)
_positive_float = _number(float, low=0, strict=True)


class _Parser(argparse.ArgumentParser):
    """Flag errors as one line and a pointer to --help, not the whole usage block."""

    commands: dict[str, _Parser]  # the top parser's subcommands

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: {message}\ntry '{self.prog} --help'\n")


def _parser() -> _Parser:
    parser = _Parser(
        prog="bee-gcs",
        description="Ground-control station for UAV swarms placing sensors at ecological hotspots.",
    )
    parser.add_argument("--version", action="version", version=f"bee-gcs {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="debug log output")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    sim = sub.add_parser(
        "simulate",
        help="run the optimiser headless with ideal kinematics",
        description="Run a planner on a mission with ideal kinematics and report coverage metrics.",
    )
    sim.add_argument("mission", type=Path, metavar="MISSION.yaml")
    sim.add_argument("--algorithm", choices=ALGORITHMS, help="planner (default: the mission's)")
    sim.add_argument("--seed", type=_non_negative_int, help="first seed (default: the mission's)")
    sim.add_argument("--runs", type=_positive_int, default=1, help="seeds seed..seed+K-1")
    sim.add_argument("--levy-weight", type=_positive_float, help="the paper's LevyWeight")
    sim.add_argument("--max-steps", type=_positive_int, help="step cap (default: the mission's)")
    sim.add_argument("--json", type=Path, metavar="OUT.json", help="write the metrics JSON")
    sim.add_argument("--heatmap", type=Path, metavar="OUT.png", help="write the coverage heat map")
    sim.add_argument(
        "--truth",
        type=Path,
        metavar="TRUTH.geojson",
        help="where the hotspots really are (default: drawn from the estimates per seed)",
    )

    fly = sub.add_parser(
        "fly",
        help="fly the mission over MAVLink",
        description="Fly the swarm over MAVLink, from connection to everyone landed.",
    )
    fly.add_argument(
        "mission",
        type=Path,
        nargs="?",
        metavar="MISSION.yaml",
        help="the mission (with --resume: the journal's, which it must match)",
    )
    fly.add_argument("--algorithm", choices=ALGORITHMS, help="planner (default: the mission's)")
    fly.add_argument(
        "--resume",
        type=Path,
        metavar="FLIGHT_DIR",
        help="finish the flight in FLIGHT_DIR whose fly died, from its journal.jsonl",
    )
    fly.add_argument(
        "--take-back",
        action="store_true",
        help="with --resume: take back the vehicles flying home on their own failsafe",
    )
    fly.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="URL",
        help="udpin:/udpout:/tcp:/serial: URL, repeatable (default: the mission's)",
    )
    fly.add_argument(
        "--forward",
        action="append",
        default=[],
        metavar="URL",
        help="another ground station (QGroundControl): every vehicle's frames to it, its to "
        "them, as MAVProxy's --out; repeatable",
    )
    fly.add_argument("--sitl", action="store_true", help="start the SITL stub and fly it")
    fly.add_argument(
        "--autopilot",
        choices=("ardupilot", "px4"),
        default="ardupilot",
        help="with --sitl: the stub's dialect",
    )
    fly.add_argument(
        "--speedup", type=_positive_float, default=1.0, help="with --sitl: sim time factor"
    )
    fly.add_argument("--out", type=Path, metavar="DIR", help="output folder")
    fly.add_argument("--quiet", action="store_true", help="no live display")
    fly.add_argument("--mqtt", metavar="URL", help="mqtt://[user:pass@]host:port/prefix")
    _add_map_arguments(fly, what="the operator's live map (and commands)")
    fly.add_argument(
        "--truth",
        type=Path,
        metavar="TRUTH.geojson",
        help="the true hotspots: vehicles without a camera get the ground's detector model; "
        "with --sitl the stub's cameras see them",
    )

    rep = sub.add_parser(
        "replay",
        help="replay .tlog, .bin and .ulg logs into the same metrics and reports",
        description="Replay a telemetry log into coverage metrics, plots and live streams.",
    )
    rep.add_argument(
        "tlog",
        type=Path,
        nargs="+",
        metavar="FILE",
        help="a flight's logs: the GCS's .tlog, the vehicles' DataFlash .bin and PX4 .ulg",
    )
    rep.add_argument("--mission", type=Path, required=True, metavar="MISSION.yaml")
    rep.add_argument("--json", type=Path, metavar="OUT.json")
    rep.add_argument("--report", type=Path, metavar="DIR")
    rep.add_argument("--speed", type=_positive_float, help="re-stream in scaled real time")
    rep.add_argument("--forward", metavar="URL", help="with --speed: e.g. udpout:127.0.0.1:14550")
    rep.add_argument("--mqtt", metavar="URL", help="with --speed: publish through MQTT")
    rep.add_argument(
        "--strict",
        action="store_true",
        help="a log that does not fit the mission (vehicles, grid, origin) is an error (exit 2)",
    )
    _add_map_arguments(rep, what="the replay on a map with a timeline, until Ctrl-C")
    rep.add_argument(
        "--truth",
        type=Path,
        metavar="FILE",
        help="true hotspots (GeoJSON Points): recompute found and placed from the tracks",
    )

    truth = sub.add_parser(
        "truth",
        help="draw where the hotspots really are, for --truth",
        description="Draw a truth from the mission's estimates (as simulate does for the seed) "
        "and write it as GeoJSON for fly/simulate/replay --truth.",
    )
    truth.add_argument("mission", type=Path, metavar="MISSION.yaml")
    truth.add_argument("--seed", type=_non_negative_int, help="seed (default: the mission's)")
    truth.add_argument("--out", type=Path, required=True, metavar="FILE.geojson")

    from bee_gcs.sweep.command import add_parser as add_sweep

    add_sweep(sub)
    parser.commands = sub.choices
    return parser


def _add_map_arguments(parser: argparse.ArgumentParser, *, what: str) -> None:
    parser.add_argument(
        "--map",
        metavar="[HOST:]PORT",
        help=f"serve {what} (docs/MAP.md); beyond 127.0.0.1 it needs a token",
    )
    parser.add_argument(
        "--map-viewers", action="store_true", help="with --map: pages without the token may watch"
    )
    parser.add_argument("--map-tiles", metavar="URL", help="with --map: a {z}/{x}/{y} tile URL")
    parser.add_argument(
        "--map-mbtiles", type=Path, metavar="FILE", help="with --map: base map from an .mbtiles"
    )


def _map_settings(args: argparse.Namespace, mission: Mission) -> MapSettings | None:
    """The map's settings from the flags, else the mission's `map:`; checked before any work."""
    if args.map is None:
        for flag in ("map_viewers", "map_tiles", "map_mbtiles"):
            if getattr(args, flag):
                raise InputError(f"--{flag.replace('_', '-')}: needs --map [HOST:]PORT")
    section = mission.map
    if args.map is None and section.bind is not None:
        mbtiles = None
        if section.mbtiles is not None:
            mbtiles = Path(mission.path).parent / section.mbtiles
        try:
            settings = make_settings(
                section.bind,
                viewers=section.viewers,
                rate_hz=section.rate_hz,
                tiles_url=section.tiles_url,
                mbtiles=mbtiles,
                flag="map.bind",
            )
        except MapConfigError as exc:
            raise MissionError([mission.problem(exc.field, exc.message)]) from exc
    elif args.map is not None:
        settings = make_settings(
            args.map,
            viewers=args.map_viewers or section.viewers,
            rate_hz=section.rate_hz,
            tiles_url=args.map_tiles or section.tiles_url,
            mbtiles=args.map_mbtiles,
        )
    else:
        return None
    check_bindable(settings)
    return settings


def _configure_logging(verbosity: int) -> None:
    level = logging.DEBUG if verbosity else logging.INFO
    handler: logging.Handler
    if sys.stderr.isatty():
        from rich.logging import RichHandler

        # The one console the live table and progress bars draw on too: only through it
        # do log lines scroll above them instead of tearing them.
        handler = RichHandler(console=stderr_console(), show_path=False)
        handler.setFormatter(logging.Formatter("%(name)s: %(message)s"))
    else:
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(
            logging.Formatter(
                "%(asctime)s %(levelname)-7s %(name)s: %(message)s", datefmt="%H:%M:%S"
            )
        )
    logging.basicConfig(level=level, handlers=[handler])


def _default_out_dir(mission: Mission) -> Path:
    stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
    return Path("flights") / f"{mission.name}-{stamp}"


def _fly(args: argparse.Namespace) -> int:
    from bee_gcs.flight import FLIGHT_FILES, FlyOptions, fly
    from bee_gcs.flight.resume import mission_of, resumable

    if args.resume is not None:
        if args.out is not None:
            raise InputError("--out: not with --resume (the flight goes on in its own folder)")
        mission = load_mission(args.mission or mission_of(args.resume))
        resumed = resumable(args.resume, mission, take_back=args.take_back)
    else:
        if args.take_back:
            raise InputError("--take-back: needs --resume FLIGHT_DIR")
        if args.mission is None:
            raise InputError("fly: needs MISSION.yaml (or --resume FLIGHT_DIR)")
        if args.out is not None:
            # Two flights in one folder would append to one tlog and overwrite the metrics.
            check_output_dir("--out", args.out, not_holding=FLIGHT_FILES)
        mission = load_mission(args.mission)
        if args.out is None:
            check_output_dir("--out (default)", _default_out_dir(mission).parent)
        resumed = None
    if args.algorithm is not None:
        mission = replace(mission, algorithm=replace(mission.algorithm, name=args.algorithm))
    if args.mqtt is not None:
        mission = replace(mission, mqtt=replace(mission.mqtt, url=args.mqtt))
    map_settings = _map_settings(args, mission)
    if map_settings is not None and map_settings.port != 0:
        for url in page_urls(map_settings):
            print(f"map: {url}", flush=True)
    options = FlyOptions(
        connect=tuple(args.connect),
        forward=tuple(args.forward),
        sitl=args.sitl,
        speedup=args.speedup,
        sitl_autopilot=args.autopilot,
        out_dir=args.resume or args.out or _default_out_dir(mission),
        quiet=args.quiet,
        map=map_settings,
        truth=None if args.truth is None else load_truth(args.truth, mission),
        resume=resumed,
    )
    try:
        outcome = asyncio.run(fly(mission, options))
    except ParamsError as exc:
        raise InputError(str(mission.problem(exc.field, exc.message))) from exc
    if outcome.goal_met:
        print(f"flight complete: {outcome}")
    else:
        print(f"flight incomplete ({outcome.status}): {outcome}")
    print(f"outputs in {options.out_dir}")
    # The mission's goal not met is a failed mission, whatever brought everyone home.
    return EXIT_OK if outcome.goal_met else EXIT_FAILED


def _replay(args: argparse.Namespace) -> int:
    from bee_gcs.replay import ReplayOptions, replay

    if args.json is not None:
        check_output_file("--json", args.json)
    if args.report is not None:
        check_output_dir("--report", args.report)
    mission = load_mission(args.mission)
    map_settings = _map_settings(args, mission)
    options = ReplayOptions(
        json_path=args.json,
        report_dir=args.report,
        speed=args.speed,
        forward=args.forward,
        mqtt=args.mqtt,
        strict=args.strict,
        timeline=map_settings is not None,
        truth=args.truth,
    )
    summary = asyncio.run(replay(args.tlog, mission, options))
    print(summary)
    if map_settings is not None and summary.timeline is not None:
        from bee_gcs.replay.timeline import serve_timeline

        def ready(urls: list[str]) -> None:
            for url in urls:
                print(f"map: {url} (Ctrl-C to stop)", flush=True)

        # Ctrl-C closes the map; the replay itself is complete, so that is a normal end.
        with suppress(KeyboardInterrupt):
            asyncio.run(serve_timeline(map_settings, mission, summary.timeline, ready=ready))
    return EXIT_OK


def _truth(args: argparse.Namespace) -> int:
    from bee_gcs.truth import draw_truth, truth_geojson, truth_rng

    check_output_file("--out", args.out)
    mission = load_mission(args.mission)
    seed = mission.seed if args.seed is None else args.seed
    truth = draw_truth(mission, truth_rng(seed))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(truth_geojson(truth, mission), encoding="utf-8")
    print(
        f"{args.out}: {truth.count} true hotspots of {len(mission.hotspots)} estimates, seed "
        f"{seed} (the truth `simulate --seed {seed}` draws)"
    )
    return EXIT_OK


def _simulate(args: argparse.Namespace) -> int:
    from bee_gcs.simulate_command import run

    return run(args)


def _sweep(args: argparse.Namespace) -> int:
    from bee_gcs.sweep.command import run

    return run(args)


def _parse(argv: Sequence[str] | None) -> argparse.Namespace:
    """The arguments; an unknown flag is the subcommand's error, pointing to its --help."""
    parser = _parser()
    args, unknown = parser.parse_known_args(argv)
    if unknown:
        parser.commands[args.command].error(f"unrecognized arguments: {' '.join(unknown)}")
    return args


def main(argv: Sequence[str] | None = None) -> int:
    args = _parse(argv)
    _configure_logging(args.verbose)
    handlers = {
        "simulate": _simulate,
        "fly": _fly,
        "replay": _replay,
        "sweep": _sweep,
        "truth": _truth,
    }
    try:
        return handlers[args.command](args)
    except MissionError as exc:
        for problem in exc.problems:
            print(problem, file=sys.stderr)
        return EXIT_BAD_INPUT
    except InputError as exc:
        print(f"bee-gcs: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except AbortedError as exc:
        print(f"bee-gcs: aborted: {exc}", file=sys.stderr)
        return EXIT_ABORTED
    except MissionFailedError as exc:
        print(f"bee-gcs: mission failed: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print("bee-gcs: interrupted", file=sys.stderr)
        return EXIT_ABORTED
    except BeeGcsError as exc:
        print(f"bee-gcs: {exc}", file=sys.stderr)
        return EXIT_FAILED


if __name__ == "__main__":
    sys.exit(main())
