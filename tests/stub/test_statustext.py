"""Long STATUSTEXT goes out in MAVLink 2 chunks (`id`, `chunk_seq`), as ArduPilot and
PX4 send it, through the vehicle's own codec and pymavlink's parser."""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from sitl_stub.config import FleetConfig
from sitl_stub.fleet import Fleet
from sitl_stub.link import Link


class _Sink:
    def write(self, data: bytes) -> None:
        raise AssertionError("the parser never writes")


def sent_texts(text: str, repeat: int = 1) -> list[tuple[int, int, str]]:
    vehicle = Fleet(FleetConfig()).vehicles[0]
    frames: list[bytes] = []
    vehicle.links.append(
        Link("test", frames.append, sysid=1, streams_hz={}, signing_key=None, now_s=0.0)
    )
    for _ in range(repeat):
        vehicle.statustext(mavlink2.MAV_SEVERITY_WARNING, text)
    vehicle.stream(0.5)
    parser = mavlink2.MAVLink(_Sink())
    msgs = [m for f in frames for m in parser.parse_buffer(f) or []]
    return [(m.id, m.chunk_seq, m.text) for m in msgs if m.get_type() == "STATUSTEXT"]


def test_a_short_text_is_one_message_with_id_0() -> None:
    assert sent_texts("Takeoff complete") == [(0, 0, "Takeoff complete")]


def test_a_long_text_is_chunks_sharing_an_id_and_an_exact_multiple_ends_with_an_empty_one() -> None:
    text = "x" * 60 + "y" * 40
    chunks = sent_texts(text, repeat=2)
    ids = [c[0] for c in chunks]
    assert ids == [ids[0]] * 3 + [ids[0] + 1] * 3 and ids[0] != 0
    assert [c[1] for c in chunks] == [0, 1, 2] * 2
    assert "".join(c[2] for c in chunks[:3]) == text and chunks[2][2] == ""
