"""Named missions and waypoint files.

``cube`` — the paper's section 6 training flight: the base parametrisation (P = 1 s, 16 s per
leg: pop 2π, crackle 2, snap 1, jerk 1, acceleration 2, velocity 8 on every translational
axis) from (0, 0, 0) to (64, 64, 64) and back, while yaw turns 0 → 2π and back. The two legs
take 32 s; the paper's 34 s come from two 1 s pauses, chosen here as

    leg out 0–16 s | 1 s dwell at the far corner 16–17 s | leg back 17–33 s | 1 s hold 33–34 s

The dwell separates the legs into two independent rest-to-rest moves (all derivatives to pop
are zero for the full second); the final hold records the vehicle settling at the origin. No
pause is needed before the first leg: the profile starts at rest with every derivative zero
and continuous, so t = 0 is already a clean start.

``read_waypoints(path)`` reads and plans a CSV or TOML waypoint file (rest-to-rest legs, legs
blended inside a corridor, or one spline) and keeps what the file asked for beside the
trajectory (:class:`WaypointPlan`: frame, yaw mode, limits, the period of each leg and where
it came from, warnings); ``load_waypoints(path)`` returns the trajectory alone. The flight
stack and ``cosim plan --mission FILE`` both read files through it (docs/trajectories.md).

``reference`` replaces the profile of the cube's legs by a classical baseline of the same
duration (``cosim.trajectory.baselines``: min_jerk, min_snap, min_crackle, the rest-to-rest
polynomials smooth at least up to acceleration, which a multirotor can follow), so that the
smooth family can be compared with them on the same path and timing.
"""

from __future__ import annotations

import csv
import math
import pathlib
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from cosim.trajectory.multiaxis import (
    DEFAULT_AXES,
    LIMIT_ORDER,
    Concatenation,
    Hold,
    MultiAxisTrajectory,
    StraightLine,
    check_axes,
)

#: the cube's edge (m) and the yaw turn (rad) of the paper's section 6
CUBE_EDGE = 64.0
CUBE_YAW = 2.0 * math.pi


#: the leg profiles of :func:`cube_mission`: the paper's smooth family, or a baseline
REFERENCES = ("smooth", "min_jerk", "min_snap", "min_crackle")


def cube_mission(
    scale: float = 1.0,
    *,
    period: float = 1.0,
    dwell: float = 1.0,
    hold_after: float = 1.0,
    reference: str = "smooth",
) -> MultiAxisTrajectory:
    """The paper's 34 s cube flight; ``scale`` multiplies the cube edge (64 m), not the yaw.

    With the period fixed, the legs keep their 16·P s duration at any scale; every
    translational peak scales with ``scale`` (e.g. 0.1 → a 6.4 m cube, velocity 0.8 m/s).
    ``reference``: the legs' profile (:data:`REFERENCES`), a baseline at the same duration.
    """
    from cosim.trajectory.baselines import BASELINES
    from cosim.trajectory.smooth import plan

    if reference not in REFERENCES:
        raise ValueError(f"reference must be one of {', '.join(REFERENCES)}, got {reference!r}")

    for name, value, low in (("scale", scale, 0.0), ("period", period, 0.0)):
        if not (isinstance(value, int | float) and math.isfinite(value) and value > low):
            raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    for name, value in (("dwell", dwell), ("hold_after", hold_after)):
        if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
            raise ValueError(f"{name} (s) must be a finite number >= 0, got {value!r}")
    edge = CUBE_EDGE * scale
    origin = (0.0, 0.0, 0.0, 0.0)
    corner = (edge, edge, edge, CUBE_YAW)
    base = plan(edge, period=period)  # the base parametrisation of one axis
    if reference != "smooth":
        base = BASELINES[reference](edge, base.duration)
    segments: list[MultiAxisTrajectory] = [StraightLine(origin, corner, base, DEFAULT_AXES)]
    if dwell > 0:
        segments.append(Hold(corner, dwell, DEFAULT_AXES))
    segments.append(StraightLine(corner, origin, base, DEFAULT_AXES))
    if hold_after > 0:
        segments.append(Hold(origin, hold_after, DEFAULT_AXES))
    return Concatenation(segments)


