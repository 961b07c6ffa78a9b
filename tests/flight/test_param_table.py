"""The tables of what each autopilot's parameters must hold (pure: no vehicle)."""

from __future__ import annotations

from dataclasses import replace

import pytest

from bee_gcs.flight import vehicle_params as vp
from bee_gcs.model import Autopilot
from tests.flight.helpers import small_mission


def _table(autopilot: Autopilot, **safety: object) -> dict[str, vp.Need]:
    m = small_mission()
    m = replace(m, safety=replace(m.safety, **safety), link=replace(m.link, gcs_sysid=200))
    return {n.name: n for n in vp.needs(m, vp.Slot(autopilot, index=0, sysid=1))}


def test_the_defaults_of_both_autopilots_are_refused_and_what_is_set_is_accepted() -> None:
    defaults = {
        Autopilot.ARDUPILOT: {"FS_GCS_ENABLE": 0, "SYSID_MYGCS": 255, "BATT_FS_LOW_ACT": 0},
        Autopilot.PX4: {"NAV_DLL_ACT": 0, "COM_DL_LOSS_T": 10, "COM_OBL_RC_ACT": 0},
    }
    for autopilot, held in defaults.items():
        table = _table(autopilot)
        for name, value in held.items():
            assert not table[name].accepts(value), name
        for need in table.values():
            assert need.accepts(need.set_to), need.name
    assert _table(Autopilot.ARDUPILOT)["SYSID_MYGCS"].set_to == 200  # link.gcs_sysid


@pytest.mark.parametrize("landing_in_place", [5, 7])
def test_a_gcs_failsafe_that_lands_where_it_is_does_not_do(landing_in_place: int) -> None:
    assert not _table(Autopilot.ARDUPILOT)["FS_GCS_ENABLE"].accepts(landing_in_place)


def test_timeouts_follow_gcs_loss_s_and_rc_rows_only_where_the_mission_says_no_rc() -> None:
    ap = _table(Autopilot.ARDUPILOT, gcs_loss_s=3)["FS_GCS_TIMEOUT"]
    assert ap.accepts(3) and not ap.accepts(5) and not ap.accepts(0)
    rc_rows = {"COM_RC_IN_MODE", "NAV_RCL_ACT"}
    assert rc_rows <= set(_table(Autopilot.PX4, rc_fitted=False))
    assert not rc_rows & set(_table(Autopilot.PX4, rc_fitted=True))
    # Unsaid, a safety pilot's sticks are never disabled on a guess.
    assert not rc_rows & set(_table(Autopilot.PX4))
    assert _table(Autopilot.UNKNOWN) == {}


def test_each_vehicle_returns_in_its_own_band() -> None:
    m = small_mission()  # survey at 30 m, bands one min_separation_m (5 m) apart
    for autopilot, name, scale in (
        (Autopilot.ARDUPILOT, "RTL_ALT", 100),
        (Autopilot.PX4, "RTL_RETURN_ALT", 1),
    ):
        got = [
            {n.name: n for n in vp.needs(m, vp.Slot(autopilot, index=i, sysid=i + 1))}[name]
            for i in range(3)
        ]
        assert [n.set_to for n in got] == [30 * scale, 35 * scale, 40 * scale]
        assert not got[1].accepts(30 * scale)  # another's band will not do


def test_a_later_row_function_replaces_a_row_per_vehicle(monkeypatch: pytest.MonkeyPatch) -> None:
    def band(_m: object, slot: vp.Slot) -> list[vp.Need]:
        return [vp.exactly("RTL_ALT", 6000 + 1000 * slot.index, why="a band of its own")]

    monkeypatch.setitem(vp.TABLES, Autopilot.ARDUPILOT, (*vp.TABLES[Autopilot.ARDUPILOT], band))
    m = small_mission()
    rows = [
        {n.name: n for n in vp.needs(m, vp.Slot(Autopilot.ARDUPILOT, index=i, sysid=i + 1))}
        for i in range(2)
    ]
    assert [r["RTL_ALT"].set_to for r in rows] == [6000, 7000]
    assert len(rows[0]) == len(_table(Autopilot.ARDUPILOT))


def test_each_vehicle_gets_its_own_return_band_and_the_fence_is_enforced() -> None:
    m = small_mission(vehicles=3)
    for autopilot, rtl, scale in (
        (Autopilot.ARDUPILOT, "RTL_ALT", 100),
        (Autopilot.PX4, "RTL_RETURN_ALT", 1),
    ):
        bands = [
            {n.name: n for n in vp.needs(m, vp.Slot(autopilot, index=i, sysid=i + 1))}[rtl].set_to
            for i in range(3)
        ]
        assert bands == [30 * scale, 35 * scale, 40 * scale]
    ap = _table(Autopilot.ARDUPILOT)
    assert (ap["FENCE_ENABLE"].set_to, ap["FENCE_TYPE"].set_to, ap["RALLY_INCL_HOME"].set_to) == (
        1,
        5,
        0,
    )
    assert not ap["FENCE_TYPE"].accepts(7)  # the circle about home would cut a wide area
    assert _table(Autopilot.PX4)["GF_MAX_VER_DIST"].accepts(120.00000762939453)  # a float32
    without = _table(Autopilot.ARDUPILOT, geofence=False)
    assert "FENCE_ENABLE" not in without and without["RTL_ALT"].set_to == 3000
