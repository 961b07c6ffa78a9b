"""The composition root of `bee-gcs fly`: links, planner, failsafes, log and display.

One TaskGroup runs the router (ports, HEARTBEAT, setpoint stream), the tlog
flusher, the display and the phases: connect, preflight, takeoff, survey,
return, done. Every phase has a timeout from the mission and fails with a
message naming the vehicles at fault. Whatever happens, the vehicles that are
in the air are told to come home before the GCS lets go of them, and the
metrics are written with the reason the flight ended.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
import signal
import sys
from collections.abc import Iterator

import numpy as np

from bee_gcs.display import Display
from bee_gcs.errors import (
    AbortedError,
    ConnectionUrlError,
    InputError,
    MissionFailedError,
    ParamsError,
)
from bee_gcs.flight import (
    actions,
    audit,
    detections,
    homeward,
    identity,
    journal,
    journaling,
    outputs,
    phases,
    resume,
    views,
)
from bee_gcs.flight.context import Flight, FlyOptions
from bee_gcs.flight.failsafes import Authority
from bee_gcs.flight.operator import MapInbox, serve
from bee_gcs.flight.outputs import FlightOutcome
from bee_gcs.flight.separation import planning_mission
from bee_gcs.flight.sitl import SITL_URL, open_sitl
from bee_gcs.flight.survey import survey
from bee_gcs.flight.watch import watch
from bee_gcs.link import codec as mav
from bee_gcs.link.router import Router, RouterParams
from bee_gcs.link.signing import signing_key_from
from bee_gcs.link.tlog import TlogWriter, survey_end_frame
from bee_gcs.link.transport import open_transports, parse_url
from bee_gcs.link.vehicle import CommandParams
from bee_gcs.map.server import open_map_server
from bee_gcs.mission import MAX_VEHICLES_PER_CONNECTION, Mission, too_many_vehicles
from bee_gcs.model import MissionClock
from bee_gcs.mqtt import MqttBridge
from bee_gcs.optimiser import Planner, make_planner
from bee_gcs.search_state import is_uncertain

log = logging.getLogger(__name__)

_TLOG_FLUSH_S = 0.5  # wall seconds: a crash loses at most this much of the log


async def fly(mission: Mission, options: FlyOptions) -> FlightOutcome:
    """Fly `mission`; write flight.tlog, metrics.json, heatmap.png and placements.geojson.

    Raises MissionFailedError (a phase failed or timed out) or AbortedError
    (SIGINT/SIGTERM) after the outputs are written.
    """
    if options.speedup <= 0:
        raise InputError(f"--speedup must be > 0 (got {options.speedup})")
    # Bad input is rejected before anything connects; building the planner can also
    # take a while, which must not happen with vehicles in the air.
    planner = make_planner(
        mission.algorithm.name, planning_mission(mission), np.random.default_rng(mission.seed)
    )
    for url in options.connect:
        _check_url(url, source="--connect")
    for url in options.forward:
        _check_url(url, source="--forward")
    if not options.connect and not options.sitl:
        for url in mission.vehicles.connect:
            _check_url(url, source="vehicles.connect")
    _check_vehicles_fit(
        mission, 1 if options.sitl else len(options.connect or mission.vehicles.connect)
    )
    signing_key = _signing_key(mission)
    bridge = MqttBridge.from_mission(mission)  # a bad mqtt.url fails here, before anything
    searching = options.truth is not None or is_uncertain(mission)
    detections.refuse_before_connecting(searching, options, mqtt=bridge is not None)
    options.out_dir.mkdir(parents=True, exist_ok=True)
    resumed = options.resume
    clock = MissionClock(speedup=options.speedup) if resumed is None else resumed.clock()
    refused: InputError | None = None
    with (
        TlogWriter(options.out_dir / "flight.tlog") as tlog,
        journal.JournalWriter(
            options.out_dir / journal.JOURNAL_FILE,
            next_seq=1 if resumed is None else resumed.next_seq,
        ) as events,
    ):
        if resumed is None:
            zero_unix_s = outputs.write_clock_marker(tlog, clock, gcs_sysid=mission.link.gcs_sysid)
        else:  # the tlog goes on: replay keeps the first session's clock marker
            zero_unix_s = resumed.zero_unix_s
            outputs.write_session_marker(tlog, resumed.session, gcs_sysid=mission.link.gcs_sysid)
        router = Router(_router_params(mission, signing_key), clock=clock, tlog=tlog)
        f = Flight(mission, options, router=router, clock=clock, bridge=bridge)
        f.tlog = tlog
        if resumed is not None:
            f.coverage = journal.rebuild(f.coverage, resumed.journal.events)
            log.info(
                "resuming %s: %d/%d hotspots covered before",
                options.out_dir,
                f.coverage.n_covered,
                f.coverage.n_hotspots,
            )
        journaling.begin(
            events, f, zero_unix_s=zero_unix_s, session=1 if resumed is None else resumed.session
        )
        try:
            try:
                await _run(f, planner, tlog, events)
            except BaseExceptionGroup as group:
                raise _leaf(group) from None
        except asyncio.CancelledError:
            if not f.hard_abort:
                raise
            current = asyncio.current_task()
            if current is not None:
                current.uncancel()
            f.finish("aborted", "aborted by the operator (second signal: RTL sent)")
        except MissionFailedError as exc:
            f.finish("failed", exc.reason, phase=exc.phase)
        except AbortedError as exc:
            f.finish("aborted", str(exc))
        except InputError as exc:  # found out once connected (no camera to search with)
            f.finish("refused", str(exc))
            refused = exc
        except BaseException as exc:
            f.finish("failed", f"internal error: {exc!r}")
            raise
        finally:
            tlog.flush()
            outcome = outputs.write_outputs(f)
            if resumed is None or f.status != "refused":  # refused: it may be resumed again
                journaling.end(events, f)
    if not f.router.vehicles and resumed is None:
        # Nothing but our own clock marker: no log worth keeping.
        (options.out_dir / "flight.tlog").unlink(missing_ok=True)
        (options.out_dir / journal.JOURNAL_FILE).unlink(missing_ok=True)
        log.error("no vehicle was heard: no flight.tlog kept; see %s", options.out_dir)
    if refused is not None:
        raise refused
    if outcome.status == "failed":
        raise MissionFailedError(outcome.phase, outcome.reason)
    if outcome.status == "aborted":
        raise AbortedError(outcome.reason)
    return outcome


def _leaf(group: BaseExceptionGroup[BaseException]) -> BaseException:
    """The exception that ended the flight, out of the task groups' wrapping."""
    leaves: list[BaseException] = []

    def walk(exc: BaseException) -> None:
        if isinstance(exc, BaseExceptionGroup):
            for inner in exc.exceptions:
                walk(inner)
        else:
            leaves.append(exc)

    walk(group)
    for wanted in (AbortedError, MissionFailedError, InputError):
        for exc in leaves:
            if isinstance(exc, wanted):
                return exc
    return leaves[0] if leaves else group