#: name -> mission constructor (keyword ``scale`` accepted by every one)
MISSIONS: dict[str, Callable[..., MultiAxisTrajectory]] = {"cube": cube_mission}


#: the waypoint files' modes: rest-to-rest legs, legs blended inside a corridor, one spline
MODES = ("legs", "path", "spline")
#: the frames a waypoint file's coordinates are given in (the flight stack applies them):
#: "anchor" — relative to where offboard starts, +x along the vehicle's nose then, z up (the
#: start point is put at the vehicle, so the first waypoint's absolute z is not flown);
#: "ned" — PX4's local frame from home: x north, y east, z down (m), ψ as PX4's yaw (rad,
#: clockwise from north); "enu" — from home: x east, y north, z up, ψ counter-clockwise from
#: east; "lla" — geodetic: x latitude, y longitude (deg, WGS84), z altitude above home (m, up),
#: ψ as PX4's yaw, planned in metres as a "ned" file from its first waypoint (PX4's map
#: projection about it: ``fmus/common/geodetic.c``), which the flight puts where PX4's global
#: origin says it is
FRAMES = ("anchor", "ned", "enu", "lla")
#: yaw between waypoints: "shortest" — each leg turns by the wrapped difference, at most half
#: a turn (3.0 → −3.0 rad turns 0.28 rad, not 6.0); "as_given" — the file's numbers as they
#: are (several turns possible)
YAW_MODES = ("shortest", "as_given")
#: the keys of a TOML waypoint file
FILE_KEYS = (
    "mode", "axes", "waypoints", "period", "settling_time", "pauses", "limits", "path_limits",
    "corridor", "frame", "yaw",
)  # fmt: skip


class _Where:
    """Errors placed at their line of a TOML file (``file:line: message``)."""

    def __init__(self, path: pathlib.Path, text: str | None = None):
        self.path = path
        self._locator = None
        if text is not None:
            from cosim.spec.locator import KeyLocator

            self._locator = KeyLocator(text)

    def error(self, key: tuple, message: str) -> ValueError:
        from cosim.spec.locator import ScenarioError

        line = self._locator.line(key) if self._locator is not None and key else None
        return ScenarioError(str(self.path), line, message)


def _limit_value(value, where: _Where, key: tuple):
    """A limit from a file: a number > 0, or inf = unbounded (returned as None)."""
    name = ".".join(map(str, key))
    if isinstance(value, bool) or not isinstance(value, int | float) or not value > 0:
        raise where.error(key, f"{name} must be a number > 0 or inf (unbounded), got {value!r}")
    return None if math.isinf(value) else float(value)


def _limits(table, where: _Where, key: tuple):
    from cosim.trajectory.smooth import Limits

    if isinstance(table, Limits):
        return table
    name = ".".join(key)
    if not isinstance(table, dict):
        raise where.error(key, f"{name} must be a table of limits, got {table!r}")
    unknown = set(table) - set(LIMIT_ORDER)
    if unknown:
        raise where.error(
            (*key, sorted(unknown)[0]),
            f"{name}: unknown limit(s) {sorted(unknown)}; known: {list(LIMIT_ORDER)}",
        )
    return Limits(**{k: _limit_value(v, where, (*key, k)) for k, v in table.items()})


def _axis_limits(table, axes: tuple[str, ...], where: _Where):
    """``[limits]``: one table of limit names for every axis, or ``[limits.<axis>]`` tables."""
    from cosim.trajectory.smooth import Limits

    if table is None or isinstance(table, Limits):
        return table
    if not isinstance(table, dict):
        if isinstance(table, Mapping):
            return dict(table)
        raise where.error(("limits",), f"limits must be a table, got {table!r}")
    if all(not isinstance(v, dict) for v in table.values()):
        if all(isinstance(v, Limits) for v in table.values()) and table:
            return dict(table)
        return _limits(table, where, ("limits",))  # the same limits on every axis
    out = {}
    for axis, sub in table.items():
        if axis not in axes:
            raise where.error(
                ("limits", axis), f"limits.{axis}: not an axis of the file (axes {list(axes)})"
            )
        out[axis] = _limits(sub, where, ("limits", axis))
    return out


