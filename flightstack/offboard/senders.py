"""The setpoint transports: how one row of the setpoint table goes out to PX4.

Setpoints of the modes ``pva``, ``pv`` and ``p`` go through MAVSDK's offboard plugin; ``pvay``
(which adds the yaw rate, absent from MAVSDK's offboard API) goes out as a raw MAVLink
SET_POSITION_TARGET_LOCAL_NED through MAVSDK's MavlinkDirect plugin on the same connection, and
offboard is then entered with MAV_CMD_DO_SET_MODE (:func:`start_offboard_direct`; the
offboard plugin would keep re-sending its own last setpoint at 20 Hz in between). ``rates``
goes the same raw way: its ticks as SET_ATTITUDE_TARGET (:func:`rates_sender`), its prestream
(the full setpoint of the start point) and its fallback position hold
(:func:`hold_sender`) as SET_POSITION_TARGET_LOCAL_NED.
"""

from __future__ import annotations

import json
import math
import time

from flightstack.mission.rates import RateCommand, attitude_target_fields
from flightstack.mission.setpoints import CLOSED_LOOP_MODES, position_target_fields
from flightstack.offboard.pilot import Pilot

MAV_CMD_DO_SET_MODE = 176
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
PX4_CUSTOM_MAIN_MODE_OFFBOARD = 6
#: setpoint modes sent as raw MAVLink (MavlinkDirect) instead of through the offboard plugin
DIRECT_MODES = frozenset({"pvay", "rates"})


def transport(mode: str) -> str:
    """``"direct"`` (raw MAVLink) or ``"offboard"`` (MAVSDK's offboard plugin)."""
    return "direct" if mode in DIRECT_MODES else "offboard"


async def start_offboard_direct(pilot: Pilot) -> None:
    """Switch PX4 to offboard with MAV_CMD_DO_SET_MODE and check its COMMAND_ACK."""
    from mavsdk.asyncio.plugins.mavlink_direct import MavlinkMessage

    target = pilot.target_system
    fields = {
        "target_system": target,
        "target_component": 1,
        "command": MAV_CMD_DO_SET_MODE,
        "confirmation": 0,
        "param1": float(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED),
        "param2": float(PX4_CUSTOM_MAIN_MODE_OFFBOARD),
        "param3": 0.0,
        "param4": 0.0,
        "param5": 0.0,
        "param6": 0.0,
        "param7": 0.0,
    }
    command = MavlinkMessage(
        "COMMAND_LONG", 0, 0, target, 1, json.dumps(fields, separators=(",", ":"))
    )
    ack = await pilot.call("offboard start", pilot.direct.send_command(command))
    try:
        result = int(json.loads(ack.fields_json).get("result", -1))
    except (ValueError, TypeError, AttributeError) as exc:
        raise pilot.fail("offboard start", f"unreadable COMMAND_ACK: {ack!r}") from exc
    if result != 0:  # MAV_RESULT_ACCEPTED
        raise pilot.fail("offboard start", f"DO_SET_MODE offboard: MAV_RESULT {result}")


def _raw(pilot: Pilot, name: str, fields_of):
    """``send(x)``: the coroutine sending the raw MAVLink message ``name`` of ``fields_of(x,
    target_system, target_component, time_boot_ms)``."""
    from mavsdk.asyncio.plugins.mavlink_direct import MavlinkMessage

    direct, target, t_boot = pilot.direct, pilot.target_system, time.monotonic()

    def send(x):
        ms = int((time.monotonic() - t_boot) * 1000.0)
        text = json.dumps(fields_of(x, target, 1, ms), separators=(",", ":"))
        return direct.send_message(MavlinkMessage(name, 0, 0, target, 1, text))

    return send


def hold_sender(pilot: Pilot):
    """``send(row)``: a position hold (position and yaw of a NED table row)."""
    return _raw(pilot, "SET_POSITION_TARGET_LOCAL_NED",
                lambda row, *a: position_target_fields(row, "p", *a))  # fmt: skip


def rates_sender(pilot: Pilot):
    """``send(command)``: one :class:`~flightstack.mission.rates.RateCommand` as
    SET_ATTITUDE_TARGET."""

    def fields(command: RateCommand, *a):
        return attitude_target_fields(command, *a)

    return _raw(pilot, "SET_ATTITUDE_TARGET", fields)


def sender(pilot: Pilot, mode: str):
    """``send(row)``: the coroutine sending one NED table row of ``mode`` (for ``rates``: the
    full setpoint of the row, what is prestreamed)."""
    from mavsdk.asyncio.plugins.offboard import AccelerationNed, PositionNedYaw, VelocityNedYaw

    off = pilot.offboard
    if mode in DIRECT_MODES:
        kind = "pvay" if mode in CLOSED_LOOP_MODES else mode
        return _raw(pilot, "SET_POSITION_TARGET_LOCAL_NED",
                    lambda row, *a: position_target_fields(row, kind, *a))  # fmt: skip

    def send(row):
        n, e, d, yaw, vn, ve, vd, an, ae, ad, _ = (float(v) for v in row)
        pos = PositionNedYaw(n, e, d, math.degrees(yaw))
        if mode == "p":
            return off.set_position_ned(pos)
        vel = VelocityNedYaw(vn, ve, vd, math.degrees(yaw))
        if mode == "pv":
            return off.set_position_velocity_ned(pos, vel)
        return off.set_position_velocity_acceleration_ned(pos, vel, AccelerationNed(an, ae, ad))

    return send
