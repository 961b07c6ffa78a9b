"""The one exception tree of bee-gcs. Imports nothing of the project.

Every error that leaves a public function of bee_gcs is a BeeGcsError; foreign
errors (OSError, yaml, pydantic, pymavlink, aiomqtt, TimeoutError) are
translated where they enter, chained with `from exc`. What each layer raises:

| layer | raises | cli exit |
|---|---|---|
| mission_file (load_mission) | MissionError: every problem at once, FILE:LINE:COL: FIELD | 2 |
| optimiser (make_planner) | ParamsError naming algorithm.params.KNOB | 2 |
| cli flags, output paths | InputError, OutputPathError | 2 |
| link (URLs, transports) | ConnectionUrlError (bad URL), LinkError (cannot open) | 2 / 1 |
| link (commands, parameters) | CommandRejectedError, CommandTimeoutError, ParamRejectedError | 1 |
| link (fence, rally plans) | PlanRejectedError, PlanTimeoutError, PlanMismatchError | 1 |
| link (waits, joining, identity) | LinkTimeoutError, VehicleTypeError, SysidConflictError | 1 |
| link/tlog, replay | LogError: a log with nothing usable in it | 2 |
| replay --strict | MissionMismatchError: the log does not fit the mission | 2 |
| mqtt, map settings | MqttConfigError, MapConfigError: rejected before take-off | 2 |
| commands (parse_command) | CommandRejected naming the field (sent back as an ack) | - |
| flight | MissionFailedError (metrics still written), AbortedError (Ctrl-C) | 1 / 130 |
| sweep (the study file, its missions) | StudyError, a MissionError | 2 |
| sweep (running) | a run failed or timed out: its row records why, the others go on | 1 |

Pure code (optimiser, coverage, mission, geo) raises nothing at run time on a
validated Mission: what could fail there is refused by the layer that reads the
input. A broken invariant of bee-gcs itself is an InternalError (exit 1, "a
bug"), never an `assert`, which `python -O` would drop.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TypeVar

_T = TypeVar("_T")

# The exit codes of the table above (README: exit codes).
EXIT_OK = 0
EXIT_FAILED = 1
EXIT_BAD_INPUT = 2
EXIT_ABORTED = 130


class BeeGcsError(Exception):
    """Base of every error bee-gcs raises on purpose."""


@dataclass(frozen=True)
class Problem:
    """One thing wrong with an input file, located to its line and column."""

    path: str
    line: int
    column: int
    field: str
    message: str

    def __str__(self) -> str:
        where = f"{self.path}:{self.line}:{self.column}" if self.line else self.path
        return (
            f"{where}: {self.field}: {self.message}" if self.field else f"{where}: {self.message}"
        )


class InputError(BeeGcsError):
    """Bad input from the user: a file, a flag or an argument. Exit code 2."""


class OutputPathError(InputError):
    """An output flag names a place that cannot be written (checked before any work)."""

    def __init__(self, flag: str, path: object, message: str) -> None:
        self.flag = flag
        self.path = str(path)
        self.message = message
        super().__init__(f"{flag} {self.path}: {message}")


class MissionError(InputError):
    """A mission file with one or more problems, all reported at once."""

    def __init__(self, problems: list[Problem]) -> None:
        self.problems = tuple(problems)
        super().__init__("\n".join(str(p) for p in self.problems))


class StudyError(MissionError):
    """A sweep's study file with problems (its missions' own included), all reported at once."""


class RunTimeoutError(BeeGcsError):
    """A simulated run still flying at its deadline (a sweep's `run_timeout_s`)."""

    def __init__(self, steps: int) -> None:
        self.steps = steps
        super().__init__(f"timed out after {steps} planning steps")


class MissionMismatchError(MissionError):
    """`replay --strict`: the log does not fit the mission (each problem at a mission field)."""


class ParamsError(InputError):
    """An algorithm knob that does not exist or has a bad value."""

    def __init__(self, field: str, message: str) -> None:
        self.field = field
        self.message = message
        super().__init__(f"{field}: {message}")


class LogError(InputError):
    """A telemetry log with nothing usable in it."""

    def __init__(self, path: str, message: str) -> None:
        self.path = path
        super().__init__(f"{path}: {message}")


class LinkError(BeeGcsError):
    """A MAVLink connection problem."""


class ConnectionUrlError(InputError, LinkError):
    """A connection URL that is not udpin:/udpout:/tcp:/serial:."""

    def __init__(self, url: str, message: str) -> None:
        self.url = url
        super().__init__(f"{url}: {message}")


class CommandError(LinkError):
    """A command a vehicle did not carry out."""

    def __init__(self, vehicle_id: int, command: str, message: str) -> None:
        self.vehicle_id = vehicle_id
        self.command = command
        super().__init__(f"vehicle {vehicle_id}: {command}: {message}")


class CommandRejectedError(CommandError):
    """A COMMAND_ACK with a result other than ACCEPTED."""

    def __init__(self, vehicle_id: int, command: str, result: str) -> None:
        self.result = result
        super().__init__(vehicle_id, command, f"rejected ({result})")


class ReleaseFailedError(CommandRejectedError):
    """A release refused (DENIED or FAILED) on every try: the vehicle keeps the sensor."""

    def __init__(self, vehicle_id: int, command: str, results: tuple[str, ...]) -> None:
        self.results = results
        super().__init__(vehicle_id, command, " then ".join(results))


class CommandTimeoutError(CommandError):
    """No COMMAND_ACK (or no confirming HEARTBEAT) within the retries."""

    def __init__(
        self, vehicle_id: int, command: str, timeout_s: float, *, tries: int | None = None
    ) -> None:
        self.timeout_s = timeout_s
        self.tries = tries
        sent = "" if tries is None else f" (sent {tries} times)"
        super().__init__(vehicle_id, command, f"no answer within {timeout_s:.3g} s{sent}")


class ParamRejectedError(CommandError):
    """A PARAM_SET the vehicle answered with another value (it kept its own, or clamped ours)."""

    def __init__(self, vehicle_id: int, name: str, wanted: float, held: float) -> None:
        self.name = name
        self.wanted = wanted
        self.held = held
        super().__init__(vehicle_id, f"set {name}", f"refused: still {held:g} (wanted {wanted:g})")


class PlanError(LinkError):
    """A geofence or rally plan that did not get onto a vehicle as sent."""

    def __init__(self, vehicle_id: int, plan: str, message: str) -> None:
        self.vehicle_id = vehicle_id
        self.plan = plan
        super().__init__(f"vehicle {vehicle_id}: {plan}: {message}")


class PlanRejectedError(PlanError):
    """A MISSION_ACK with a result other than ACCEPTED (e.g. NO_SPACE, UNSUPPORTED_FRAME)."""

    def __init__(self, vehicle_id: int, plan: str, result: str) -> None:
        self.result = result
        super().__init__(vehicle_id, plan, f"rejected ({result})")


class PlanTimeoutError(PlanError):
    """The vehicle stopped answering a plan transfer (each step sent `tries` times)."""

    def __init__(self, vehicle_id: int, plan: str, step: str, tries: int) -> None:
        self.step = step
        self.tries = tries
        super().__init__(vehicle_id, plan, f"no answer to {step} (sent {tries} times)")


class PlanMismatchError(PlanError):
    """A plan read back from the vehicle that differs from the one uploaded."""

    def __init__(self, vehicle_id: int, plan: str, difference: str) -> None:
        self.difference = difference
        super().__init__(vehicle_id, plan, f"read back differs: {difference}")


class CommandWithheldError(CommandError):
    """A command not sent: the vehicle is out of our hands (released), or became so."""

    def __init__(self, vehicle_id: int, command: str) -> None:
        super().__init__(vehicle_id, command, "not sent: the vehicle is not ours")


class LinkTimeoutError(LinkError, TimeoutError):
    """A vehicle's state did not become what was awaited in time (also a TimeoutError)."""

    def __init__(self, vehicle_id: int, timeout_s: float) -> None:
        self.vehicle_id = vehicle_id
        self.timeout_s = timeout_s
        super().__init__(f"vehicle {vehicle_id}: not as awaited within {timeout_s:.3g} s")


class VehicleTypeError(LinkError):
    """An autopilot of a type the mission does not fly (its modes are not a multirotor's)."""

    def __init__(self, sysid: int, source: str, type_name: str, allowed: tuple[str, ...]) -> None:
        self.sysid = sysid
        self.source = source
        self.type_name = type_name
        super().__init__(
            f"sysid {sysid} on {source} is a {type_name}, which this mission does not fly: "
            f"refused (vehicles.allowed_types is {', '.join(allowed)})"
        )


class SysidConflictError(LinkError):
    """Two sources claim one sysid on one connection (two vehicles flashed alike)."""

    def __init__(self, sysid: int, connection: str, first: str, second: str) -> None:
        self.sysid = sysid
        self.connection = connection
        self.first = first
        self.second = second
        super().__init__(
            f"sysid {sysid} on {connection} is claimed by two sources: {first} and {second}"
            " (give every vehicle its own sysid)"
        )


class CommandRejected(InputError):
    """An operator command (MQTT, the web map) refused before the flight sees it.

    Not CommandRejectedError, which is a vehicle's COMMAND_ACK. `id` and `command`
    are None when the message had no usable one; str() is `FIELD: MESSAGE`.
    """

    def __init__(
        self, command_id: str | int | None, command: str | None, field: str, message: str
    ) -> None:
        self.id = command_id
        self.command = command
        self.field = field
        self.message = message
        super().__init__(f"{field}: {message}")


class MissionFailedError(BeeGcsError):
    """A flight that could not complete: exit code 1, metrics still written."""

    def __init__(self, phase: str, reason: str) -> None:
        self.phase = phase
        self.reason = reason
        super().__init__(f"{phase}: {reason}")


class AbortedError(BeeGcsError):
    """The operator aborted the flight: exit code 130."""


class MqttConfigError(InputError):
    """A bad MQTT setting (URL, CA file): rejected before take-off."""

    def __init__(self, field: str, message: str) -> None:
        self.field = field
        self.message = message
        super().__init__(f"{field}: {message}")


class MapConfigError(InputError):
    """A bad `--map` or `map:` setting (address, token, tiles): rejected before take-off."""

    def __init__(self, field: str, message: str) -> None:
        self.field = field
        self.message = message
        super().__init__(f"{field}: {message}")


class InternalError(BeeGcsError):
    """A broken invariant of bee-gcs itself: a bug to report, never bad input."""


def present(value: _T | None, what: str) -> _T:
    """`value`, known not to be None here; InternalError naming `what` if it is."""
    if value is None:
        raise InternalError(f"bug: {what} is missing")
    return value
