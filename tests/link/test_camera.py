"""A vehicle's camera component (compid 100..105) through the router: its reports
become detections of that vehicle, copies folded; its HEARTBEAT is never an autopilot."""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bee_gcs.link.camera import CameraDetection, CameraReports
from bee_gcs.link.router import Router, RouterParams
from bee_gcs.model import MissionClock
from tests.flight.helpers import until
from tests.link.fakes import (
    DEADLINE_S,
    FakeVehicle,
    Wire,
    _Out,
    heard,
    heartbeat_bytes,
    joined,
    running,
)

LAT, LON = -3.1, -60.02


class Camera:
    """The camera component of `vehicle`: its sysid, compid 100, its own sequence numbers."""

    def __init__(self, vehicle: FakeVehicle, compid: int = 100) -> None:
        self.vehicle = vehicle
        self._out = _Out()
        self.mav = mavlink.MAVLink(self._out, srcSystem=vehicle.sysid, srcComponent=compid)

    def send(self, msg: object) -> None:
        self.mav.send(msg)
        (address,) = self.vehicle.transport.initial_addresses
        self.vehicle.transport.send(self._out.frame, address)

    def heartbeat(self) -> None:
        self.send(mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_CAMERA, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 4, 3
        ))  # fmt: skip

    def report(self, lat: float, lon: float, status: int = 1) -> None:
        nan = math.nan
        self.send(mavlink.MAVLink_camera_tracking_geo_status_message(
            status, round(lat * 1e7), round(lon * 1e7), 30.0, 0.0, nan, 0, 0, 0, nan, 12.0,
            nan, nan, 0,
        ))  # fmt: skip


async def taken(router: Router, n: int) -> list[CameraDetection]:
    """Until `n` reports have reached the router (copies included), then what it kept."""

    async def arrived() -> int:
        return router.camera.received + router.camera.invalid

    await until(arrived, lambda k: k >= n, timeout_s=DEADLINE_S, every_s=0.005)
    return router.camera.take()


async def test_camera_reports_are_the_vehicles_detections_once_each(wire: Wire) -> None:
    clock = MissionClock()
    async with running(Router(RouterParams(sysids=(1,)), [wire.gcs], clock=clock)) as router:
        fake = await wire.vehicle(1)
        fake.custom_mode = 4
        camera = Camera(fake)
        camera.heartbeat()  # before the autopilot's: not a vehicle
        await joined(router, fake)
        assert list(router.vehicles) == [1]
        camera.heartbeat()
        for _ in range(3):  # the stub's three copies
            camera.report(LAT, LON)
        camera.report(LAT + 0.001, LON)  # another hotspot
        camera.report(0.0, 0.0)  # no position
        camera.report(LAT, LON, status=0)  # not tracking
        got = await taken(router, 6)
        assert [(d.vehicle_id, d.compid) for d in got] == [(1, 100), (1, 100)]
        assert math.isclose(got[0].lat_deg, LAT) and math.isclose(got[1].lat_deg, LAT + 0.001)
        assert got[0].alt_m == 30.0 and got[0].h_acc_m == 0.0
        assert router.camera.copies == 2 and router.camera.invalid == 2
        assert router.camera.cameras == {1}
        # No identity conflict, no second vehicle, and the autopilot's state untouched.
        assert not router.conflicts and router.frames_from_conflicts == 0
        state = router.vehicles[1].state
        assert state.custom_mode == 4 and state.mode == "GUIDED"


async def test_a_camera_of_a_vehicle_never_heard_is_not_a_vehicle(wire: Wire) -> None:
    async with running(
        Router(RouterParams(max_vehicles=2), [wire.gcs], clock=MissionClock())
    ) as router:
        fake = await wire.vehicle(7)
        camera = Camera(fake, compid=101)
        camera.heartbeat()
        camera.report(LAT, LON)
        (address,) = fake.transport.initial_addresses
        fake.transport.send(heartbeat_bytes(8), address)  # after the camera's, on its socket
        await heard(router, 8)
        assert list(router.vehicles) == [8] and router.camera.received == 0


def test_a_full_queue_drops_the_oldest_and_counts_them() -> None:
    reports = CameraReports(maxlen=3)
    for k in range(5):
        reports.report(CameraDetection(1, 100, LAT + k * 0.001, LON, 0.0, 0.0, t_s=float(k)))
    got = reports.take()
    assert reports.dropped == 2 and [round((d.lat_deg - LAT) / 0.001) for d in got] == [2, 3, 4]
    assert reports.take() == []


def test_the_same_place_is_a_copy_within_2_s_and_a_new_pass_after() -> None:
    reports = CameraReports()
    at = [0.0, 0.25, 1.9, 4.0, 4.1]
    for k, t in enumerate(at):
        lat = LAT + (0.000005 if k == 2 else 0.0)  # 0.56 m off: still the same place
        reports.report(CameraDetection(1, 100, lat, LON, 0.0, 0.0, t_s=t))
    reports.report(CameraDetection(2, 100, LAT, LON, 0.0, 0.0, t_s=4.2))  # another vehicle's
    assert [(d.vehicle_id, d.t_s) for d in reports.take()] == [(1, 0.0), (1, 4.0), (2, 4.2)]
    assert reports.copies == 3
