"""Refuse a mission whose sizes this machine cannot hold, before anything is allocated.

A run holds arrays proportional to the grid's cells, to vehicles x hotspots
(coverage checks every flown segment against every open hotspot) and to the
vehicles (links, tracks, planner state). The bytes per unit below are measured
peaks of `bee-gcs simulate --heatmap` and `fly`, rounded up; a mission that
would need more than half of the machine's memory is refused with the field
that costs the most, instead of dying in numpy with a MemoryError.
"""

from __future__ import annotations

import os
from pathlib import Path

BYTES_PER_CELL = 96  # visit counts, their per-step copy, the heat map's image buffers
BYTES_PER_VEHICLE_HOTSPOT = 64  # coverage's segment-to-hotspot temporaries
BYTES_PER_VEHICLE = 64 * 1024  # a link with its buffers and tasks, a track, planner state
BYTES_PER_HOTSPOT = 1024  # tables, k-d trees, placements
SHARE_OF_MEMORY = 0.5  # the rest is the OS, the plots' libraries and other programs

# The container's memory limit: cgroup v2, then v1 ("max" or a huge number: none).
_CGROUP_LIMITS = (
    Path("/sys/fs/cgroup/memory.max"),
    Path("/sys/fs/cgroup/memory/memory.limit_in_bytes"),
)


def machine_memory_bytes() -> int:
    """Physical memory, or the container's limit where that is lower."""
    total = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    for path in _CGROUP_LIMITS:
        try:
            limit = path.read_text(encoding="ascii").strip()
        except OSError:
            continue
        if limit.isdigit():
            total = min(total, int(limit))
    return total


def format_bytes(n: float) -> str:
    """1536 -> '1.5 KiB': binary units, three significant figures."""
    units = ("B", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB")
    i = 0
    while n >= 1024 and i < len(units) - 1:
        n /= 1024
        i += 1
    return f"{n:.3g} {units[i]}"


def too_big(
    size_x: int, size_y: int, n_vehicles: int, n_hotspots: int, *, hotspots_field: str
) -> tuple[str, str] | None:
    """(field, message) when the run would not fit in this machine's memory, else None."""
    terms = [
        (size_x * size_y * BYTES_PER_CELL, "grid.size", f"{size_x} x {size_y} cells"),
        (
            n_vehicles * n_hotspots * BYTES_PER_VEHICLE_HOTSPOT,
            hotspots_field,
            f"{n_hotspots} hotspots for {n_vehicles} vehicles",
        ),
        (n_vehicles * BYTES_PER_VEHICLE, "vehicles.count", f"{n_vehicles} vehicles"),
        (n_hotspots * BYTES_PER_HOTSPOT, hotspots_field, f"{n_hotspots} hotspots"),
    ]
    need = sum(t[0] for t in terms)
    memory = machine_memory_bytes()
    if need <= memory * SHARE_OF_MEMORY:
        return None
    _, field_path, what = max(terms, key=lambda t: t[0])
    return field_path, (
        f"{what} would need about {format_bytes(need)} of memory, "
        f"more than half of this machine's {format_bytes(memory)}"
    )
