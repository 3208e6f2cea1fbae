"""The local mission frame (z up) and its map to PX4's local NED frame.

A mission is planned in a right-handed frame with z up (the project's world frame). It is flown
in a frame anchored where offboard starts: the trajectory's start point is put at the vehicle's
position at that instant, and the mission's x axis points along the NED heading ``heading``
(rad, clockwise from north seen from above, as PX4's yaw). With ``h = heading``::

    north = n0 + cos(h)·x + sin(h)·y
    east  = e0 + sin(h)·x − cos(h)·y
    down  = d0 − z
    yaw   = h − ψ          (ψ counter-clockwise about +z, PX4 yaw clockwise about +down)

``h = 0`` is "x north, y west, z up"; ``h = π/2`` is the ENU convention (x east, y north).
Velocities and accelerations rotate the same way without the offset; yaw rate is −ψ'.
PX4's local z origin is not the ground, so altitudes are always relative to the anchor.

A mission's ``frame`` (``flightstack.mission.missions.Mission.frame``, from a waypoint file's
``frame``) says where its coordinates are:

- ``"anchor"`` (the default): relative to where the vehicle is when the flight's first run
  starts (its start point put there, +x along the vehicle's nose unless a heading is given);
- ``"ned"``: PX4's local frame at home (where the vehicle armed), m from home, x north,
  y east, z down, ψ PX4's yaw (clockwise from north);
- ``"enu"``: at home, x east, y north, z up, ψ counter-clockwise from east;
- ``"lla"``: geodetic — latitude, longitude (deg), altitude above home (m), ψ PX4's yaw; read
  as a "ned" mission in metres (``cosim.trajectory.missions``: about its first waypoint for
  the checks before connecting), planned again in PX4's local frame once PX4's estimator
  origin (GPS_GLOBAL_ORIGIN) is known (:func:`about_px4_origin`) and flown from PX4's local
  origin at home's altitude (:func:`geodetic_frame`).

The flight stack flies every mission z up (its checks and tracking assume it), so a "ned"
mission is flown as its mirror ``(x, −y, −z, −ψ)`` (:func:`as_flown`) in the frame of heading 0
at home, which maps it back exactly (north = x, east = y, down = z, yaw = ψ); an "enu" mission
is flown as it is in the frame of heading π/2 at home (:func:`home_frame`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cosim._native import ffi, lib


def wrap_angle(angle):
    """Angle(s) wrapped to [−π, π)."""
    return (np.asarray(angle, dtype=float) + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True)
class LocalFrame:
    """Anchor of the mission frame in PX4's local NED frame.

    north, east, down: the anchor position (m, NED, PX4 local frame);
    heading: NED heading of the mission's +x axis (rad);
    origin: the mission-frame point (x, y, z, ψ) that is put at the anchor (the trajectory's
    start point), in m and rad.
    """

    north: float = 0.0
    east: float = 0.0
    down: float = 0.0
    heading: float = 0.0
    origin: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)

    def __post_init__(self):
        for name in ("north", "east", "down", "heading"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value)):
                raise ValueError(f"{name} must be a finite number, got {value!r}")
        if len(self.origin) != 4 or not all(math.isfinite(float(v)) for v in self.origin):
            raise ValueError(f"origin must be 4 finite numbers (x, y, z, psi), got {self.origin!r}")

    @classmethod
    def anchored(
        cls,
        north: float,
        east: float,
        down: float,
        vehicle_yaw: float,
        start: tuple[float, float, float, float],
        heading: float | None = None,
    ) -> LocalFrame:
        """The frame putting ``start`` at the vehicle's position.

        ``heading=None`` aligns the frame so that the start yaw ψ(0) is the vehicle's current
        yaw (no yaw jump when offboard starts); a number fixes the NED heading of +x instead.
        """
        psi0 = float(start[3])
        h = float(vehicle_yaw) + psi0 if heading is None else float(heading)
        return cls(float(north), float(east), float(down), float(wrap_angle(h)), tuple(start))

    # -- mission frame -> NED -----------------------------------------------------------------
    def rotate_to_ned(self, x, y, z) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Rotate a vector (velocity, acceleration, displacement) to NED."""
        c, s = math.cos(self.heading), math.sin(self.heading)
        x, y, z = (np.asarray(v, dtype=float) for v in (x, y, z))
        return c * x + s * y, s * x - c * y, -z

    def position_to_ned(self, x, y, z) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        ox, oy, oz, _ = self.origin
        n, e, d = self.rotate_to_ned(np.asarray(x) - ox, np.asarray(y) - oy, np.asarray(z) - oz)
        return n + self.north, e + self.east, d + self.down

    def yaw_to_ned(self, psi):
        """PX4 yaw (rad, wrapped) of the mission-frame yaw ψ."""
        return wrap_angle(self.heading - np.asarray(psi, dtype=float))

    @staticmethod
    def yaw_rate_to_ned(psi_rate):
        """PX4 yaw rate (rad/s, clockwise about +down) of the mission-frame yaw rate ψ'."""
        return -np.asarray(psi_rate, dtype=float)

    # -- NED -> mission frame -----------------------------------------------------------------
    def rotate_from_ned(self, north, east, down) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        c, s = math.cos(self.heading), math.sin(self.heading)
        n, e, d = (np.asarray(v, dtype=float) for v in (north, east, down))
        # the rotation is symmetric and its own inverse (a reflection composed with z -> -z)
        return c * n + s * e, s * n - c * e, -d

    def position_from_ned(self, north, east, down) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        ox, oy, oz, _ = self.origin
        x, y, z = self.rotate_from_ned(
            np.asarray(north) - self.north,
            np.asarray(east) - self.east,
            np.asarray(down) - self.down,
        )
        return x + ox, y + oy, z + oz

    def yaw_from_ned(self, yaw):
        """Mission-frame ψ of the PX4 yaw, wrapped to [−π, π)."""
        return wrap_angle(self.heading - np.asarray(yaw, dtype=float))


