"""The parameter protocol (list, read, set) and start-up values.

ArduPilot sends integer parameters by C cast, PX4 bytewise (the int's bytes in the
float field); `Dialect.params_bytewise` says which. A change takes effect at once.
"""

from __future__ import annotations

import struct

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from sitl_stub.link import Link
from sitl_stub.state import VehicleState

M = mavlink2


def _encode(value: float, mav_type: int, bytewise: bool) -> float:
    if mav_type == M.MAV_PARAM_TYPE_REAL32 or not bytewise:
        return float(value)
    return float(struct.unpack("<f", struct.pack("<i", int(value)))[0])


def _decode(value: float, mav_type: int, bytewise: bool) -> float:
    if mav_type == M.MAV_PARAM_TYPE_REAL32 or not bytewise:
        return float(value)
    return float(struct.unpack("<i", struct.pack("<f", value))[0])


def _param_id(raw: bytes | str) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", errors="replace")
    return raw.split("\x00", 1)[0]


def param_value(v: VehicleState, name: str) -> mavlink2.MAVLink_message:
    spec = v.param_specs[name]
    value = _encode(v.params[name], spec.mav_type, v.dialect.params_bytewise)
    index = v.param_names.index(name)
    return M.MAVLink_param_value_message(
        name.encode(), value, spec.mav_type, len(v.param_names), index
    )


def _changed(v: VehicleState) -> None:
    v.tun = v.dialect.tunables(v.params)
    v.write_limits()


def set_params(v: VehicleState, values: dict[str, float]) -> None:
    """Set parameters by name (start-up values); unknown names are an error."""
    unknown = sorted(set(values) - set(v.params))
    if unknown:
        raise ValueError(f"{v.dialect.name} has no parameter {', '.join(unknown)}")
    v.params.update(values)
    _changed(v)


def on_param_request_list(v: VehicleState, link: Link, _msg: mavlink2.MAVLink_message) -> None:
    for name in v.param_names:
        link.send(param_value(v, name))


def on_param_request_read(v: VehicleState, link: Link, msg: mavlink2.MAVLink_message) -> None:
    if msg.param_index >= 0:
        if msg.param_index >= len(v.param_names):
            return
        name = v.param_names[msg.param_index]
    else:
        name = _param_id(msg.param_id)
        if name not in v.params:
            return
    link.send(param_value(v, name))


def on_param_set(v: VehicleState, link: Link, msg: mavlink2.MAVLink_message) -> None:
    name = _param_id(msg.param_id)
    spec = v.param_specs.get(name)
    if spec is None:
        return
    if v.faults.params_locked:
        link.send(param_value(v, name))  # as PX4 answers a set it refuses: the value kept
        return
    value = _decode(msg.param_value, msg.param_type, v.dialect.params_bytewise)
    if spec.mav_type != M.MAV_PARAM_TYPE_REAL32:
        value = float(round(value))
    v.params[name] = value
    _changed(v)
    # Everyone listening learns the new value, as the real ones broadcast it.
    for each in v.links:
        each.send(param_value(v, name))
