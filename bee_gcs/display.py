"""What the operator sees during `fly`: a live rich table on a terminal, log lines otherwise.

The display only reads a snapshot callback; it never touches links or the
plan, and its own failures are logged, never passed on to the flight.
"""

from __future__ import annotations

import asyncio
import functools
import logging
from collections.abc import Callable
from dataclasses import dataclass

from rich.console import Console, Group
from rich.live import Live
from rich.progress_bar import ProgressBar
from rich.table import Table

log = logging.getLogger(__name__)

_LIVE_PERIOD_S = 0.5  # wall seconds between redraws
_LOG_PERIOD_S = 5.0  # wall seconds between plain status lines


@dataclass(frozen=True)
class VehicleRow:
    sysid: int
    role: str
    mode: str
    armed: bool
    rel_alt_m: float | None
    battery_pct: float | None
    link_pct: float
    age_s: float
    to_setpoint_m: float | None


@dataclass(frozen=True)
class Header:
    """The swarm's line above the rows: phase, mission clock, what is covered."""

    phase: str
    t_s: float  # the mission clock: seconds since the mission started
    covered_fraction: float
    measured: str  # what the fraction is of: "hotspots covered", "true hotspots placed", ...
    counted: str  # `covered 5/20 hotspots`, or a search's tally (metrics.SearchTally)


Snapshot = Callable[[], tuple[Header, list[VehicleRow]]]


@functools.cache
def stderr_console() -> Console:
    """The process's one rich console on stderr.

    The log handler, the live table and progress bars must all draw through the
    same console: only then does rich print log lines above a live display
    instead of over it (two consoles on one terminal tear each other's lines).
    """
    return Console(stderr=True)


def _num(value: float | None, fmt: str) -> str:
    return "-" if value is None else format(value, fmt)


def table(header: Header, rows: list[VehicleRow]) -> Group:
    """The live view: one row per vehicle, the mission clock, what is covered and a bar."""
    t = Table(
        title=f"phase: {header.phase}   mission clock {header.t_s:.0f} s   {header.counted}",
        expand=False,
    )
    for name in (
        "sysid",
        "role",
        "mode",
        "armed",
        "alt m",
        "battery %",
        "link %",
        "age s",
        "to setpoint m",
    ):
        t.add_column(name, justify="right")
    for r in rows:
        t.add_row(
            str(r.sysid),
            r.role,
            r.mode,
            "yes" if r.armed else "no",
            _num(r.rel_alt_m, ".1f"),
            _num(r.battery_pct, ".0f"),
            f"{r.link_pct:.0f}",
            "-" if r.age_s == float("inf") else f"{r.age_s:.1f}",
            _num(r.to_setpoint_m, ".0f"),
        )
    bar = Table.grid(padding=(0, 1))
    bar.add_row(
        header.measured,
        ProgressBar(total=1.0, completed=header.covered_fraction, width=40),
        f"{100 * header.covered_fraction:.0f}%",
    )
    return Group(t, bar)


def status_line(header: Header, rows: list[VehicleRow]) -> str:
    """One plain line for logs."""
    vehicles = " ".join(
        f"[{r.sysid} {r.mode} {'A' if r.armed else 'D'} {_num(r.rel_alt_m, '.0f')}m "
        f"{_num(r.battery_pct, '.0f')}%]"
        for r in rows
    )
    return f"{header.phase} t={header.t_s:.0f}s {header.counted} {vehicles}"


class Display:
    """Live table on an interactive terminal, periodic log lines otherwise, nothing if quiet."""

    def __init__(self, *, quiet: bool, interactive: bool) -> None:
        self._quiet = quiet
        self._interactive = interactive

    async def run(self, snapshot: Snapshot) -> None:
        if self._quiet:
            return
        try:
            if self._interactive:
                await self._live(snapshot)
            else:
                await self._lines(snapshot)
        except (ValueError, OSError, LookupError) as exc:
            # Observability must not take the flight down.
            log.error("display stopped: %s", exc)

    async def _live(self, snapshot: Snapshot) -> None:
        with Live(table(*snapshot()), console=stderr_console(), auto_refresh=False) as live:
            try:
                while True:
                    await asyncio.sleep(_LIVE_PERIOD_S)
                    live.update(table(*snapshot()), refresh=True)
            finally:
                # The table left on the screen is the state at the end, not half a second before.
                live.update(table(*snapshot()), refresh=True)

    async def _lines(self, snapshot: Snapshot) -> None:
        while True:
            await asyncio.sleep(_LOG_PERIOD_S)
            log.info("%s", status_line(*snapshot()))
