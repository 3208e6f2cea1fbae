"""The setpoint stream: the mission sampled at the stream rate and mapped to PX4's NED frame.

Modes (what each setpoint carries):

- ``pvay`` — position, velocity, acceleration, yaw and the yaw rate (the full feed-forward
  stream; PX4 feeds the yaw rate forward to its attitude controller),
- ``pva`` — position, velocity and acceleration,
- ``pv``  — position and velocity,
- ``p``   — position only (PX4's position controller alone closes the loop);
- ``rates`` — body rates + collective thrust (SET_ATTITUDE_TARGET) computed at every tick from
  the reference up to snap and PX4's estimate by the project's geometric controller with the
  flatness feed-forward (:mod:`flightstack.mission.rates`); PX4's rate loop alone runs on
  board. Its table carries the reference to snap (``flat``) and, as ``ned``, the full
  position/velocity/acceleration/yaw-rate setpoint of the same instant (prestreamed before
  offboard starts and the position hold it falls back to).

Every mode carries the yaw of the trajectory; only ``pvay`` carries its yaw rate (the yaw_rate
column is 0 in the others, and their type mask tells PX4 to ignore it). ``pvay`` goes out as a
raw MAVLink SET_POSITION_TARGET_LOCAL_NED (:func:`position_target_fields`), because MAVSDK's
offboard calls carry a yaw angle with velocity/acceleration but never a yaw rate.

The stream is tabulated in advance for the ticks ``t_k = k / rate`` over the mission and a hold
at its end point, so what is sent is exactly the trajectory sampled on a regular grid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flightstack.mission.frames import LocalFrame
from flightstack.mission.missions import Mission
from flightstack.mission.rates import rates_reference
from flightstack.mission.safety import check_rate

SETPOINT_MODES = {
    "pvay": "position + velocity + acceleration + yaw rate",
    "pva": "position + velocity + acceleration",
    "pv": "position + velocity",
    "p": "position only",
    "rates": "body rates + thrust (geometric controller, flatness feed-forward)",
}
#: modes whose setpoint is computed at every tick from the estimate (not only tabulated)
CLOSED_LOOP_MODES = frozenset({"rates"})

#: columns of the reference (mission frame, z up)
REFERENCE_COLUMNS = ("x", "y", "z", "psi", "vx", "vy", "vz", "vpsi", "ax", "ay", "az")
#: columns of the NED setpoint sent to PX4 (yaw in rad)
NED_COLUMNS = (
    "north",
    "east",
    "down",
    "yaw",
    "v_north",
    "v_east",
    "v_down",
    "a_north",
    "a_east",
    "a_down",
    "yaw_rate",
)

# SET_POSITION_TARGET_LOCAL_NED type mask bits (MAVLink POSITION_TARGET_TYPEMASK; 1 = ignore)
TYPEMASK_POSITION_IGNORE = 0b111  # X, Y, Z
TYPEMASK_VELOCITY_IGNORE = 0b111 << 3  # VX, VY, VZ
TYPEMASK_ACCELERATION_IGNORE = 0b111 << 6  # AX, AY, AZ
TYPEMASK_FORCE_SET = 1 << 9  # acceleration is a force (never set here)
TYPEMASK_YAW_IGNORE = 1 << 10
TYPEMASK_YAW_RATE_IGNORE = 1 << 11
#: the type mask of each mode (MAVSDK's offboard calls send the same masks for p, pv, pva)
TYPE_MASKS = {
    "pvay": 0,
    "pva": TYPEMASK_YAW_RATE_IGNORE,
    "pv": TYPEMASK_ACCELERATION_IGNORE | TYPEMASK_YAW_RATE_IGNORE,
    "p": TYPEMASK_VELOCITY_IGNORE | TYPEMASK_ACCELERATION_IGNORE | TYPEMASK_YAW_RATE_IGNORE,
}
MAV_FRAME_LOCAL_NED = 1


def check_mode(mode: str) -> str:
    if mode not in SETPOINT_MODES:
        raise ValueError(f"setpoint mode must be one of {sorted(SETPOINT_MODES)}, got {mode!r}")
    return mode


@dataclass
class SetpointTable:
    """Setpoints at ``t[k] = k / rate``: the reference (mission frame) and the NED command."""

    mode: str
    rate: float
    t: np.ndarray
    reference: np.ndarray  # (len(t), len(REFERENCE_COLUMNS))
    ned: np.ndarray  # (len(t), len(NED_COLUMNS))
    duration: float  # the mission's duration; the rest of the table is the hold
    #: closed-loop modes: the reference up to snap (rows of rates.RATES_REFERENCE), else None
    flat: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.t)


def tabulate(mission: Mission, frame: LocalFrame, rate: float, mode: str, hold: float = 0.0):
    """The stream for ``mission`` flown in ``frame``: ticks over [0, duration + hold]."""
    rate = check_rate(rate)
    check_mode(mode)
    if not (math.isfinite(hold) and hold >= 0):
        raise ValueError(f"hold (s) must be a finite number >= 0, got {hold!r}")
    n = int(math.floor((mission.duration + hold) * rate + 1e-9)) + 1
    t = np.arange(n) / rate
    d = mission.derivatives(t)  # (7, 4, n); holds the end point after the duration
    p, v, a = d[0], d[1], d[2]
    reference = np.column_stack([p[0], p[1], p[2], p[3], v[0], v[1], v[2], v[3], a[0], a[1], a[2]])
    n_, e_, d_ = frame.position_to_ned(p[0], p[1], p[2])
    vn, ve, vd = frame.rotate_to_ned(v[0], v[1], v[2])
    an, ae, ad = frame.rotate_to_ned(a[0], a[1], a[2])
    yaw = frame.yaw_to_ned(p[3])
    yaw_rate = frame.yaw_rate_to_ned(v[3])
    ned = np.column_stack([n_, e_, d_, yaw, vn, ve, vd, an, ae, ad, yaw_rate])
    if mode in CLOSED_LOOP_MODES:
        return SetpointTable(mode, rate, t, reference, ned, mission.duration, rates_reference(d))
    if mode != "pvay":
        ned[:, 10] = 0.0
    if mode in ("p", "pv"):
        ned[:, 7:10] = 0.0
    if mode == "p":
        ned[:, 4:7] = 0.0
    return SetpointTable(mode, rate, t, reference, ned, mission.duration)


def position_target_fields(
    row, mode: str, target_system: int, target_component: int, time_boot_ms: int = 0
) -> dict:
    """The SET_POSITION_TARGET_LOCAL_NED fields (MAVLink names) of one NED table row.

    Angles in rad, yaw rate in rad/s (PX4's convention, clockwise about +down); the ignored
    fields are sent as 0 with their type mask bits set.
    """
    check_mode(mode)
    n, e, d, yaw, vn, ve, vd, an, ae, ad, yaw_rate = (float(v) for v in row)
    return {
        "time_boot_ms": int(time_boot_ms) & 0xFFFFFFFF,
        "target_system": int(target_system),
        "target_component": int(target_component),
        "coordinate_frame": MAV_FRAME_LOCAL_NED,
        "type_mask": TYPE_MASKS[mode],
        "x": n,
        "y": e,
        "z": d,
        "vx": vn,
        "vy": ve,
        "vz": vd,
        "afx": an,
        "afy": ae,
        "afz": ad,
        "yaw": yaw,
        "yaw_rate": yaw_rate,
    }
