"""Missions for the flight stack: planner trajectories seen as (x, y, z, ψ) in the mission frame.

Any multi-axis planner trajectory can be flown (``derivatives(t)`` of shape
``(7, n_axes, *t.shape)``, ``axes``, ``duration``); axes among ``x, y, z, psi`` are used and a
missing one is held at zero. Shipped: the named missions of ``cosim.trajectory.missions``
(``cube``, scaled by ``scale``) and waypoint files (CSV or TOML) read and planned by
``cosim.trajectory.missions.read_waypoints`` — the same reader ``cosim plan --mission FILE``
uses. A mission carries the frame its coordinates are given in (``frame``: "anchor", "ned"
or "enu", see ``cosim.trajectory.missions.FRAMES``), the file's warnings, and for a file its
plan (``plan``: limits, periods, corridor), which :func:`check_lines` turns into the lines
``flightstack offboard --check-only`` prints.
"""

from __future__ import annotations

import math
import pathlib
from dataclasses import dataclass

import numpy as np

#: the axes the flight stack flies, in this order
FLIGHT_AXES = ("x", "y", "z", "psi")


@dataclass(frozen=True)
class Mission:
    """A trajectory to fly, with a name for reports."""

    name: str
    trajectory: object
    #: the frame of the coordinates: "anchor" (relative to where offboard starts, +x along
    #: the nose then; the default and the named missions'), "ned" or "enu" (from home)
    frame: str = "anchor"
    #: what the mission's file asks for that will not be flown as written (one line each)
    warnings: tuple[str, ...] = ()
    #: a waypoint file's plan (``cosim.trajectory.missions.WaypointPlan``), else None
    plan: object = None

    def __post_init__(self):
        from cosim.trajectory.missions import FRAMES

        if self.frame not in FRAMES:
            raise ValueError(f"frame must be one of {', '.join(FRAMES)}, got {self.frame!r}")
        if isinstance(self.warnings, str) or not all(isinstance(w, str) for w in self.warnings):
            raise ValueError(f"warnings must be a sequence of strings, got {self.warnings!r}")
        object.__setattr__(self, "warnings", tuple(self.warnings))
        traj = self.trajectory
        for attr in ("axes", "duration", "derivatives"):
            if not hasattr(traj, attr):
                raise ValueError(
                    f"trajectory must be a multi-axis trajectory (axes, duration, derivatives); "
                    f"{type(traj).__name__} has no {attr!r}"
                )
        axes = tuple(traj.axes)
        if not set(axes) & set(FLIGHT_AXES):
            raise ValueError(f"trajectory axes {axes} include none of {FLIGHT_AXES}")
        d = float(traj.duration)
        if not (math.isfinite(d) and d > 0):
            raise ValueError(f"trajectory duration (s) must be a finite number > 0, got {d!r}")

    @property
    def duration(self) -> float:
        return float(self.trajectory.duration)

    def derivatives(self, t) -> np.ndarray:
        """Array ``(7, 4, *shape(t))``: orders 0..6 of x, y, z, ψ (missing axes are zero)."""
        t = np.asarray(t, dtype=float)
        d = np.asarray(self.trajectory.derivatives(t), dtype=float)
        axes = tuple(self.trajectory.axes)
        out = np.zeros((7, len(FLIGHT_AXES), *t.shape))
        for j, axis in enumerate(FLIGHT_AXES):
            if axis in axes:
                out[:, j] = d[:, axes.index(axis)]
        return out

    def start(self) -> tuple[float, float, float, float]:
        p = self.derivatives(np.array([0.0]))[0, :, 0]
        return tuple(float(v) for v in p)


def available_missions() -> list[str]:
    from cosim.trajectory.missions import MISSIONS

    return sorted(MISSIONS)


def load_mission(spec: str, scale: float = 1.0, reference: str = "smooth") -> Mission:
    """A named mission (``cube``, scaled, its legs of profile ``reference``: the smooth family
    or a baseline of the same duration, see ``cosim.trajectory.missions.REFERENCES``) or a
    waypoint file path (``.csv`` / ``.toml``)."""
    if not (isinstance(scale, int | float) and math.isfinite(scale) and scale > 0):
        raise ValueError(f"scale must be a finite number > 0, got {scale!r}")
    from cosim.trajectory.missions import MISSIONS, REFERENCES, read_waypoints

    if reference not in REFERENCES:
        raise ValueError(f"reference must be one of {', '.join(REFERENCES)}, got {reference!r}")
    if spec in MISSIONS:
        name = f"{spec} (scale {scale:g})" + ("" if reference == "smooth" else f", {reference}")
        return Mission(name, MISSIONS[spec](scale=scale, reference=reference))
    path = pathlib.Path(spec)
    if path.suffix.lower() in (".csv", ".toml"):
        if scale != 1.0:
            raise ValueError("scale applies to named missions only; a waypoint file is flown as is")
        if reference != "smooth":
            raise ValueError("reference applies to named missions only")
        plan = read_waypoints(path)
        return Mission(path.stem, plan.trajectory, plan.frame, plan.warnings, plan)
    raise ValueError(
        f"mission must be one of {sorted(MISSIONS)} or a waypoint file (.csv or .toml), "
        f"got {spec!r}"
    )


#: what each frame means for the flight, in one line
FRAME_LINES = {
    "anchor": "frame anchor: the first waypoint is put where the vehicle is when offboard "
    "starts, +x along its nose then (the file flies another world direction each flight)",
    "ned": "frame ned: x north, y east, z down (m) from home, yaw clockwise from north",
    "enu": "frame enu: x east, y north, z up (m) from home, yaw counter-clockwise from east",
    "lla": "frame lla: x latitude, y longitude (deg), z altitude above home (m), yaw clockwise "
    "from north; placed through PX4's global origin, the fence checked over it once that is "
    "known (before arming)",
}


def check_lines(mission: Mission) -> list[str]:
    """What ``--check-only`` says about a mission beyond its peaks: for a waypoint file its
    frame, its period and where it came from, one line per limit of the file (reached, or
    never reached and why: the legs too short at any period, or the period too long, with the
    period that would reach it), the largest distance from the polyline of a blended or
    spline path, and the file's warnings. A named mission has none of these: []."""
    plan = mission.plan
    lines: list[str] = []
    if plan is not None:
        lines.append(FRAME_LINES[mission.frame])
        lines.append(plan.period_line())
        lines.extend(plan.limit_lines())
        if plan.mode != "legs":
            corridor = f"{plan.corridor:g} m" if math.isfinite(plan.corridor) else "unbounded"
            lines.append(
                f"mode {plan.mode}: largest distance from the waypoints' polyline "
                f"{plan.max_deviation():.3g} m (corridor {corridor})"
            )
    lines.extend(f"warning: {w}" for w in mission.warnings)
    return lines
