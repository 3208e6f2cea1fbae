"""The co-simulated x500 told to PX4: the parameters PX4's control allocation and thrust model
need to match the vehicle it flies, and setting them over MAVLink (PARAM_SET, checked by PX4's
PARAM_VALUE echo).

PX4 1.15's MAVLink-simulator quad-X airframe (10016 ``none_iris``) describes an Iris: rotors at
(±0.1515, ±0.245 / ±0.1875) m, moment ratio 0.05, linear thrust. The co-simulated vehicle is
the project's x500 (``cosim.models.multirotor.x500``: PX4's x500 Gazebo model) driven through
the bridge's ``u → ω`` map, so after PX4 has booted :func:`x500_parameters` sets

==================  ==========================================  =================================
parameter           value                                        from
==================  ==========================================  =================================
CA_ROTORi_PX, _PY   rotor i's position, body FRD (x, −y of FLU)  ``Airframe.rotor_positions()``
                    (±0.174 m)
CA_ROTORi_KM        spin_i · k_Q / k_T (+0.016 for the CCW       ``Airframe.k_Q``, ``k_T``
                    rotors 1, 2; −0.016 for 3, 4)                (momentConstant 0.016 m)
CA_ROTORi_CT        k_T ω_max² (thrust at output 1, 8.55 N)      ``Airframe.k_T``, bridge
                                                                 ``omega_max``
THR_MDL_FAC         (1 − ω_min/ω_max)² = 0.81                    the bridge's u → ω map
                                                                 (``fmus/px4_bridge/px4_bridge.c``)
MPC_THR_HOVER       m g / (n k_T ω_max²) = 0.574                 ``Airframe.mass``, ``gravity``
==================  ==========================================  =================================

The rotor order and spins are PX4's (motor 1 front right CCW, 2 back left CCW, 3 front left CW,
4 back right CW), the project's ``quad_x`` layout. PX4 normalises its allocation matrix, so the
thrust coefficients only need to be equal; they are set to the real value for completeness.
PX4's hover-thrust estimator (MPC_USE_HTE) refines MPC_THR_HOVER in flight.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass

os.environ.setdefault("MAVLINK20", "1")

#: PX4's GCS link in SITL: PX4 sends from udp 18570 to this port on localhost
GCS_PORT = 14550
#: MAV_PARAM_TYPE_REAL32 and the integer types PX4 uses (MAV_PARAM_TYPE_INT32, ...); PX4
#: encodes an integer parameter's bits in PARAM_SET/PARAM_VALUE's float (bytewise)
PARAM_REAL32 = 9
PARAM_INTEGERS = (1, 2, 3, 4, 5, 6)


@dataclass(frozen=True)
class Px4Parameter:
    """One PX4 parameter: name, value and where the value comes from."""

    name: str
    value: float
    source: str


def x500_parameters(airframe=None, omega_min: float = 100.0, omega_max: float = 1000.0):
    """The PX4 parameters of the co-simulated airframe (default: the x500) under the bridge's
    ``ω = ω_min + (ω_max − ω_min) u`` map; see the module docstring."""
    from cosim.models.multirotor import x500

    af = airframe if airframe is not None else x500()
    if not (0.0 <= omega_min < omega_max and math.isfinite(omega_max)):
        raise ValueError(
            f"omega_min must be in [0, omega_max), omega_max finite; got {omega_min}, {omega_max}"
        )
    t_max = af.k_T * omega_max**2
    out = []
    for i, ((x, y), spin) in enumerate(zip(af.rotor_positions(), af.spin, strict=True)):
        out += [
            Px4Parameter(f"CA_ROTOR{i}_PX", float(x), "rotor position x (body FRD), airframe"),
            Px4Parameter(f"CA_ROTOR{i}_PY", float(-y), "rotor position y (body FRD), airframe"),
            Px4Parameter(
                f"CA_ROTOR{i}_KM", spin * af.k_Q / af.k_T, "spin x k_Q / k_T (CCW +), airframe"
            ),  # fmt: skip
            Px4Parameter(f"CA_ROTOR{i}_CT", t_max, "k_T omega_max^2 [N], airframe and bridge"),
        ]
    fac = (1.0 - omega_min / omega_max) ** 2
    out.append(Px4Parameter("THR_MDL_FAC", fac, "(1 - omega_min/omega_max)^2: the u -> omega map"))
    hover = af.mass * af.gravity / (af.n_rotors * t_max)
    out.append(Px4Parameter("MPC_THR_HOVER", hover, "m g / (n k_T omega_max^2), airframe"))
    return out


class ParameterError(RuntimeError):
    """PX4 did not take a parameter; the message names it."""


def set_parameters(
    params, port: int = GCS_PORT, timeout: float = 60.0, per_parameter: float = 2.0, log=None
) -> dict[str, float]:
    """Set ``params`` (``Px4Parameter``) on the PX4 whose GCS link sends to ``port`` on this
    host; each is confirmed by PX4's PARAM_VALUE (float32-equal). Returns ``{name: value PX4
    reports}``; ``ParameterError`` naming what failed."""
    from cosim._extras import need

    mavutil = need("pymavlink.mavutil", "px4")
    conn = mavutil.mavlink_connection(
        f"udpin:127.0.0.1:{port}", source_system=254, source_component=190
    )
    try:
        beat = conn.wait_heartbeat(timeout=timeout)
        if beat is None:
            raise ParameterError(f"no HEARTBEAT from PX4 on udp port {port} within {timeout:g} s")
        system, component = conn.target_system or 1, conn.target_component or 1
        done: dict[str, float] = {}
        for p in params:
            kind = None
            for _attempt in range(3):
                conn.mav.param_request_read_send(system, component, p.name.encode(), -1)
                current = _wait_value(conn, p.name, per_parameter)
                if current is not None:
                    kind = current[1]
                    break
            if kind is None:
                raise ParameterError(f"PX4 has no parameter {p.name} (no PARAM_VALUE for it)")
            wanted = _encode(p.value, kind)
            got = None
            for _attempt in range(3):
                conn.mav.param_set_send(system, component, p.name.encode(), wanted, kind)
                got = _wait_value(conn, p.name, per_parameter)
                if got is not None and _float32(got[0]) == _float32(wanted):
                    done[p.name] = _decode(got[0], kind)
                    break
            else:
                raise ParameterError(
                    f"PX4 did not confirm {p.name} = {p.value:g} (last reported: "
                    f"{None if got is None else _decode(got[0], kind)})"
                )
            if log is not None:
                log(f"{p.name} = {done[p.name]:.6g} ({p.source})")
        return done
    finally:
        conn.close()


def _float32(v: float) -> bytes:
    """The float32 bytes of ``v`` (NaN-safe equality of what goes over the wire)."""
    import struct

    return struct.pack("<f", float(v))


def _encode(value: float, kind: int) -> float:
    """PARAM_SET's float for ``value`` of a parameter of MAV_PARAM_TYPE ``kind``."""
    import struct

    if kind in PARAM_INTEGERS:
        if float(value) != int(value):
            raise ParameterError(f"an integer parameter takes an integer, got {value!r}")
        return struct.unpack("<f", struct.pack("<i", int(value)))[0]
    return struct.unpack("<f", _float32(value))[0]


def _decode(raw: float, kind: int) -> float:
    import struct

    if kind in PARAM_INTEGERS:
        return float(struct.unpack("<i", _float32(raw))[0])
    return raw


def _wait_value(conn, name: str, timeout: float) -> tuple[float, int] | None:
    """(raw value, type) of the next PARAM_VALUE of ``name`` within ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        m = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=deadline - time.monotonic())
        if m is None:
            return None
        pid = m.param_id if isinstance(m.param_id, str) else m.param_id.decode(errors="replace")
        if pid.rstrip("\x00") == name:
            return float(m.param_value), int(m.param_type)
    return None
