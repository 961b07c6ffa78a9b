"""Grid cells <-> metres <-> WGS84 about the mission origin.

Cell (0, 0) is the origin; +x is east and +y north, `cell_m` metres a cell. The
conversion goes through pymap3d's local East-North-Up tangent plane at the
origin (WGS84 ellipsoid). Cells lie on that plane at ground level.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Protocol

import numpy as np
import pymap3d
from annotated_types import Ge, Le
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]
Latitude = Annotated[float, Ge(-90), Le(90)]
Longitude = Annotated[float, Ge(-180), Le(180)]


@dataclass(frozen=True)
class Origin:
    """WGS84 of cell (0, 0); alt_m is the ground's altitude above mean sea level."""

    lat_deg: Latitude = -3.4653
    lon_deg: Longitude = -62.2159
    alt_m: float = 60.0


class _HasCellSize(Protocol):
    @property
    def cell_m(self) -> float: ...


class Framed(Protocol):
    """Anything with an origin and a grid (a Mission)."""

    @property
    def origin(self) -> Origin: ...

    @property
    def grid(self) -> _HasCellSize: ...


def enu_to_wgs84(
    east_m: ArrayLike, north_m: ArrayLike, up_m: ArrayLike, origin: Origin
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Local ENU metres about the origin to (lat_deg, lon_deg, alt_m above mean sea level)."""
    lat, lon, alt = pymap3d.enu2geodetic(
        np.asarray(east_m, dtype=np.float64),
        np.asarray(north_m, dtype=np.float64),
        np.asarray(up_m, dtype=np.float64),
        origin.lat_deg,
        origin.lon_deg,
        origin.alt_m,
    )
    return np.asarray(lat), np.asarray(lon), np.asarray(alt)


def wgs84_to_enu(
    lat_deg: ArrayLike, lon_deg: ArrayLike, alt_m: ArrayLike, origin: Origin
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """WGS84 to local ENU metres about the origin."""
    e, n, u = pymap3d.geodetic2enu(
        np.asarray(lat_deg, dtype=np.float64),
        np.asarray(lon_deg, dtype=np.float64),
        np.asarray(alt_m, dtype=np.float64),
        origin.lat_deg,
        origin.lon_deg,
        origin.alt_m,
    )
    return np.asarray(e), np.asarray(n), np.asarray(u)


def cells_to_wgs84(
    xy: ArrayLike, *, origin: Origin, cell_m: float
) -> tuple[FloatArray, FloatArray]:
    """Cells (..., 2) to (lat_deg, lon_deg) of the tangent-plane point at ground level."""
    en = np.asarray(xy, dtype=np.float64) * cell_m
    lat, lon, _ = enu_to_wgs84(en[..., 0], en[..., 1], np.zeros(en.shape[:-1]), origin)
    return lat, lon


def wgs84_to_cells(
    lat_deg: ArrayLike, lon_deg: ArrayLike, *, origin: Origin, cell_m: float
) -> FloatArray:
    """(lat_deg, lon_deg) to cells (..., 2): the inverse of `cells_to_wgs84`.

    The tangent plane rises above the ellipsoid away from the origin (about 8 m
    at 10 km); the height that lands a lat/lon on the plane is found by a few
    fixed-point iterations, so the round trip stays under a millimetre instead of
    drifting by centimetres.
    """
    lat = np.asarray(lat_deg, dtype=np.float64)
    lon = np.asarray(lon_deg, dtype=np.float64)
    height = np.full(lat.shape, origin.alt_m)
    e = n = np.zeros(lat.shape)
    for _ in range(3):
        e, n, u = wgs84_to_enu(lat, lon, height, origin)
        height = height - u
    result: FloatArray = np.stack([e, n], axis=-1) / cell_m
    return result


def cell_to_wgs84(frame: Framed, xy: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Cells (..., 2) of a mission's grid to (lat_deg, lon_deg)."""
    return cells_to_wgs84(xy, origin=frame.origin, cell_m=frame.grid.cell_m)


def wgs84_to_cell(frame: Framed, lat_deg: ArrayLike, lon_deg: ArrayLike) -> FloatArray:
    """(lat_deg, lon_deg) to cells (..., 2) of a mission's grid."""
    return wgs84_to_cells(lat_deg, lon_deg, origin=frame.origin, cell_m=frame.grid.cell_m)
