"""A link's state is rebuilt after every message read: `VehicleState.updated` is
`dataclasses.replace`, only cheaper (issue 24), and refuses what replace refuses."""

from __future__ import annotations

from dataclasses import fields, replace

import pytest

from bee_gcs.errors import InternalError
from bee_gcs.model import Autopilot, LandedState, VehicleState


def test_updated_is_replace() -> None:
    before = VehicleState(7, autopilot=Autopilot.PX4, lat_deg=1.5, rel_alt_m=30.0)
    changes = {"lat_deg": -3.4, "landed": LandedState.IN_AIR, "velocity_ned_m_s": (1.0, 2.0, 3.0)}
    after = before.updated(changes)
    assert after == replace(before, **changes)
    assert [getattr(after, f.name) for f in fields(after)] == [
        getattr(replace(before, **changes), f.name) for f in fields(after)
    ]
    assert before.lat_deg == 1.5  # the old value is untouched
    with pytest.raises(AttributeError):
        after.lat_deg = 0.0  # type: ignore[misc]


def test_updated_refuses_a_field_that_is_not_there() -> None:
    with pytest.raises(InternalError, match="lattitude"):
        VehicleState(1).updated({"lattitude": 1.0})
