"""Cells <-> WGS84 about the mission origin."""

from __future__ import annotations

import numpy as np
import pymap3d
import pymap3d.vincenty
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bee_gcs import geo
from bee_gcs.geo import Origin


@settings(max_examples=60, deadline=None)
@given(
    lat=st.floats(-70, 70),
    lon=st.floats(-179, 179),
    x=st.floats(-1000, 1000),
    y=st.floats(-1000, 1000),
)
def test_round_trip_is_under_a_centimetre_over_10_km(
    lat: float, lon: float, x: float, y: float
) -> None:
    origin = Origin(lat, lon, 100.0)
    la, lo = geo.cells_to_wgs84(np.array([x, y]), origin=origin, cell_m=10.0)
    back = geo.wgs84_to_cells(la, lo, origin=origin, cell_m=10.0)
    assert np.hypot(*(back - [x, y])) * 10.0 < 0.01


def test_east_and_north_follow_the_axes() -> None:
    origin = Origin(-3.4653, -62.2159, 60.0)
    lat, lon = geo.cells_to_wgs84(np.array([[10.0, 0.0], [0.0, 10.0]]), origin=origin, cell_m=10)
    assert lon[0] > origin.lon_deg and lat[0] == pytest.approx(origin.lat_deg, abs=1e-7)
    assert lat[1] > origin.lat_deg and lon[1] == pytest.approx(origin.lon_deg, abs=1e-7)
    distance = pymap3d.vincenty.vdist(origin.lat_deg, origin.lon_deg, lat[1], lon[1])[0]
    assert distance == pytest.approx(100.0, abs=0.01)