def _read_csv(path: pathlib.Path) -> dict:
    with path.open(newline="") as f:
        rows = [
            (n, r)
            for n, r in enumerate(csv.reader(f), start=1)
            if r and not r[0].lstrip().startswith("#")
        ]
    if len(rows) < 3:
        raise ValueError(f"{path}: a waypoint CSV needs a header row and at least 2 waypoints")
    header = [h.strip() for h in rows[0][1]]
    axes = tuple(h for h in header if h != "pause")
    try:
        check_axes(axes)
    except ValueError as exc:
        raise ValueError(f"{path}:{rows[0][0]}: {exc}") from None
    data = []
    for n, row in rows[1:]:
        if len(row) != len(header):
            raise ValueError(f"{path}:{n}: {len(row)} fields, the header has {len(header)}")
        try:
            data.append({h: float(v) for h, v in zip(header, row, strict=True)})
        except ValueError:
            raise ValueError(f"{path}:{n}: every field must be a number, got {row}") from None
    spec = {"axes": axes, "waypoints": [[r[a] for a in axes] for r in data]}
    if "pause" in header:
        spec["pauses"] = [r["pause"] for r in data]
    return spec


def _read_toml(path: pathlib.Path) -> tuple[dict, str]:
    text = path.read_text()
    try:
        spec = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"{path}: not valid TOML ({e})") from None
    unknown = set(spec) - set(FILE_KEYS)
    if unknown:
        raise _Where(path, text).error(
            (sorted(unknown)[0],),
            f"unknown key(s) {sorted(unknown)}; known: {sorted(FILE_KEYS)}",
        )
    if "waypoints" not in spec:
        raise ValueError(f"{path}: missing 'waypoints' (a list of points, one number per axis)")
    return spec, text


def shortest_yaw(values) -> np.ndarray:
    """Yaw angles (rad) re-expressed so that each step is the wrapped difference, in
    [−π, π): the same headings, turned the short way (the first value is kept)."""
    psi = np.array(values, dtype=float)
    for i in range(1, len(psi)):
        step = (psi[i] - psi[i - 1] + math.pi) % (2.0 * math.pi) - math.pi
        psi[i] = psi[i - 1] + step
    return psi