#: the frames a mission's coordinates may be given in (see the module docstring) and the NED
#: heading of the z-up frame each is flown in (None: the vehicle's, at the anchor)
MISSION_FRAMES = {"anchor": None, "ned": 0.0, "enu": math.pi / 2, "lla": 0.0}
#: the frames whose coordinates are NED axes (flown mirrored, :func:`as_flown`)
NED_FRAMES = ("ned", "lla")


def mission_frame(mission) -> str:
    """The frame of ``mission``'s coordinates ("anchor" when it does not say)."""
    kind = getattr(mission, "frame", "anchor") or "anchor"
    if kind not in MISSION_FRAMES:
        raise ValueError(f"mission frame must be one of {', '.join(MISSION_FRAMES)}, got {kind!r}")
    return kind


class _Mirrored:
    """A trajectory in NED axes seen z up: (x, −y, −z, ψ → −ψ) at every derivative order."""

    flown_z_up = True

    def __init__(self, trajectory):
        self._traj = trajectory
        self.axes = tuple(trajectory.axes)
        self.duration = trajectory.duration
        self._sign = np.array([-1.0 if a in ("y", "z", "psi") else 1.0 for a in self.axes])

    def derivatives(self, t):
        d = np.asarray(self._traj.derivatives(t), dtype=float)
        return d * self._sign.reshape((1, -1) + (1,) * (d.ndim - 2))


def as_flown(mission):
    """``mission`` with z-up coordinates (a "ned" mission mirrored, see the module docstring);
    idempotent."""
    import dataclasses

    if mission_frame(mission) not in NED_FRAMES or getattr(mission.trajectory, "flown_z_up",
                                                           False):  # fmt: skip
        return mission
    return dataclasses.replace(mission, trajectory=_Mirrored(mission.trajectory))


def home_frame(kind: str, home_north: float, home_east: float, home_down: float) -> LocalFrame:
    """The frame a "ned" or "enu" mission is flown in: origin at home (PX4's local NED of
    where the vehicle armed), heading of :data:`MISSION_FRAMES`."""
    heading = MISSION_FRAMES[kind]
    if heading is None:
        raise ValueError("an 'anchor' mission has no home frame: it is anchored in flight")
    if kind == "lla":
        raise ValueError("an 'lla' mission is placed by PX4's global origin: geodetic_frame")
    return LocalFrame(float(home_north), float(home_east), float(home_down), heading)


