import typing

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bee_gcs.link import codec as mav
from bee_gcs.link.codec import Codec, FrameKind, command_name, result_name
from bee_gcs.mission import VehicleType


def test_round_trip_through_pymavlink_and_partial_frames() -> None:
    gcs = Codec(sysid=255)
    peer = Codec(sysid=1, compid=1)
    data = gcs.heartbeat() + gcs.command_long(
        target_system=1, target_component=1, command=400, confirmation=2, param1=1.0
    )
    assert peer.decode(data[:7]) == []
    frames = peer.decode(data[7:])
    assert [f.type for f in frames] == ["HEARTBEAT", "COMMAND_LONG"]
    assert frames[1].msg.confirmation == 2 and frames[1].sysid == 255
    assert frames[0].seq == 0 and frames[1].seq == 1  # the codec owns the sequence


def test_setpoint_is_position_only_relative_alt() -> None:
    frame = Codec(sysid=255).position_target_global(
        target_system=3, target_component=1, lat_deg=-3.4653, lon_deg=-62.2159, rel_alt_m=30.0
    )
    (f,) = Codec(sysid=3).decode(frame)
    m = f.msg
    assert m.coordinate_frame == mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    assert m.type_mask == 0x0DF8
    assert (m.lat_int, m.lon_int, m.alt) == (-34653000, -622159000, 30.0)


def test_crc_error_keeps_the_sender() -> None:
    bad = bytearray(Codec(sysid=7, compid=1).heartbeat())
    bad[-1] ^= 0xFF
    (f,) = Codec(sysid=255).decode(bytes(bad))
    assert f.kind is FrameKind.CRC_ERROR and f.sysid == 7


def test_signing_rejects_unsigned_and_foreign_keys() -> None:
    key = bytes(range(32))
    receiver = Codec(sysid=255, signing_key=key)
    signed = Codec(sysid=1, compid=1, signing_key=key).heartbeat()
    unsigned = Codec(sysid=1, compid=1).heartbeat()
    foreign = Codec(sysid=1, compid=1, signing_key=bytes(32)).heartbeat()
    kinds = [f.kind for f in receiver.decode(signed + unsigned + foreign)]
    assert kinds == [FrameKind.MESSAGE, FrameKind.BAD_SIGNATURE, FrameKind.BAD_SIGNATURE]


def test_names() -> None:
    assert result_name(4) == "FAILED"
    assert command_name(176) == "DO_SET_MODE"


def test_every_vehicle_type_a_mission_may_list_is_a_mav_type() -> None:
    for name in typing.get_args(VehicleType):
        assert mav.mav_type_name(mav.mav_type(name)) == name
    assert mav.mav_type_name(mav.MAV_TYPE_GCS) == "gcs"
