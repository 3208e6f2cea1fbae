"""Waypoint missions flown as rest-to-rest legs, each leg a time-optimal synchronised move.

The vehicle stops at every waypoint (all derivatives to pop return to zero), optionally waits
there, and leaves on the straight line to the next one. Each leg is planned on its own by
:func:`cosim.trajectory.multiaxis.point_to_point`, so it is time-optimal for its limits.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from cosim.trajectory.multiaxis import (
    DEFAULT_AXES,
    Concatenation,
    Hold,
    MultiAxisTrajectory,
    check_axes,
    check_point,
    point_to_point,
)


def check_waypoints(waypoints, axes: tuple[str, ...]) -> np.ndarray:
    """``waypoints`` as an array of shape (n, n_axes), n >= 2, no two consecutive ones equal."""
    try:
        rows = [check_point(f"waypoint {i}", w, len(axes)) for i, w in enumerate(waypoints)]
    except TypeError:
        raise ValueError(f"waypoints must be a sequence of points, got {waypoints!r}") from None
    if len(rows) < 2:
        raise ValueError(f"waypoints must hold at least 2 points, got {len(rows)}")
    points = np.array(rows)
    for i in range(1, len(points)):
        if np.all(points[i] == points[i - 1]):
            raise ValueError(f"waypoints {i - 1} and {i} coincide: a leg needs a displacement")
    return points


def _pauses(pauses, n_points: int) -> list[float]:
    """Dwell (s) at each waypoint after arriving there (the first entry: before leaving)."""
    if isinstance(pauses, int | float):
        values = [0.0] + [float(pauses)] * (n_points - 2) + [0.0]
    else:
        values = [float(p) for p in pauses]
        if len(values) != n_points:
            raise ValueError(
                f"pauses must be one number or one per waypoint ({n_points}), got {len(values)}"
            )
    for i, p in enumerate(values):
        if not (math.isfinite(p) and p >= 0):
            raise ValueError(f"pauses[{i}] (s) must be a finite number >= 0, got {p!r}")
    return values


def rest_to_rest(
    waypoints,
    *,
    axes: Sequence[str] = DEFAULT_AXES,
    limits=None,
    path_limits=None,
    period: float | None = None,
    settling_time: float | None = None,
    pauses: float | Sequence[float] = 0.0,
) -> MultiAxisTrajectory:
    """Legs from waypoint to waypoint, stopping at each.

    ``pauses``: one dwell (s) for every intermediate waypoint, or a list with one entry per
    waypoint (entry 0 = wait before the first leg, last entry = hold after arriving).
    ``limits``, ``path_limits``, ``period``, ``settling_time``: as in ``point_to_point``.
    """
    axes = check_axes(axes)
    points = check_waypoints(waypoints, axes)
    dwell = _pauses(pauses, len(points))
    segments: list[MultiAxisTrajectory] = []
    for i in range(len(points)):
        if dwell[i] > 0:
            segments.append(Hold(points[i], dwell[i], axes))
        if i + 1 < len(points):
            segments.append(
                point_to_point(
                    points[i],
                    points[i + 1],
                    axes=axes,
                    limits=limits,
                    path_limits=path_limits,
                    period=period,
                    settling_time=settling_time,
                )
            )
    return Concatenation(segments)
