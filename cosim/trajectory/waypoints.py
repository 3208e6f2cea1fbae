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
    LIMIT_ORDER,
    TRANSLATION_AXES,
    Concatenation,
    Hold,
    MultiAxisTrajectory,
    StraightLine,
    _limits_per_axis,
    check_axes,
    check_point,
    path_norm,
    point_to_point,
    profile_limits,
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


def check_pauses(pauses, n_points: int) -> list[float]:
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


def leg_periods(period, n_legs: int) -> list[float | None]:
    """``period`` (one number, None, or one entry per leg) as one entry per leg."""
    if period is None or isinstance(period, int | float):
        return [period] * n_legs
    values = list(period)
    if len(values) != n_legs:
        raise ValueError(
            f"period must be one number or one per leg ({n_legs}), got {len(values)} entries"
        )
    return values


def plan_legs(
    points: np.ndarray,
    *,
    axes: tuple[str, ...],
    limits=None,
    path_limits=None,
    period=None,
    settling_time: float | None = None,
) -> list[StraightLine]:
    """The time-optimal rest-to-rest straight leg between each pair of consecutive points
    (``period``: one number or one per leg)."""
    periods = leg_periods(period, len(points) - 1)
    return [
        point_to_point(
            points[i],
            points[i + 1],
            axes=axes,
            limits=limits,
            path_limits=path_limits,
            period=periods[i],
            settling_time=settling_time,
        )
        for i in range(len(points) - 1)
    ]


def checked_legs(waypoints, axes, pauses, limits, path_limits, period, settling_time):
    """``(axes, points, dwells, legs)``: the arguments of a waypoint path checked, and its
    rest-to-rest legs planned (``plan_legs``); shared by ``rest_to_rest`` and
    ``cosim.trajectory.path.corridor_path``."""
    axes = check_axes(axes)
    points = check_waypoints(waypoints, axes)
    dwell = check_pauses(pauses, len(points))
    legs = plan_legs(points, axes=axes, limits=limits, path_limits=path_limits, period=period,
                     settling_time=settling_time)  # fmt: skip
    return axes, points, dwell, legs


def rest_to_rest(
    waypoints,
    *,
    axes: Sequence[str] = DEFAULT_AXES,
    limits=None,
    path_limits=None,
    period=None,
    settling_time: float | None = None,
    pauses: float | Sequence[float] = 0.0,
) -> MultiAxisTrajectory:
    """Legs from waypoint to waypoint, stopping at each.

    ``pauses``: one dwell (s) for every intermediate waypoint, or a list with one entry per
    waypoint (entry 0 = wait before the first leg, last entry = hold after arriving).
    ``limits``, ``path_limits``, ``period``, ``settling_time``: as in ``point_to_point``
    (``period`` may also hold one entry per leg).
    """
    axes, points, dwell, legs = checked_legs(waypoints, axes, pauses, limits, path_limits,
                                             period, settling_time)  # fmt: skip
    segments: list[MultiAxisTrajectory] = []
    for i in range(len(points)):
        if dwell[i] > 0:
            segments.append(Hold(points[i], dwell[i], axes))
        if i < len(legs):
            segments.append(legs[i])
    return Concatenation(segments)


# ------------------------------------------------------------------ periods and reached limits

#: the default pop period (s) when neither the file nor its limits decide it: the paper's base
#: case (P = 1 s, 16 s per leg)
DEFAULT_PERIOD = 1.0
#: the shortest period (s) the default-period search considers
PERIOD_FLOOR = 1e-3
#: a limit counts as reached when a peak is within this relative distance of it
REACHED_RTOL = 1e-6


def _leg_reference(line: StraightLine) -> tuple[np.ndarray, float]:
    """The leg's displacement and the length its profile is planned over (as
    :func:`point_to_point`: the translational length, else the largest displacement)."""
    d = line.end - line.start
    trans = [i for i, a in enumerate(line.axes) if a in TRANSLATION_AXES]
    reference = path_norm(d[trans]) if trans else 0.0
    return d, reference if reference > 0 else float(np.max(np.abs(d)))


def reached_limits(line: StraightLine, limits, path_limits) -> set[str]:
    """The limit names (velocity .. pop) whose bound on the leg's profile is met with
    equality: the binding axis (or the path norm) reaches that limit on this leg."""
    d, reference = _leg_reference(line)
    s_limits = profile_limits(d, line.axes, reference, limits, path_limits)
    peaks = line.profile.peaks()
    out = set()
    for name in LIMIT_ORDER:
        bound = getattr(s_limits, name)
        if math.isfinite(bound) and peaks[name] >= bound * (1.0 - REACHED_RTOL):
            out.add(name)
    return out


def _has_pulse_limit(line_points, axes, limits, path_limits) -> bool:
    """True when the leg's profile gets a crackle or pop bound (its free period is finite)."""
    p0, p1 = line_points
    d = p1 - p0
    trans = [i for i, a in enumerate(axes) if a in TRANSLATION_AXES]
    reference = path_norm(d[trans]) if trans else 0.0
    reference = reference if reference > 0 else float(np.max(np.abs(d)))
    s_limits = profile_limits(d, axes, reference, limits, path_limits)
    return s_limits.bounded("crackle") or s_limits.bounded("pop")


