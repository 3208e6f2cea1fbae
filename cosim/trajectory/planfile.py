"""Plans as text: what the trajectory FMU plays when its ``plan`` parameter is given.

:func:`plan_text` writes a planned trajectory in the plan format 1 that the FMU reads
(``fmus/trajectory/plan.c``, which documents it) — every number in ``%.17g``, so the FMU
evaluates exactly the doubles the Python planner made and its outputs are bit for bit those
of :meth:`~cosim.trajectory.multiaxis.MultiAxisTrajectory.columns_at`::

    cosim-plan 1
    axes x y z psi
    sequence 4
    line start 0 0 0 0 end 64 64 64 6.2831853071795862 distance 64 period 1 gain 1 widths 1 2 4 8
    hold duration 1 at 64 64 64 6.2831853071795862
    ...

What a plan holds: straight lines over a member of the smooth family (any period, gain and 2..4
widths: suppressed frequencies, target durations, a period from a settling time or free,
reduced families), optionally ZV/ZVD-shaped (each shaper an impulse train, innermost first),
and holds; one such segment, or a sequence (missions, waypoint legs). Not a plan: a smooth
path through waypoints (its geometry is a spline, not lines) and the classical baselines.

:func:`move_from_parameters` plans the trajectory FMU's point-to-point move from the FMU's own
parameter names, plus what only the Python planner does (``settling_time``, ``duration``,
``suppress``, a free period ``period = 0``): ``cosim plan --move KEY=VALUE ... --plan-out``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

from .family import SmoothProfile
from .limits import LIMIT_NAMES, Limits
from .multiaxis import (
    DEFAULT_AXES,
    Concatenation,
    Hold,
    MultiAxisTrajectory,
    StraightLine,
    point_to_point,
)
from .profile import Profile

#: the plan format written here and read by the trajectory FMU (its ``plan_format`` constant)
PLAN_FORMAT = 1
#: the axes of the trajectory FMU
FMU_AXES = DEFAULT_AXES


def _num(x: float) -> str:
    return format(float(x), ".17g")  # C printf %.17g: the double exactly


def _nums(values) -> str:
    return " ".join(_num(v) for v in values)


def _profile_words(profile: Profile) -> str:
    """``distance .. widths .. [shaper ..]`` of a smooth (optionally shaped) profile."""
    from .shaping import ShapedProfile

    shapers = []
    base = profile
    while isinstance(base, ShapedProfile):
        shapers.append(base.shaper)
        base = base.base
    if not isinstance(base, SmoothProfile):
        raise ValueError(
            f"plan: only members of the smooth family (optionally ZV/ZVD-shaped) can be "
            f"written as a plan; got a {type(base).__name__}"
        )
    if len(shapers) > 4 or any(len(s.amplitudes) > 3 for s in shapers):
        raise ValueError("plan: at most 4 shapers of at most 3 impulses each")
    words = (
        f"distance {_num(base.distance)} period {_num(base.period)} gain {_num(base.gain)} "
        f"widths {_nums(base.widths)}"
    )
    for shaper in reversed(shapers):  # innermost first
        pairs = [v for a, t in zip(shaper.amplitudes, shaper.times, strict=True) for v in (a, t)]
        words += f" shaper {_nums(pairs)}"
    return words


def _segment_line(seg: MultiAxisTrajectory) -> str:
    if isinstance(seg, StraightLine):
        return f"line start {_nums(seg.start)} end {_nums(seg.end)} {_profile_words(seg.profile)}"
    if isinstance(seg, Hold):
        return f"hold duration {_num(seg.duration)} at {_nums(seg.start)}"
    raise ValueError(
        f"plan: a {type(seg).__name__} cannot be written as a plan (format {PLAN_FORMAT} holds "
        "straight lines and holds; a smooth path through waypoints is a spline: use legs)"
    )


def plan_text(trajectory, *, axis: str = "x", comment: str = "") -> str:
    """The plan text of ``trajectory``: a multi-axis trajectory (a line, a hold or a
    sequence of them), or a 1-D :class:`Profile`, written as a line from 0 to its distance
    along ``axis``. ``comment`` lines are written after the header (prefixed ``#``)."""
    if isinstance(trajectory, Profile):
        d = float(trajectory.distance)
        trajectory = StraightLine([0.0], [d], trajectory, (axis,))
    if not isinstance(trajectory, MultiAxisTrajectory):
        raise ValueError(f"plan: expected a trajectory or a profile, got {type(trajectory)!r}")
    lines = [f"cosim-plan {PLAN_FORMAT}"]
    lines += [f"# {text}" for text in comment.splitlines()]
    lines.append("axes " + " ".join(trajectory.axes))
    if isinstance(trajectory, Concatenation):
        lines.append(f"sequence {len(trajectory.segments)}")
        lines += [_segment_line(seg) for seg in trajectory.segments]
    else:
        lines.append(_segment_line(trajectory))
    return "\n".join(lines) + "\n"


def write_plan(path, trajectory, **kwargs) -> str:
    """Write :func:`plan_text` to ``path``; returns the text."""
    text = plan_text(trajectory, **kwargs)
    with open(path, "w", encoding="utf-8", newline="\n") as f:
        f.write(text)
    return text


# ---------------------------------------------------------------------- FMU parameters

#: the keys of :func:`move_from_parameters`: the trajectory FMU's move parameters plus the
#: Python planner's own
MOVE_KEYS = (
    *(f"{k}_{a}" for a in FMU_AXES for k in ("start", "distance")),
    *(f"{n}_limit_{a}" for a in FMU_AXES for n in LIMIT_NAMES),
    *(f"path_{n}_limit" for n in LIMIT_NAMES),
    "period",
    "settling_time",
    "duration",
    "suppress",
    "suppress_zeta",
    "suppress_band",
    "suppress_residual",
)


def _finite(name: str, value, *, low: float | None = None) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = math.nan
    if not math.isfinite(v) or (low is not None and v < low):
        bound = "" if low is None else f" >= {low:g}"
        raise ValueError(f"{name} must be a finite number{bound}, got {value!r}")
    return v


def move_from_parameters(values: Mapping[str, object]) -> MultiAxisTrajectory:
    """The trajectory FMU's point-to-point move for ``values`` (its parameter names; limits
    0 = none; ``period`` 1 s by default, 0 = free), with the planner's ``settling_time``,
    ``duration`` (s, 0 = fastest) and ``suppress`` (rad/s, one number or a sequence; an item may
    be a mode table with the keys of cosim.trajectory.suppression.Mode; ``suppress_zeta``,
    ``suppress_band`` and ``suppress_residual`` give every frequency a damping ratio, a band
    and a residual target, 0 = none)."""
    unknown = sorted(set(values) - set(MOVE_KEYS))
    if unknown:
        raise ValueError(f"unknown move parameter(s) {unknown}; known: {', '.join(MOVE_KEYS)}")
    start = [_finite(f"start_{a}", values.get(f"start_{a}", 0.0)) for a in FMU_AXES]
    dist = [_finite(f"distance_{a}", values.get(f"distance_{a}", 0.0)) for a in FMU_AXES]
    end = [s + d for s, d in zip(start, dist, strict=True)]
    if all(d == 0.0 for d in dist):
        return Hold(start, 0.0, FMU_AXES)

    def limits(fmt: str) -> Limits:
        out = {}
        for n in LIMIT_NAMES:
            v = _finite(fmt.format(n), values.get(fmt.format(n), 0.0), low=0.0)
            out[n] = v if v > 0 else None
        return Limits(**out)

    path = limits("path_{}_limit")
    settling = _finite("settling_time", values.get("settling_time", 0.0), low=0.0) or None
    period = _finite("period", values.get("period", 0.0 if settling else 1.0), low=0.0) or None
    duration = _finite("duration", values.get("duration", 0.0), low=0.0) or None
    suppress = values.get("suppress", ())
    if not isinstance(suppress, Sequence) or isinstance(suppress, str):
        suppress = (suppress,)
    # numbers (rad/s, 0 = none) or mode tables {omega, zeta, band, residual} (suppression.Mode);
    # suppress_zeta / _band / _residual apply to every number (residual 0 = none, inf allowed)
    robust = {k: _finite(f"suppress_{k}", values[f"suppress_{k}"], low=0.0)
              for k in ("zeta", "band") if values.get(f"suppress_{k}", 0.0) != 0.0}  # fmt: skip
    if values.get("suppress_residual", 0.0) != 0.0:
        r = values["suppress_residual"]
        if isinstance(r, bool) or not isinstance(r, (int, float)) or not r > 0:
            raise ValueError(f"suppress_residual must be a number > 0 (or inf), got {r!r}")
        robust["residual"] = float(r)
    suppress = tuple(w if isinstance(w, Mapping) else _finite("suppress", w, low=0.0)
                     for w in suppress)  # fmt: skip
    suppress = tuple({"omega": w, **robust} if robust and not isinstance(w, Mapping) and w > 0
                     else w for w in suppress)  # fmt: skip
    return point_to_point(
        start,
        end,
        axes=FMU_AXES,
        limits={a: limits("{}_limit_" + a) for a in FMU_AXES},
        path_limits=path if any(v is not None for v in path.as_dict().values()) else None,
        period=period,
        settling_time=settling,
        duration=duration,
        suppress=tuple(w for w in suppress if isinstance(w, Mapping) or w > 0),
    )