def _check_url(url: str, *, source: str) -> None:
    """A connection URL that cannot work here is bad input (exit 2), before anything."""
    try:
        endpoint = parse_url(url)
    except ConnectionUrlError as exc:
        raise InputError(f"{source} {exc}") from exc
    if endpoint.scheme == "serial" and not os.path.exists(endpoint.device):
        raise InputError(f"{source} {url}: no such serial device {endpoint.device}")


def _signing_key(mission: Mission) -> bytes | None:
    """The 32-byte key from the environment variable the mission names (link/signing.py)."""
    name = mission.link.signing_key_env
    if name is None:
        return None
    value = os.environ.get(name)
    if not value:
        raise InputError(f"link.signing_key_env: environment variable {name} is not set")
    return signing_key_from(value, source=f"link.signing_key_env: {name}")


def _check_vehicles_fit(mission: Mission, connections: int) -> None:
    """At most 254 vehicles a connection (sysids 1..255 but ours): refused before anything."""
    count = mission.vehicles.count
    if count > MAX_VEHICLES_PER_CONNECTION * connections:
        raise ParamsError("vehicles.count", too_many_vehicles(count, connections))


def _router_params(mission: Mission, signing_key: bytes | None) -> RouterParams:
    allowed = mission.vehicles.allowed_types
    return RouterParams(
        gcs_sysid=mission.link.gcs_sysid,
        allowed_types=frozenset(mav.mav_type(name) for name in allowed),
        allowed_names=allowed,
        sysids=mission.vehicles.sysids,
        max_vehicles=mission.vehicles.count,
        heartbeat_hz=mission.rates.heartbeat_hz,
        setpoint_hz=mission.rates.setpoint_hz,
        signing_key=signing_key,
        command=CommandParams(
            timeout_s=mission.timeouts.command_s, retries=mission.timeouts.command_retries
        ),
    )


async def _run(
    f: Flight, planner: Planner, tlog: TlogWriter, events: journal.JournalWriter
) -> None:
    """The flight's one TaskGroup: the background tasks and the supervised phases."""
    urls = (SITL_URL,) if f.options.sitl else f.options.connect or f.mission.vehicles.connect
    display = Display(quiet=f.options.quiet, interactive=sys.stderr.isatty())
    async with (
        open_transports(urls) as transports,
        open_transports(f.options.forward) as forwards,
        contextlib.AsyncExitStack() as stack,
    ):
        for transport in transports:
            f.router.add_transport(transport)
        for forward in forwards:
            f.router.add_forward(forward)
        map_server, map_inbox = None, None
        if f.options.map is not None:
            map_inbox = MapInbox(f)
            map_server = await stack.enter_async_context(
                open_map_server(f.options.map, views.FlightMapSource(f), commands=map_inbox.submit)
            )
        if f.options.sitl:
            await stack.enter_async_context(open_sitl(f))
        with _signal_handlers(f):
            try:
                async with asyncio.TaskGroup() as tg:
                    background = [
                        tg.create_task(f.router.run(), name="link.router"),
                        tg.create_task(identity.watch(f), name="link.identity"),
                        tg.create_task(outputs.flush_every(tlog, _TLOG_FLUSH_S), name="tlog.flush"),
                        tg.create_task(display.run(lambda: views.rows(f)), name="display"),
                        tg.create_task(outputs.time_flights(f), name="flight.times"),
                        tg.create_task(watch(f), name="flight.watch"),
                        tg.create_task(homeward.measure(f), name="flight.return_separation"),
                        tg.create_task(journaling.follow(f, events), name="flight.journal"),
                    ]
                    if map_server is not None and map_inbox is not None:
                        background += [
                            tg.create_task(map_server.run(), name="map"),
                            tg.create_task(map_inbox.serve(), name="map.commands"),
                        ]
                    if f.bridge is not None:
                        background += [
                            tg.create_task(f.bridge.run(), name="mqtt"),
                            tg.create_task(views.publish(f, f.bridge), name="mqtt.state"),
                            tg.create_task(serve(f, f.bridge), name="mqtt.commands"),
                        ]
                    try:
                        await _supervise(f, planner)
                    finally:
                        for task in background:
                            task.cancel()
            finally:
                actions.last_resort(f)


