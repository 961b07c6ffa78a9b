"""The watch's own records, over a real `Flight` and real links, no network: silence
less our own stalls, a whole swarm falling silent at once at a speedup, our own
setpoint gaps; and what the outcome makes of a vehicle silent at the end."""

from __future__ import annotations

import logging
import time
from dataclasses import replace
from pathlib import Path

import pytest

from bee_gcs.flight.context import Member
from bee_gcs.flight.failsafes import Role
from bee_gcs.flight.outputs import outcome
from bee_gcs.flight.watch import _swarm_silence_grace, _tell_stream_gaps, tell_pause
from bee_gcs.link.codec import Codec
from bee_gcs.link.vehicle import Peer, VehicleLink
from bee_gcs.model import GlobalSetpoint, MissionClock
from tests.flight.helpers import a_flight, small_mission


def heard_at(m: Member, t_s: float) -> None:
    link = m.link
    link._state = replace(link.state, last_heard_s=t_s)


def test_silence_is_counted_without_our_own_stalls(tmp_path: Path) -> None:
    f = a_flight(tmp_path, speedup=1.0)
    state = replace(f.members[0].link.state, last_heard_s=10.0)
    assert f.silence_s(state, 16.0) == 6.0
    f.stalls.extend([(9.0, 2.0), (12.0, 4.0)])  # the first was before it was last heard
    assert f.silence_s(state, 16.0) == 2.0
    assert not f.silent(state, 16.0)  # link_lost_s 3


def test_a_whole_swarm_silent_at_once_gets_a_grace_only_at_a_speedup(tmp_path: Path) -> None:
    link_lost_s = small_mission().safety.link_lost_s
    for speedup, grace_s in ((10.0, link_lost_s), (1.0, 0.0)):
        f = a_flight(tmp_path, speedup=speedup)
        for m in f.members:
            heard_at(m, 0.0)
        assert _swarm_silence_grace(f, link_lost_s + 0.5) == grace_s
    # One still heard: the others' silence is their own.
    f = a_flight(tmp_path, speedup=10.0)
    heard_at(f.members[0], 0.0)
    heard_at(f.members[1], link_lost_s)
    assert _swarm_silence_grace(f, link_lost_s + 0.5) == 0.0


def test_a_vehicle_seen_down_stays_down_when_its_link_goes_after(tmp_path: Path) -> None:
    """The closing line's `N/N vehicles down`: the stub stopping before the outputs are
    written is no vehicle of unknown whereabouts; a silent one still in the air is."""
    f = a_flight(tmp_path, speedup=10.0)
    for m in f.members:
        heard_at(m, -60.0)  # silent for a minute
    f.members[0].role, f.members[1].role = Role.DOWN, Role.LOST
    vehicles = outcome(f).vehicles
    assert [v.landed for v in vehicles] == ["on_ground", "unknown"], vehicles


def at(link: VehicleLink, t_s: float) -> float:
    """Mission time `t_s` for the link's clock from now on."""
    link._clock = MissionClock(start_monotonic_s=time.monotonic() - t_s)
    return t_s


def test_gaps_in_our_setpoint_stream_are_ours_only_while_we_mean_to_stream() -> None:
    sent: list[bytes] = []
    link = VehicleLink(1, clock=MissionClock())
    link.peer = Peer(send=sent.append, codec=Codec(sysid=255), label="test")
    at(link, 1.0)
    link.send_setpoint()  # no setpoint: nothing meant to stream
    link.setpoint = GlobalSetpoint(0.0, 0.0, 30.0)
    link.send_setpoint()
    assert link.setpoint_lapse_s(at(link, 1.2), window_s=5.0) < 0.5  # none from before
    link.send_setpoint()
    assert link.setpoint_lapse_s(at(link, 3.0), window_s=5.0) >= 1.7  # going on
    link.send_setpoint()  # that gap ended: 1.8 s long, measured from the sends
    assert link.setpoint_gaps[-1][1] >= 1.7
    assert link.setpoint_lapse_s(at(link, 3.1), window_s=5.0) >= 1.7
    # As it stood earlier: 0.3 s old at 1.5 s, not yet begun at 1.1 s.
    assert link.setpoint_lapse_s(1.5, window_s=5.0) < 0.5
    assert link.setpoint_lapse_s(1.1, window_s=5.0) == 0.0
    link.setpoint = None  # no longer meant to stream
    link.send_setpoint()
    assert link.setpoint_lapse_s(at(link, 9.0), window_s=5.0) == 0.0  # ended 6 s ago
    # Released: nothing at all is sent, and nothing is a gap of ours.
    link.setpoint = GlobalSetpoint(0.0, 0.0, 30.0)
    link.let_go()
    before = len(sent)
    assert not link.send_setpoint() and link.setpoint is None
    link.send_mode_unconfirmed("GUIDED", times=3)
    assert len(sent) == before and not link.resends


def test_one_pause_line_names_every_vehicle_whose_gap_ended_on_a_later_tick(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """A stall ends each vehicle's gap on its own tick: the line waits for the pause's end."""
    f = a_flight(tmp_path, speedup=1.0, vehicles=2)
    one, two = f.members
    with caplog.at_level(logging.INFO, logger="bee_gcs.flight.watch"):
        _tell_stream_gaps(f, [(one, 2.2)], 10.0)
        _tell_stream_gaps(f, [(two, 2.0)], 10.2)  # the same pause, a tick later
        _tell_stream_gaps(f, [], 12.0)  # not over yet: gaps within 5 s are one pause
        assert not caplog.records
        _tell_stream_gaps(f, [], 15.3)
        _tell_stream_gaps(f, [(one, 1.0)], 40.0)  # a second pause, open when the flight ends
        tell_pause(f)
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) == 2 == f.setpoint_pauses
    assert "(pause 1): no setpoint sent for up to 2.2 s to 2 of 2 vehicles (1, 2)" in lines[0]
    assert "(pause 2): no setpoint sent for up to 1.0 s to 1 of 2 vehicles (1)" in lines[1]
    assert (f.setpoint_gaps, f.setpoint_gap_max_s) == (3, 2.2)
