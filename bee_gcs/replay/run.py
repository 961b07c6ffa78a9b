"""`bee-gcs replay`: a .tlog into the same coverage, metrics and reports as `fly`.

The log is streamed once (memory grows with the tracks kept, not with the file):
`reading` decodes and splits it by vehicle, `reconstruction` accounts coverage
and tracks exactly as `fly` does, `reporting` writes what was asked, and
`streaming` re-streams it at `--speed X`. docs/REPLAY.md states the
definitions (mission time, which samples count) and where they come from in `fly`.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from bee_gcs import metrics
from bee_gcs.errors import InputError, LogError, MissionMismatchError
from bee_gcs.mission import Mission
from bee_gcs.replay.matching import mismatches
from bee_gcs.replay.reading import WANTED, LogReplay
from bee_gcs.replay.reporting import ReplaySummary, run_metrics, write_report
from bee_gcs.replay.sources import LogSources, kind_of, with_connections
from bee_gcs.replay.streaming import stream, tell_events
from bee_gcs.replay.timeline import Timeline
from bee_gcs.truth import load_truth

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ReplayOptions:
    """What `bee-gcs replay` writes and streams besides the summary."""

    json_path: Path | None = None
    report_dir: Path | None = None
    speed: float | None = None  # re-stream at this multiple of real time
    forward: str | None = None  # with speed: raw frames to this MAVLink URL
    mqtt: str | None = None  # with speed: swarm state through the MQTT bridge
    strict: bool = False  # a log that does not fit the mission is an error, not a warning
    timeline: bool = False  # keep map frames for `replay --map`
    truth: Path | None = None  # true hotspots (GeoJSON): found and placed from the tracks


async def replay(
    paths: Path | Sequence[Path], mission: Mission, options: ReplayOptions
) -> ReplaySummary:
    """Replay the log files `paths` (.tlog, .bin, .ulg, merged by time) against `mission`;
    write what `options` ask; return the summary.

    Raises LogError (an InputError) when a file holds no vehicle's telemetry at all,
    and with `strict` MissionMismatchError when the logs do not fit the mission
    (`matching`; otherwise those are warnings). Nothing is written then.
    """
    files = with_connections((paths,) if isinstance(paths, Path) else tuple(paths))
    tlog_path = files[0]
    _check(options)
    for path in files:
        _check_file(path)
    # A bad truth file is refused (MissionError, every problem at once) before the log is read.
    truth = None if options.truth is None else load_truth(options.truth, mission)
    streaming = options.speed is not None
    reader = LogSources(
        files, wanted=None if options.forward else WANTED, gcs_sysid=mission.link.gcs_sysid
    )
    state = LogReplay(mission, batch_ticks=1 if streaming else 256, truth=truth)
    timeline = Timeline(mission) if options.timeline else None
    if options.speed is not None:
        await stream(reader, state, speed=options.speed, forward=options.forward, mqtt=options.mqtt)
    elif timeline is not None:
        for fr in reader:
            state.feed(fr)
            timeline.sample(state)
    else:
        for fr in reader:
            state.feed(fr)
    state.finish()
    if timeline is not None and state.order:
        timeline.finish(state)
    for path, one in zip(files, reader.readers, strict=True):
        if one.records == 0:
            what = "MAVLink frame" if kind_of(path) == "tlog" else "record"
            raise LogError(
                str(path), f"no valid {what} in {one.bytes_read} bytes (not a .{kind_of(path)}?)"
            )
    if not state.order:
        raise LogError(
            str(tlog_path), f"no autopilot HEARTBEAT among {reader.total('records')} valid frames"
        )
    problems = mismatches(state)
    if problems and options.strict:
        raise MissionMismatchError(problems)
    for problem in problems:
        log.warning("%s does not fit the mission: %s", tlog_path, problem)
    log.info(
        "%s: vehicles %s; mission clock: %s (speedup %g)",
        tlog_path,
        ", ".join(f"{v.sysid} ({v.autopilot.value})" for v in state.by_sysid()),
        state.clock,
        state.speedup,
    )
    if not streaming:  # streaming told them as they came
        tell_events(None, state.swarm.covered_events, 0, "hotspot_covered")
        tell_events(None, state.swarm.found_events, 0, "hotspot_detected")
    for path, one in zip(files, reader.readers, strict=True):
        if one.bad_records:
            log.warning(
                "%s: %d bad records (%d bytes) skipped", path, one.bad_records, one.bad_bytes
            )
        if one.timestamps_backwards:
            log.warning(
                "%s: %d records went back in time (kept at the latest time)",
                path,
                one.timestamps_backwards,
            )
    source = {
        "tlog": str(tlog_path),
        "files": [
            {"path": str(p), "kind": kind_of(p), "records": r.records, "bad_records": r.bad_records}
            for p, r in zip(files, reader.readers, strict=True)
        ],
        "track_sources": {str(v.sysid): reader.track_source(v.sysid) for v in state.by_sysid()},
        "records": reader.total("records"),
        "bad_records": reader.total("bad_records"),
        "bad_bytes": reader.total("bad_bytes"),
        "unknown_messages": reader.total("unknown_messages"),
        "timestamps_backwards": reader.total("timestamps_backwards"),
        "ignored_components": state.ignored_components,
        "clock": state.clock,
        "speedup": state.speedup,
        "mission_mismatches": [str(p) for p in problems],
        "truth": None if options.truth is None else str(options.truth),
    }
    run = run_metrics(state, source)
    doc = metrics.document(mission.name, mission.algorithm.name, [run])
    if options.json_path is not None:
        options.json_path.parent.mkdir(parents=True, exist_ok=True)
        options.json_path.write_text(metrics.dumps(doc), encoding="utf-8")
    if options.report_dir is not None:
        write_report(options.report_dir, state, doc)
    coverage = state.swarm.coverage
    searched = (
        None if coverage.search is None else metrics.search_tally(coverage, state.swarm.found)
    )
    return ReplaySummary(
        tlog=tlog_path,
        vehicles=tuple(v.sysid for v in state.by_sysid()),
        records=reader.total("records"),
        bad_records=reader.total("bad_records"),
        covered=run.covered,
        n_hotspots=run.n_hotspots,
        survey_time_to_cover_all_s=run.survey_time_to_cover_all_s,
        mission_time_to_cover_all_s=run.mission_time_to_cover_all_s,
        duration_s=state.t_s,
        mismatches=len(problems),
        truth=None if truth is None else (run.extra["found"], run.extra["placed"], truth.count),
        search=searched,
        residual_p=None if searched is None else run.extra.get("residual_p"),
        timeline=None if timeline is None else tuple(timeline.frames),
    )


def _check_file(path: Path) -> None:
    if not path.is_file():
        raise LogError(str(path), "no such file" if not path.exists() else "not a file")


def _check(options: ReplayOptions) -> None:
    if options.speed is not None and not (math.isfinite(options.speed) and options.speed > 0):
        raise InputError(f"--speed: must be > 0 (got {options.speed:g})")
    if options.speed is None:
        for flag, value in (("--forward", options.forward), ("--mqtt", options.mqtt)):
            if value is not None:
                raise InputError(f"{flag}: re-streaming needs --speed X (e.g. --speed 1)")
    if options.forward is not None:
        from bee_gcs.link.transport import parse_url

        parse_url(options.forward)  # ConnectionUrlError (an InputError) names the URL
    if options.mqtt is not None:
        from bee_gcs.mqtt import parse_url as parse_mqtt_url

        parse_mqtt_url(options.mqtt, field="--mqtt")
