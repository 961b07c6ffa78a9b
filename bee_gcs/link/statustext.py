"""Long STATUSTEXT messages, put back together from their MAVLink 2 chunks.

The MAVLink spec (common.xml, STATUSTEXT): `id` 0 means the chunk is the whole
message, to be shown at once; otherwise every chunk of one message carries the
same `id` and its `chunk_seq` from 0, and a chunk whose text holds a null
character (shorter than the 50-byte field) is the last. PX4 sends its longer
messages so. A message whose last chunk never comes is shown with what arrived
once `_STALE_S` has passed or a newer message is complete; at most
`_PENDING_KEPT` messages wait at once.
"""

from __future__ import annotations

from dataclasses import dataclass, field

TEXT_BYTES = 50
_STALE_S = 2.0  # mission seconds
_PENDING_KEPT = 4
_MISSING = "…"  # stands for a chunk that never arrived


@dataclass
class _Pending:
    severity: int
    started_s: float
    chunks: dict[int, str] = field(default_factory=dict)

    def text(self) -> str:
        last = max(self.chunks)
        return "".join(self.chunks.get(k, _MISSING) for k in range(last + 1))


class StatustextChunks:
    """Chunks in, whole (severity, text) messages out."""

    def __init__(self) -> None:
        self._pending: dict[int, _Pending] = {}

    def add(
        self, text: str, *, severity: int, msg_id: int, chunk_seq: int, now_s: float
    ) -> list[tuple[int, str]]:
        """One STATUSTEXT; returns the messages it completes (stale ones first)."""
        done = self._stale(now_s)
        if msg_id == 0:
            return [*done, (severity, text)]
        pending = self._pending.setdefault(msg_id, _Pending(severity, now_s))
        pending.chunks[chunk_seq] = text
        if len(text.encode()) < TEXT_BYTES:  # the null that ends the last chunk
            del self._pending[msg_id]
            done.append((pending.severity, pending.text()))
        elif len(self._pending) > _PENDING_KEPT:
            oldest = min(self._pending, key=lambda k: self._pending[k].started_s)
            stale = self._pending.pop(oldest)
            done.insert(0, (stale.severity, stale.text()))
        return done

    def _stale(self, now_s: float) -> list[tuple[int, str]]:
        old = [k for k, p in self._pending.items() if now_s - p.started_s > _STALE_S]
        return [(p.severity, p.text()) for p in (self._pending.pop(k) for k in old)]