def geodetic_origin_of(mission) -> tuple[float, float] | None:
    """(latitude, longitude) about which an "lla" mission's metres are planned (its first
    waypoint as read, PX4's origin once :func:`about_px4_origin` re-planned it); None for other
    frames."""
    if mission_frame(mission) != "lla":
        return None
    origin = getattr(getattr(mission, "plan", None), "geo_origin", None)
    if origin is None:
        raise ValueError(f"mission {mission.name!r}: frame 'lla' without its plan's geodetic "
                         "origin (a waypoint file's)")  # fmt: skip
    return origin


def about_px4_origin(mission, origin: GeodeticOrigin):
    """An "lla" mission planned again with its waypoints in PX4's own local frame (the
    projection about PX4's estimator ``origin``), so it is flown exactly where its latitudes
    and longitudes are (a plan about another point has its NED axes turned by the meridians'
    convergence: (d / R) tan(latitude) rad for a point d away, 0.17 m over a 100 m mission
    10 km away at 47°); other missions as they are."""
    if mission_frame(mission) != "lla":
        return mission
    import dataclasses

    from cosim.trajectory.missions import read_waypoints

    plan = read_waypoints(mission.plan.source, geo_origin=(origin.latitude, origin.longitude))
    return as_flown(dataclasses.replace(mission, trajectory=plan.trajectory, plan=plan))


def geodetic_frame(home_down: float) -> LocalFrame:
    """The frame an "lla" mission planned about PX4's origin (:func:`about_px4_origin`) is
    flown in: PX4's local origin, at home's altitude (``home_down``), heading 0 (the mirrored
    NED axes)."""
    return LocalFrame(0.0, 0.0, float(home_down), 0.0)


#: mean Earth radius (m) of PX4's local-frame projection (``CONSTANTS_RADIUS_OF_EARTH``)
EARTH_RADIUS = lib.cosim_geo_earth_radius()


@dataclass(frozen=True)
class GeodeticOrigin:
    """The geodetic point at PX4's local NED origin (the estimator's GPS_GLOBAL_ORIGIN).

    latitude, longitude in degrees (WGS84), altitude in m above mean sea level.
    """

    latitude: float
    longitude: float
    altitude: float

    def __post_init__(self):
        if not (math.isfinite(self.latitude) and -90.0 < self.latitude < 90.0):
            raise ValueError(f"latitude must be in (-90, 90) deg, got {self.latitude!r}")
        if not (math.isfinite(self.longitude) and -180.0 <= self.longitude <= 180.0):
            raise ValueError(f"longitude must be in [-180, 180] deg, got {self.longitude!r}")
        if not math.isfinite(self.altitude):
            raise ValueError(f"altitude must be a finite number (m), got {self.altitude!r}")

    def to_ned(self, latitude, longitude, altitude):
        """Local NED (m) of geodetic points: the azimuthal equidistant projection about the
        origin on a sphere of radius :data:`EARTH_RADIUS` (PX4's map projection; the C core's
        ``fmus/common/geodetic.c``, which the co-simulation's sensors use too), down = origin
        altitude − altitude."""
        return self._many(lib.cosim_geo_to_ned_many, latitude, longitude, altitude)

    def from_ned(self, north, east, down):
        """Geodetic (deg, deg, m) of local NED points: the inverse of :meth:`to_ned`."""
        return self._many(lib.cosim_geo_from_ned_many, north, east, down)

    def _many(self, fn, a, b, c):
        a, b, c = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (a, b, c)))
        shape = a.shape
        flat = [np.ascontiguousarray(v.reshape(-1)) for v in (a, b, c)]
        out = [np.empty(flat[0].size) for _ in range(3)]
        buf = ffi.from_buffer
        fn(self.latitude, self.longitude, self.altitude,
           *(buf("double[]", v) for v in flat), flat[0].size,
           *(buf("double[]", v) for v in out))  # fmt: skip
        return tuple(v.reshape(shape) if shape else float(v[0]) for v in out)
