"""Raster tiles from an .mbtiles file (SQLite), so a field team carries its imagery offline."""

from __future__ import annotations

import sqlite3
import threading
from pathlib import Path

from bee_gcs.errors import MapConfigError

_CONTENT_TYPES = {
    "png": "image/png",
    "jpg": "image/jpeg",
    "jpeg": "image/jpeg",
    "webp": "image/webp",
}
_MAX_ZOOM = 30  # a tile then spans 4 cm at the equator; the route takes no larger zoom


class MbTiles:
    """Read-only access to one MBTiles 1.3 file; `tile(z, x, y)` takes XYZ (slippy) numbers."""

    def __init__(self, path: Path) -> None:
        self.path = path
        try:
            self._db = sqlite3.connect(f"file:{path}?mode=ro", uri=True, check_same_thread=False)
            meta = dict(self._db.execute("SELECT name, value FROM metadata").fetchall())
            self._db.execute("SELECT 1 FROM tiles LIMIT 1").fetchall()
        except sqlite3.Error as exc:
            raise MapConfigError("map.mbtiles", f"{path}: not an MBTiles file ({exc})") from exc
        fmt = str(meta.get("format", "png")).lower()
        if fmt not in _CONTENT_TYPES:
            raise MapConfigError(
                "map.mbtiles", f"{path}: only raster tiles (png, jpg, webp) are served (got {fmt})"
            )
        self.content_type = _CONTENT_TYPES[fmt]
        # The file's own zoom range (its metadata, else its tiles): no other zoom is looked up.
        low, high = self._db.execute(
            "SELECT MIN(zoom_level), MAX(zoom_level) FROM tiles"
        ).fetchone()
        try:
            self.min_zoom = max(0, int(meta.get("minzoom", low or 0)))
            self.max_zoom = min(_MAX_ZOOM, int(meta.get("maxzoom", high or 0)))
        except ValueError as exc:
            raise MapConfigError(
                "map.mbtiles", f"{path}: zoom metadata is not a number ({exc})"
            ) from exc
        self.attribution = str(meta.get("attribution", ""))
        self._lock = threading.Lock()

    def covers(self, z: int, x: int, y: int) -> bool:
        """Within the file's zoom range and the 2^z x 2^z tiles of that zoom."""
        return self.min_zoom <= z <= self.max_zoom and 0 <= x < 1 << z and 0 <= y < 1 << z

    def tile(self, z: int, x: int, y: int) -> bytes | None:
        """The tile's bytes, or None where the file has none (or could not: outside its range)."""
        if not self.covers(z, x, y):
            return None
        tms_row = (1 << z) - 1 - y
        with self._lock:
            row = self._db.execute(
                "SELECT tile_data FROM tiles WHERE zoom_level=? AND tile_column=? AND tile_row=?",
                (z, x, tms_row),
            ).fetchone()
        return None if row is None else bytes(row[0])

    def close(self) -> None:
        self._db.close()
