"""`bee-gcs replay`: `run` (the command), `reading` (frames to vehicle facts and ticks),
`reconstruction` (coverage and tracks as `fly` accounts them), `reporting` (summary,
metrics, report folder) and `streaming` (re-streaming at `--speed X`). docs/REPLAY.md.
"""

from bee_gcs.replay.reporting import ReplaySummary
from bee_gcs.replay.run import ReplayOptions, replay

__all__ = ["ReplayOptions", "ReplaySummary", "replay"]
