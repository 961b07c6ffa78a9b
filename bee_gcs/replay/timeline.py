"""A replay as map frames, for `replay --map` (a timeline to scrub) and the report's final map."""

from __future__ import annotations

import asyncio
from collections.abc import Callable, Sequence
from typing import Any

from bee_gcs.map.frames import Json, frame, mission_doc
from bee_gcs.map.server import open_map_server
from bee_gcs.map.settings import MapSettings
from bee_gcs.mission import Mission
from bee_gcs.replay.reading import LogReplay

# A long flight still gives a timeline a browser loads quickly: at most this many frames.
_MAX_FRAMES = 3000
_HEAT_EVERY = 10  # frames; the heat layer is the heavy part, and changes slowly


class Timeline:
    """Frames sampled from a replay as it is fed, one per `period_s` of mission time."""

    def __init__(self, mission: Mission, *, period_s: float = 1.0) -> None:
        self.mission = mission
        self.period_s = period_s
        self.frames: list[Json] = []
        self._next_t_s = 0.0

    def sample(self, state: LogReplay) -> None:
        """Take a frame if the log has reached the next sampling time."""
        if state.t_s < self._next_t_s or not state.order:
            return
        self.frames.append(self._frame(state, heat=len(self.frames) % _HEAT_EVERY == 0))
        self._next_t_s = state.t_s + self.period_s
        if len(self.frames) >= _MAX_FRAMES:
            # Keep every other frame and sample half as often from here on.
            self.frames = self.frames[::2]
            self.period_s *= 2

    def finish(self, state: LogReplay) -> Json:
        """The final frame (with the heat layer), appended; also the report's static map."""
        last = self._frame(state, heat=True)
        self.frames.append(last)
        return last

    def _frame(self, state: LogReplay, *, heat: bool) -> Json:
        state.swarm.flush()
        swarm = state.swarm
        return frame(
            self.mission, state.snapshot(), coverage=swarm.coverage, found=swarm.found, heat=heat
        )


class ReplayMapSource:
    """What `replay --map` serves: the mission and the whole timeline, no live frames."""

    def __init__(self, mission: Mission, frames: list[Json]) -> None:
        self._mission = mission
        self._frames = frames

    def mission(self) -> Json:
        return mission_doc(self._mission)

    def frame(self) -> Json | None:
        return None

    def timeline(self) -> list[dict[str, Any]] | None:
        return self._frames


def final_frame(state: LogReplay) -> Json:
    """The last state of a replay as one map frame."""
    return Timeline(state.mission).finish(state)


async def serve_timeline(
    settings: MapSettings,
    mission: Mission,
    frames: Sequence[Json],
    *,
    ready: Callable[[list[str]], None],
) -> None:
    """Serve the replay's map until cancelled (Ctrl-C); `ready` gets the page's URLs."""
    async with open_map_server(settings, ReplayMapSource(mission, list(frames))) as server:
        ready(server.urls())
        await asyncio.Event().wait()