def largest_period_reaching(
    plan_at, targets: set[str], floor: float = PERIOD_FLOOR, ceiling: float = DEFAULT_PERIOD
) -> float:
    """The largest P in [floor, ceiling] whose leg ``plan_at(P)`` reaches every limit named in
    ``targets`` (``reached_of(plan_at(P))`` ⊇ targets): ``ceiling`` if it does, else a
    bisection in log P (relative width 1e-4) from ``floor``, where every target is reached."""
    if targets <= plan_at(ceiling):
        return ceiling
    lo, hi = math.log(floor), math.log(ceiling)
    while hi - lo > 1e-4:
        mid = 0.5 * (lo + hi)
        if targets <= plan_at(math.exp(mid)):
            lo = mid
        else:
            hi = mid
    return math.exp(lo)


def period_from_limits(
    points: np.ndarray,
    *,
    axes: tuple[str, ...],
    limits=None,
    path_limits=None,
    floor: float = PERIOD_FLOOR,
    ceiling: float = DEFAULT_PERIOD,
) -> list[float | None]:
    """One pop period per leg, chosen so that the limits are reached.

    A leg whose profile has a crackle or pop bound gets ``None`` (the planner's free,
    time-optimal period). Any other leg gets the largest P ≤ ``ceiling`` (the paper's 1 s) at
    which it reaches every limit it reaches at P = ``floor`` (1 ms), i.e. every limit this leg
    can reach at all: with P = 1 s every leg lasts at least 16 s, so a 10 m leg never gets near
    2 m/s; the smaller P is only as small as the limits need. A leg that reaches nothing
    (no limit, or too short for any) keeps ``ceiling``.
    """
    periods: list[float | None] = []
    for i in range(len(points) - 1):
        pair = (points[i], points[i + 1])
        if _has_pulse_limit(pair, axes, limits, path_limits):
            periods.append(None)
            continue

        def reached_at(p: float, pair=pair) -> set[str]:
            line = point_to_point(*pair, axes=axes, limits=limits, path_limits=path_limits,
                                  period=p)  # fmt: skip
            return reached_limits(line, limits, path_limits)

        targets = reached_at(floor)
        periods.append(largest_period_reaching(reached_at, targets, floor, ceiling))
    return periods


def _unit(axis: str, order: int) -> str:
    base = "rad" if axis not in TRANSLATION_AXES and axis != "path" else "m"
    return f"{base}/s" if order == 1 else f"{base}/s^{order}"


def limit_lines(
    legs: Sequence[StraightLine],
    *,
    axes: tuple[str, ...],
    limits=None,
    path_limits=None,
    period_source: str = "file",
) -> list[str]:
    """One line per finite limit: reached (its largest peak over the legs), or never reached
    and why — the legs are too short for it under the other limits at any period, or the
    period is too long (with the largest period that would reach it).

    ``period_source``: "file" (the file's period or settling time), "limits" (chosen from the
    limits by :func:`period_from_limits`) or "default" (1 s, the file has no limits).
    """
    per_axis = _limits_per_axis(limits, axes)
    trans = [i for i, a in enumerate(axes) if a in TRANSLATION_AXES]
    scopes = [(a, per_axis.get(a)) for a in axes] + [("path", path_limits)]

    def peak(line: StraightLine, scope: str, name: str) -> float:
        value = line.profile.peaks()[name]
        if scope == "path":
            return value * path_norm(line.direction[trans]) if trans else 0.0
        return value * abs(float(line.direction[axes.index(scope)]))

    lines: list[str] = []
    for scope, lim in scopes:
        if lim is None:
            continue
        for name, order in LIMIT_ORDER.items():
            bound = lim.bound(name)
            if not math.isfinite(bound):
                continue
            label = f"{'path norm' if scope == 'path' else scope} {name} limit {bound:g} "
            label += _unit(scope, order)
            best = max(peak(line, scope, name) for line in legs)
            if best >= bound * (1.0 - REACHED_RTOL):
                lines.append(f"{label}: reached")
                continue
            if best == 0.0:
                lines.append(f"{label}: never reached: no leg moves {scope}")
                continue

            def at(p: float, line: StraightLine) -> StraightLine:
                return point_to_point(line.start, line.end, axes=axes, limits=limits,
                                      path_limits=path_limits, period=p)  # fmt: skip

            floor_peaks = [peak(at(PERIOD_FLOOR, line), scope, name) for line in legs]
            top = max(floor_peaks)
            if top < bound * (1.0 - REACHED_RTOL):
                lines.append(
                    f"{label}: never reached (peak {best:.4g}) at any period: on every leg "
                    "the distance is too short for it, or another axis or limit binds first "
                    f"(at most {top:.4g} as P -> 0)"
                )
                continue
            k = int(np.argmax(floor_peaks))

            def reaches(p: float, k=k, scope=scope, name=name, bound=bound) -> set[str]:
                ok = peak(at(p, legs[k]), scope, name) >= bound * (1.0 - REACHED_RTOL)
                return {name} if ok else set()

            p_max = largest_period_reaching(reaches, {name})
            period = legs[k].profile.period
            why = {
                "file": "with the file's period",
                "default": "with the default period",
                "limits": "with the period chosen from the limits",
            }.get(period_source, "with the period")
            lines.append(
                f"{label}: never reached (peak {best:.4g}) {why} P = {period:.4g} s (a leg "
                f"lasts at least 16 P = {16 * period:.4g} s); P <= {p_max:.3g} s reaches it "
                f"on leg {k + 1}"
            )
    return lines
