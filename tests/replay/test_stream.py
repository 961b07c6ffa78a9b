"""--speed re-streams the log in scaled real time: raw frames to --forward, state to --mqtt."""

from __future__ import annotations

import asyncio
import json
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav2

from bee_gcs.errors import InputError
from bee_gcs.mission import Mission
from bee_gcs.replay import ReplayOptions, replay

from .logs import two_vehicle_flight


class _Receiver(asyncio.DatagramProtocol):
    def __init__(self) -> None:
        self.datagrams: list[bytes] = []

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self.datagrams.append(data)


async def test_forward_sends_the_vehicles_frames_paced(
    tmp_path: Path, hand_mission: Mission
) -> None:
    log = two_vehicle_flight(hand_mission)
    tlog = log.write(tmp_path / "hand.tlog")
    loop = asyncio.get_running_loop()
    transport, receiver = await loop.create_datagram_endpoint(
        _Receiver, local_addr=("127.0.0.1", 0)
    )
    port = transport.get_extra_info("sockname")[1]
    out = tmp_path / "m.json"
    vehicle_frames = [f for _, f in sorted(log.records, key=lambda r: r[0]) if f[5] != 255]
    try:
        start = time.monotonic()
        summary = await replay(
            tlog,
            hand_mission,
            ReplayOptions(json_path=out, speed=40.0, forward=f"udpout:127.0.0.1:{port}"),
        )
        elapsed = time.monotonic() - start
        async with asyncio.timeout(10):  # the last datagrams in flight
            while len(receiver.datagrams) < len(vehicle_frames):  # noqa: ASYNC110
                await asyncio.sleep(0.01)
    finally:
        transport.close()
    assert receiver.datagrams == vehicle_frames  # every vehicle frame, in order, none of the GCS's
    parser = mav2.MAVLink(None)
    types = {parser.decode(bytearray(d)).get_type() for d in receiver.datagrams}
    assert {"HEARTBEAT", "GLOBAL_POSITION_INT", "STATUSTEXT"} <= types
    assert elapsed >= 0.9 * 21.02 / 40.0  # paced: not sent faster than 40x the log
    # Streaming changes nothing in the numbers.
    assert summary.covered == 3
    assert json.loads(out.read_text())["runs"][0]["time_to_cover_all_s"] == pytest.approx(10.0)


async def test_mqtt_to_a_broker_that_is_not_there_does_not_stop_the_replay(
    tmp_path: Path, hand_mission: Mission
) -> None:
    tlog = two_vehicle_flight(hand_mission).write(tmp_path / "hand.tlog")
    summary = await replay(
        tlog, hand_mission, ReplayOptions(speed=100.0, mqtt="mqtt://127.0.0.1:1/bees")
    )
    assert summary.covered == 3


@pytest.mark.parametrize(
    ("options", "message"),
    [
        (ReplayOptions(forward="udpout:127.0.0.1:14550"), "--forward: re-streaming needs --speed"),
        (ReplayOptions(mqtt="mqtt://localhost/x"), "--mqtt: re-streaming needs --speed"),
        (ReplayOptions(speed=1.0, forward="carrier-pigeon:x"), "carrier-pigeon"),
        (ReplayOptions(speed=1.0, mqtt="http://localhost"), "--mqtt"),
        (ReplayOptions(speed=0.0), "--speed: must be > 0"),
    ],
)
async def test_bad_stream_options_are_input_errors(
    tmp_path: Path, hand_mission: Mission, options: ReplayOptions, message: str
) -> None:
    tlog = two_vehicle_flight(hand_mission).write(tmp_path / "hand.tlog")
    with pytest.raises(InputError, match=message):
        await replay(tlog, hand_mission, options)