@dataclass(frozen=True)
class WaypointPlan:
    """A waypoint file planned: the trajectory and what the file asked for.

    ``waypoints``: the points flown (one row per waypoint, ``axes`` order; yaw re-expressed
    for ``yaw = "shortest"``); ``periods``: the pop period of each leg (s; None = the
    planner's free period); ``period_source``: "file" (period or settling_time given),
    "limits" (chosen from the limits, :func:`~cosim.trajectory.waypoints.period_from_limits`)
    or "default" (1 s: the file gives no limit); ``warnings``: what the file says that will not
    be flown as written.
    """

    source: str
    trajectory: MultiAxisTrajectory
    axes: tuple[str, ...]
    waypoints: np.ndarray
    mode: str
    corridor: float
    frame: str
    yaw: str
    limits: object
    path_limits: object
    periods: tuple
    period_source: str
    warnings: tuple[str, ...]
    #: frame "lla": (latitude, longitude) in deg of the first waypoint, where the planned
    #: metres start (the waypoints then hold north, east, down from it); else None
    geo_origin: tuple[float, float] | None = None

    @property
    def legs(self) -> list:
        """The straight rest-to-rest legs (as planned, before any blending)."""
        traj = self.trajectory
        if hasattr(traj, "legs"):
            return list(traj.legs)
        if isinstance(traj, Concatenation):
            return [s for s in traj.segments if isinstance(s, StraightLine)]
        from cosim.trajectory.waypoints import plan_legs

        return plan_legs(
            self.waypoints,
            axes=self.axes,
            limits=self.limits,
            path_limits=self.path_limits,
            period=list(self.periods),
        )

    def max_deviation(self) -> float:
        """The largest distance (m) of the planned path from the waypoints' polyline."""
        value = getattr(self.trajectory, "max_deviation", None)
        if value is None:
            from cosim.trajectory.path import max_deviation

            value = max_deviation(self.trajectory, self.waypoints)[0]
        return float(value)

    def limit_lines(self) -> list[str]:
        """One line per finite limit of the file: reached, or never reached and why (for a
        spline: its sampled peak against each limit, the spline not being made of legs)."""
        from cosim.trajectory.waypoints import limit_lines

        if self.mode == "spline":
            return self._spline_limit_lines()
        return limit_lines(
            self.legs,
            axes=self.axes,
            limits=self.limits,
            path_limits=self.path_limits,
            period_source=self.period_source,
        )

    def _spline_limit_lines(self) -> list[str]:
        from cosim.trajectory.multiaxis import _limits_per_axis

        traj = self.trajectory
        peaks = traj.peaks()
        lam = getattr(traj, "speed_factor", 1.0)
        lines = []
        for axis, lim in _limits_per_axis(self.limits, self.axes).items():
            for name, order in LIMIT_ORDER.items():
                bound = lim.bound(name)
                if math.isfinite(bound):
                    peak = peaks[axis][name]
                    unit = ("m" if axis in ("x", "y", "z") else "rad") + (
                        "/s" if order == 1 else f"/s^{order}")  # fmt: skip
                    state = "reached" if peak >= bound * (1 - 5e-3) else "never reached"
                    lines.append(
                        f"{axis} {name} limit {bound:g} {unit}: {state} on the spline (peak "
                        f"{peak:.4g}; speed factor {lam:.4g} for its curvature)"
                    )
        return lines

    def period_line(self) -> str:
        known = [p for p in self.periods if p is not None]
        if not known:
            text = "free (time-optimal for the crackle/pop limits)"
        elif max(known) - min(known) <= 1e-12 * max(known):
            text = f"P = {known[0]:.4g} s"
        else:
            text = f"P = {min(known):.4g} .. {max(known):.4g} s over {len(self.periods)} legs"
        why = {
            "file": "the file's",
            "limits": "chosen from the file's limits so that every leg reaches the limits it "
            "can reach",
            "default": "the default (the file gives no limit)",
        }[self.period_source]
        return f"period {text}: {why}"


