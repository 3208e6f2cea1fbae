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

``load_waypoints(path)`` reads a CSV or TOML waypoint file into a mission (rest-to-rest legs
or a smooth path through the waypoints).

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
from collections.abc import Callable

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


def _limits(table, where: str):
    from cosim.trajectory.smooth import Limits

    if isinstance(table, Limits):
        return table
    if not isinstance(table, dict):
        raise ValueError(f"{where} must be a table of limits, got {table!r}")
    unknown = set(table) - set(LIMIT_ORDER)
    if unknown:
        raise ValueError(f"{where}: unknown limit(s) {sorted(unknown)}; known: {list(LIMIT_ORDER)}")
    return Limits(**table)


def _read_csv(path: pathlib.Path) -> dict:
    with path.open(newline="") as f:
        rows = [r for r in csv.reader(f) if r and not r[0].lstrip().startswith("#")]
    if len(rows) < 3:
        raise ValueError(f"{path}: a waypoint CSV needs a header row and at least 2 waypoints")
    header = [h.strip() for h in rows[0]]
    axes = tuple(h for h in header if h != "pause")
    check_axes(axes)
    data = []
    for n, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise ValueError(f"{path}, row {n}: {len(row)} fields, the header has {len(header)}")
        try:
            data.append({h: float(v) for h, v in zip(header, row, strict=True)})
        except ValueError:
            raise ValueError(f"{path}, row {n}: every field must be a number, got {row}") from None
    spec = {"axes": axes, "waypoints": [[r[a] for a in axes] for r in data]}
    if "pause" in header:
        spec["pauses"] = [r["pause"] for r in data]
    return spec


def _read_toml(path: pathlib.Path) -> dict:
    try:
        spec = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"{path}: not valid TOML ({e})") from None
    known = {"mode", "axes", "waypoints", "period", "settling_time", "pauses", "limits"}
    known |= {"path_limits"}
    unknown = set(spec) - known
    if unknown:
        raise ValueError(f"{path}: unknown key(s) {sorted(unknown)}; known: {sorted(known)}")
    if "waypoints" not in spec:
        raise ValueError(f"{path}: missing 'waypoints' (a list of points, one number per axis)")
    return spec


def load_waypoints(path, **overrides) -> MultiAxisTrajectory:
    """Read a waypoint file into a mission.

    CSV: a header naming the axes (e.g. ``x,y,z,psi``), optionally a ``pause`` column (dwell in
    s at that waypoint), one waypoint per row; lines starting with ``#`` are comments.
    TOML: ``waypoints = [[x, y, z, psi], ...]`` and optionally ``axes``, ``mode`` ("legs" —
    rest-to-rest, the default — or "path" — smooth through the waypoints), ``period`` or
    ``settling_time`` (s; default period 1 s), ``pauses``, ``[limits.<axis>]`` tables and a
    ``[path_limits]`` table with keys velocity ... pop. Keyword ``overrides`` replace file keys.
    """
    path = pathlib.Path(path)
    if not path.is_file():
        raise ValueError(f"path: no waypoint file at {path}")
    suffix = path.suffix.lower()
    if suffix == ".csv":
        spec = _read_csv(path)
    elif suffix == ".toml":
        spec = _read_toml(path)
    else:
        raise ValueError(f"path: waypoint files are .csv or .toml, got {path.name!r}")
    spec.update(overrides)
    axes = check_axes(spec.get("axes", DEFAULT_AXES))
    mode = spec.get("mode", "legs")
    limits = spec.get("limits")
    if isinstance(limits, dict):
        limits = {a: _limits(v, f"limits.{a}") for a, v in limits.items()}
    path_limits = spec.get("path_limits")
    if isinstance(path_limits, dict):
        path_limits = _limits(path_limits, "path_limits")
    period, settling = spec.get("period"), spec.get("settling_time")
    if period is None and settling is None:
        period = 1.0
    common = dict(
        axes=axes,
        limits=limits,
        path_limits=path_limits,
        period=period,
        settling_time=settling,
    )
    if mode == "legs":
        from cosim.trajectory.waypoints import rest_to_rest

        return rest_to_rest(spec["waypoints"], pauses=spec.get("pauses", 0.0), **common)
    if mode == "path":
        from cosim.trajectory.path import smooth_path

        return smooth_path(spec["waypoints"], **common)
    raise ValueError(f"mode must be 'legs' or 'path', got {mode!r}")