async def _supervise(f: Flight, planner: Planner) -> None:
    """Run the phases; on the operator's abort, stop them and bring everyone down."""
    async with asyncio.TaskGroup() as tg:
        running = tg.create_task(_phases(f, planner), name="flight.phases")
        aborted = tg.create_task(f.abort.wait(), name="flight.abort")
        await asyncio.wait({running, aborted}, return_when=asyncio.FIRST_COMPLETED)
        if running.done():
            aborted.cancel()
            return
        running.cancel()
    # The phases task is cancelled (its own errors are dropped: the operator decided).
    f.phase = "abort"
    mode = "land" if f.mission.safety.on_abort == "land" else "rtl"
    how = ""
    if f.operator_stop is not None:  # over MQTT: in the mode the operator asked for
        mode, said = f.operator_stop
        how = f" over MQTT ({said})"
    log.warning("abort%s: every vehicle in the air goes home (%s)", how, mode)
    await actions.come_home(f, mode=mode)
    await phases.wait_down(f, timeout_s=f.mission.timeouts.return_s, phase="abort")
    raise AbortedError(f"aborted by the operator{how}; every vehicle is down")


async def _phases(f: Flight, planner: Planner) -> None:
    t, limits = f.mission.timeouts, f.mission.limits
    await phases.timed(f, "connect", t.connect_s, phases.connect)
    if f.options.resume is None:
        await phases.timed(f, "preflight", t.preflight_s, phases.preflight)
    else:
        resume.adopt(f)
    await detections.check_sources(f)
    try:
        if f.options.resume is None:
            await phases.timed(f, "takeoff", t.takeoff_s, phases.takeoff)
        else:
            await phases.timed(f, "resume", t.takeoff_s, resume.take_back)
        f.airborne_t_s = f.clock.now_s()
        f.phase = "survey"
        log.info(
            "phase survey (until covered, %g s or %d steps)",
            limits.max_flight_time_s,
            limits.max_steps,
        )
        end = await survey(f, planner)
        f.status, f.reason = end.status, end.reason
        log.info("survey over: %s", f.reason)
        if f.stop_reason and f.tlog is not None:
            # In the log too: a replay then says why the search ended, as fly decided it.
            gcs = f.mission.link.gcs_sysid
            f.tlog.write(survey_end_frame(gcs_sysid=gcs, stop_reason=f.stop_reason))
        f.phase = "return"
        await homeward.bring_home(f)
    finally:
        # Whatever ended the survey (or the take-off), the vehicles come home (after a
        # survey, in their bands: homeward.py; anyone left, RTL); on the operator's
        # abort the supervisor does that, in the mode the mission asks for.
        if not f.abort.is_set():
            f.phase = "return"
            await actions.come_home(f, mode="rtl")
    await phases.wait_down(f, timeout_s=t.return_s, phase="return")
    if f.mission.safety.restore_params:
        f.phase = "restore"
        await audit.restore(f)
    f.phase = "done"


@contextlib.contextmanager
def _signal_handlers(f: Flight) -> Iterator[None]:
    """First SIGINT/SIGTERM: everyone home, then exit; the second: RTL again and exit now."""
    loop = asyncio.get_running_loop()
    main = asyncio.current_task()
    installed = []
    count = 0

    def on_signal(signum: int) -> None:
        nonlocal count
        count += 1
        if count == 1:
            log.warning(
                "%s: every vehicle comes home; again to exit at once", signal.Signals(signum).name
            )
            f.abort.set()
            return
        log.error("second signal: RTL again and exit now")
        for m in f.members:
            if m.role.authority is not Authority.THEIRS:  # never to someone else's vehicle
                actions.send_home_unconfirmed(m, repeats=1)
        f.hard_abort = True
        if main is not None:
            main.cancel()

    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            loop.add_signal_handler(sig, on_signal, sig)
            installed.append(sig)
        except (NotImplementedError, RuntimeError):  # not the main thread / not Unix
            log.debug("cannot handle %s here", sig)
    try:
        yield
    finally:
        for sig in installed:
            loop.remove_signal_handler(sig)