def read_waypoints(path, **overrides) -> WaypointPlan:
    """Read and plan a waypoint file (see :func:`load_waypoints` for the format)."""
    from cosim.trajectory.path import DEFAULT_CORRIDOR, check_corridor

    path = pathlib.Path(path)
    if not path.is_file():
        raise ValueError(f"path: no waypoint file at {path}")
    suffix = path.suffix.lower()
    if suffix == ".csv":
        spec, where = _read_csv(path), _Where(path)
    elif suffix == ".toml":
        spec, text = _read_toml(path)
        where = _Where(path, text)
    else:
        raise ValueError(f"path: waypoint files are .csv or .toml, got {path.name!r}")
    spec.update(overrides)

    def choice(key: str, options: tuple[str, ...], default: str) -> str:
        value = spec.get(key, default)
        if value not in options:
            raise where.error((key,), f"{key} must be one of {', '.join(options)}, got {value!r}")
        return value

    try:
        axes = check_axes(spec.get("axes", DEFAULT_AXES))
    except ValueError as exc:
        raise where.error(("axes",), str(exc)) from None
    mode = choice("mode", MODES, "legs")
    frame = choice("frame", FRAMES, "anchor")
    yaw = choice("yaw", YAW_MODES, "shortest")
    try:
        corridor = check_corridor(spec.get("corridor", DEFAULT_CORRIDOR))
    except ValueError as exc:
        raise where.error(("corridor",), str(exc)) from None
    limits = _axis_limits(spec.get("limits"), axes, where)
    path_limits = spec.get("path_limits")
    if isinstance(path_limits, dict):
        path_limits = _limits(path_limits, where, ("path_limits",))
    from cosim.trajectory.waypoints import check_waypoints, period_from_limits

    try:
        points = check_waypoints(spec["waypoints"], axes)
    except ValueError as exc:
        raise where.error(("waypoints",), str(exc)) from None
    written = points.copy()
    geo_origin = None
    if frame == "lla":
        points, geo_origin = _geodetic_to_ned(points, axes, where, spec.get("geo_origin"))
    if yaw == "shortest" and "psi" in axes:
        i = axes.index("psi")
        points[:, i] = shortest_yaw(points[:, i])
        try:
            check_waypoints(points, axes)
        except ValueError as exc:
            raise where.error(
                ("waypoints",),
                f"once yaw turns the short way (a whole turn is no turn), {exc}; "
                "yaw = 'as_given' flies the file's numbers",
            ) from None
    period, settling = spec.get("period"), spec.get("settling_time")
    for key, value in (("period", period), ("settling_time", settling)):
        if value is not None and not (
            isinstance(value, int | float) and not isinstance(value, bool)
            and math.isfinite(value) and value > 0
        ):  # fmt: skip
            raise where.error((key,), f"{key} (s) must be a finite number > 0, got {value!r}")
    if period is not None and settling is not None:
        raise where.error(("settling_time",), "give either period or settling_time, not both")
    n_legs = len(points) - 1
    if period is not None or settling is not None:
        periods, source = [period] * n_legs, "file"
    elif limits is None and path_limits is None:
        from cosim.trajectory.waypoints import DEFAULT_PERIOD

        periods, source = [DEFAULT_PERIOD] * n_legs, "default"
    else:
        periods = period_from_limits(points, axes=axes, limits=limits, path_limits=path_limits)
        source = "limits"
    common = dict(axes=axes, limits=limits, path_limits=path_limits, settling_time=settling)
    pauses = spec.get("pauses", 0.0)
    try:
        if mode == "legs":
            from cosim.trajectory.waypoints import rest_to_rest

            traj = rest_to_rest(points, pauses=pauses, period=periods, **common)
        elif mode == "path":
            from cosim.trajectory.path import corridor_path

            traj = corridor_path(points, corridor=corridor, pauses=pauses, period=periods,
                                 **common)  # fmt: skip
        else:
            from cosim.trajectory.path import smooth_path

            if "pauses" in spec:
                raise where.error(("pauses",), "mode 'spline' does not stop: no pauses")
            if len(set(periods)) > 1:  # one profile for the whole spline: the smallest period
                periods = [min(p for p in periods if p is not None)] * n_legs
            traj = smooth_path(points, corridor=corridor, period=periods[0], **common)
    except ValueError as exc:
        from cosim.spec.locator import ScenarioError

        if isinstance(exc, ScenarioError):
            raise
        raise where.error(("corridor",) if "corridor" in str(exc) else (), str(exc)) from None
    if hasattr(traj, "legs") or isinstance(traj, Concatenation):
        legs = traj.legs if hasattr(traj, "legs") else [
            s for s in traj.segments if isinstance(s, StraightLine)
        ]  # fmt: skip
        periods = [leg.profile.period for leg in legs]
    warnings = []
    if frame == "anchor" and "z" in axes and written[0, axes.index("z")] != 0:
        warnings.append(
            f"z of the first waypoint ({written[0, axes.index('z')]:g} m) is not flown: frame "
            "'anchor' starts the mission where the vehicle is (at the take-off altitude) and "
            "flies the file's z relative to it; frame = 'ned' or 'enu' flies z from home"
        )
    if "z" not in axes and frame != "anchor":
        warnings.append(
            f"the file has no z axis: frame {frame!r} holds z at 0, i.e. at home's altitude"
        )
    if yaw == "shortest" and "psi" in axes:
        i = axes.index("psi")
        steps_written, steps_flown = np.diff(written[:, i]), np.diff(points[:, i])
        turned = [k + 1 for k in np.flatnonzero(np.abs(steps_written - steps_flown) > 1e-9)]
        if turned:
            warnings.append(
                f"yaw = 'shortest': the turn(s) to waypoint(s) {', '.join(map(str, turned))} "
                "go the short way, not as the file's numbers read (yaw = 'as_given' keeps them)"
            )
    return WaypointPlan(
        source=str(path),
        trajectory=traj,
        axes=axes,
        waypoints=points,
        mode=mode,
        corridor=corridor,
        frame=frame,
        yaw=yaw,
        limits=limits,
        path_limits=path_limits,
        periods=tuple(periods),
        period_source=source,
        warnings=tuple(warnings),
        geo_origin=geo_origin,
    )


