"""The setpoint stream: the mission sampled at the stream rate and mapped to PX4's NED frame.

Modes (what each setpoint carries):

- ``pva`` — position, velocity and acceleration (the smooth feed-forward stream),
- ``pv``  — position and velocity,
- ``p``   — position only (PX4's position controller alone closes the loop).

Every mode carries the yaw of the trajectory. The stream is tabulated in advance for the ticks
``t_k = k / rate`` over the mission and a hold at its end point, so what is sent is exactly the
trajectory sampled on a regular grid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flightstack.frames import LocalFrame
from flightstack.mission import Mission
from flightstack.safety import check_rate

SETPOINT_MODES = {
    "pva": "position + velocity + acceleration",
    "pv": "position + velocity",
    "p": "position only",
}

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
)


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
    ned = np.column_stack([n_, e_, d_, yaw, vn, ve, vd, an, ae, ad])
    if mode in ("p", "pv"):
        ned[:, 7:10] = 0.0
    if mode == "p":
        ned[:, 4:7] = 0.0
    return SetpointTable(mode, rate, t, reference, ned, mission.duration)