def _geodetic_to_ned(points: np.ndarray, axes, where,
                     origin=None) -> tuple[np.ndarray, tuple[float, float]]:  # fmt: skip
    """Frame "lla" waypoints (x latitude, y longitude in deg, z altitude above home in m) as
    north, east, down (m) from ``origin`` (latitude, longitude; None: the first waypoint) in
    PX4's azimuthal equidistant projection about it (``cosim_geo_to_ned_many``); the origin
    used. (The flight plans the file again about PX4's own origin: the NED axes of two
    origins d apart differ by the meridians' convergence, (d / R) tan(latitude) rad.)"""
    from cosim._native import ffi, lib

    if "x" not in axes or "y" not in axes:
        raise where.error(("axes",), f"frame 'lla' needs the axes x (latitude) and y "
                          f"(longitude), got {', '.join(axes)}")  # fmt: skip
    ix, iy = axes.index("x"), axes.index("y")
    lat, lon = np.ascontiguousarray(points[:, ix]), np.ascontiguousarray(points[:, iy])
    if not (np.all(np.abs(lat) < 90.0) and np.all(np.abs(lon) <= 180.0)):
        raise where.error(("waypoints",), "frame 'lla': latitudes must be in (-90, 90) deg and "
                          "longitudes in [-180, 180] deg")  # fmt: skip
    lat0, lon0 = (float(lat[0]), float(lon[0])) if origin is None else map(float, origin)
    n = len(points)
    zeros = np.zeros(n)
    north, east, down = np.empty(n), np.empty(n), np.empty(n)
    buf = ffi.from_buffer
    lib.cosim_geo_to_ned_many(lat0, lon0, 0.0, buf("double[]", lat),
                              buf("double[]", lon), buf("double[]", zeros), n,
                              buf("double[]", north), buf("double[]", east),
                              buf("double[]", down))  # fmt: skip
    out = points.copy()
    out[:, ix], out[:, iy] = north, east
    if "z" in axes:
        out[:, axes.index("z")] = -points[:, axes.index("z")]  # altitude up -> down
    return out, (lat0, lon0)


def load_waypoints(path, **overrides) -> MultiAxisTrajectory:
    """Read a waypoint file into a mission (:func:`read_waypoints` keeps what the file asked
    for beside the trajectory).

    CSV: a header naming the axes (e.g. ``x,y,z,psi``), optionally a ``pause`` column (dwell in
    s at that waypoint), one waypoint per row; lines starting with ``#`` are comments; the
    defaults below for everything else.
    TOML: ``waypoints = [[x, y, z, psi], ...]`` and optionally
    ``axes`` (default x, y, z, psi);
    ``mode`` — "legs" (rest-to-rest, the default), "path" (the legs blended inside
    ``corridor``, :func:`cosim.trajectory.path.corridor_path`) or "spline" (one smooth spline,
    refused when it leaves ``corridor``);
    ``corridor`` (m, default 0.5; ``inf`` = unbounded);
    ``frame`` — :data:`FRAMES` ("anchor", the default, "ned", "enu");
    ``yaw`` — :data:`YAW_MODES` ("shortest", the default, or "as_given");
    ``period`` or ``settling_time`` (s; default: chosen from the limits so that they are
    reached, or 1 s without limits);
    ``pauses``; ``[limits]`` (velocity ... pop for every axis) or ``[limits.<axis>]`` tables,
    and a ``[path_limits]`` table (the norm of x, y, z); a limit is a number > 0 or ``inf``.
    Keyword ``overrides`` replace file keys.
    """
    return read_waypoints(path, **overrides).trajectory
