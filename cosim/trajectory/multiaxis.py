"""Multi-axis trajectories: x, y, z and yaw ψ moved together by one 1-D profile.

A point-to-point move in N dimensions runs one rest-to-rest 1-D profile s(t) along the straight
line from ``start`` to ``end``: axis i is ``start_i + d_i · s(t)/S`` (d = end − start, S the
profile's distance), so every axis starts and stops at the same instants and every derivative
of every axis is the profile's derivative times the constant d_i/S. Limits may be given per
axis and/or on the Euclidean norm of the translational part (x, y, z): each becomes a limit on
s, and the tightest one — the slowest axis — sets the profile.

Every trajectory here has ``axes``, ``duration`` and ``derivatives(t)`` of shape
``(7, n_axes, *t.shape)`` (order, axis, time), holds its start point before 0 and its end point
after ``duration``. Columns are named per axis ``a``: ``a, va, aa, ja, sa, ca, pa``.

The line ``start + d · s(t)`` and the sequencing of segments are evaluated by
``fmus/trajectory/motion.c`` (the code the trajectory FMU runs): a line over a smooth profile
and a sequence of such lines and holds entirely in C, a line over another profile (a classical
baseline, a shaped command) with that profile's derivatives handed to the C line.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from bisect import bisect_right
from collections.abc import Mapping, Sequence

import numpy as np

from cosim._native import ffi, lib
from cosim.trajectory.profile import DERIVATIVE_NAMES, Profile, sample_times

#: the axes of a multirotor's flat outputs
DEFAULT_AXES = ("x", "y", "z", "psi")
#: axes whose displacement is a length (the path norm is taken over these)
TRANSLATION_AXES = ("x", "y", "z")
#: column prefixes by derivative order: position, velocity, acceleration, jerk, snap, crackle, pop
DERIVATIVE_PREFIXES = ("", "v", "a", "j", "s", "c", "p")
LIMIT_ORDER = {"velocity": 1, "acceleration": 2, "jerk": 3, "snap": 4, "crackle": 5, "pop": 6}


def column_names(axes: Sequence[str]) -> list[str]:
    """Axis-major column names: ``x, vx, ax, jx, sx, cx, px, y, vy, ...``."""
    return [prefix + axis for axis in check_axes(axes) for prefix in DERIVATIVE_PREFIXES]


def check_axes(axes: Sequence[str]) -> tuple[str, ...]:
    if isinstance(axes, str):
        raise ValueError(f"axes must be a sequence of axis names, got the string {axes!r}")
    axes = tuple(axes)
    if not axes or not all(isinstance(a, str) and a.isidentifier() for a in axes):
        raise ValueError(f"axes must be a non-empty sequence of identifiers, got {axes!r}")
    if len(set(axes)) != len(axes):
        raise ValueError(f"axes must be distinct, got {axes!r}")
    return axes


def check_point(name: str, point, n_axes: int) -> np.ndarray:
    try:
        p = np.asarray(point, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be {n_axes} finite numbers, got {point!r}") from None
    if p.shape != (n_axes,) or not np.all(np.isfinite(p)):
        raise ValueError(f"{name} must be {n_axes} finite numbers (one per axis), got {point!r}")
    return p


class MultiAxisTrajectory(ABC):
    """Positions and derivatives 1..6 of several synchronised axes."""

    axes: tuple[str, ...]
    duration: float
    start: np.ndarray
    end: np.ndarray

    @abstractmethod
    def derivatives(self, t) -> np.ndarray:
        """Array of shape ``(7, n_axes, *shape(t))``: order, axis, time."""

    def column_names(self) -> list[str]:
        return column_names(self.axes)

    def columns_at(self, t: float) -> list[float]:
        """All derivatives at one time ``t`` [s] as plain floats, in ``column_names()`` order
        (axis-major: x, vx, ..., px, y, ...). Equal to ``derivatives(t)`` (to rounding);
        subclasses evaluate it without arrays where they can."""
        return self.derivatives(np.asarray(float(t))).T.ravel().tolist()

    def sample(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Times ``0, dt, ..., duration`` (last inclusive) and ``derivatives`` there.

        ``d.transpose(1, 0, 2).reshape(7 * n_axes, -1)`` orders the rows as ``column_names()``.
        """
        t = sample_times(self.duration, dt)
        return t, self.derivatives(t)

    def table(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """``(t, rows)``, rows of shape ``(len(t), 7 * n_axes)`` in ``column_names()`` order."""
        t, d = self.sample(dt)
        return t, d.transpose(1, 0, 2).reshape(7 * len(self.axes), -1).T

    def write_csv(self, path, dt: float) -> None:
        """CSV with a header ``t, x, vx, ...`` and one row per sample."""
        t, rows = self.table(dt)
        header = ",".join(["t", *self.column_names()])
        np.savetxt(path, np.column_stack([t, rows]), delimiter=",", header=header, comments="")

    def peaks(self, samples: int = 20001) -> dict[str, dict[str, float]]:
        """Per axis, the sampled maxima of |derivative| of orders 1..6."""
        t = np.linspace(0.0, self.duration, samples)
        d = np.abs(self.derivatives(t))
        return {
            axis: {DERIVATIVE_NAMES[k]: float(d[k, i].max()) for k in range(1, 7)}
            for i, axis in enumerate(self.axes)
        }


class Hold(MultiAxisTrajectory):
    """At rest at ``point`` for ``duration`` seconds (a pause between moves)."""

    def __init__(self, point, duration: float, axes: Sequence[str] = DEFAULT_AXES):
        self.axes = check_axes(axes)
        self.start = check_point("point", point, len(self.axes))
        self.end = self.start
        d = float(duration)
        if not (math.isfinite(d) and d >= 0):
            raise ValueError(
                f"duration (s) of a hold must be a finite number >= 0, got {duration!r}"
            )
        self.duration = d

    def derivatives(self, t) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        out = np.zeros((7, len(self.axes), *t.shape))
        out[0] = self.start.reshape((-1,) + (1,) * t.ndim)
        return out

    def columns_at(self, t: float) -> list[float]:
        cols = self.__dict__.get("_rest")
        if cols is None:
            zeros = (0.0,) * 6
            cols = self._rest = tuple(v for p in self.start.tolist() for v in (p, *zeros))
        return list(cols)


class StraightLine(MultiAxisTrajectory):
    """``start + (end − start) · s(t)/S``: all axes driven by one profile, ending together."""

    def __init__(self, start, end, profile: Profile, axes: Sequence[str] = DEFAULT_AXES):
        self.axes = check_axes(axes)
        self.start = check_point("start", start, len(self.axes))
        self.end = check_point("end", end, len(self.axes))
        if not isinstance(profile, Profile):
            raise ValueError(f"profile must be a Profile, got {type(profile).__name__}")
        if profile.distance == 0:
            raise ValueError("profile.distance must be non-zero to parametrise a line")
        self.profile = profile
        self.duration = float(profile.duration)
        #: displacement per unit of the profile's coordinate
        self.direction = (self.end - self.start) / float(profile.distance)
        if len(self.axes) > lib.TRAJ_MAX_AXES:
            raise ValueError(f"axes: at most {lib.TRAJ_MAX_AXES} axes, got {len(self.axes)}")
        self._seg = _segment(self)
        self._cols = ffi.new("double[]", 7 * len(self.axes))

    def derivatives(self, t) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        flat = np.ascontiguousarray(t.reshape(-1))
        n, na = flat.size, len(self.axes)
        out = np.empty((7, na, n))
        buf = ffi.from_buffer
        if self._seg.profile != ffi.NULL:  # a smooth profile: the whole line in C
            lib.traj_segment_eval_many(self._seg, na, buf("double[]", flat), n,
                                       buf("double[]", out), n)  # fmt: skip
        else:
            s = np.ascontiguousarray(self.profile.derivatives(flat).reshape(7, n))
            lib.traj_line_apply(self._seg, na, buf("double[]", s), n, n, buf("double[]", out), n)
        return out.reshape((7, na, *t.shape))

    def columns_at(self, t: float) -> list[float]:
        cols = self._cols
        if self._seg.profile != ffi.NULL:
            lib.traj_segment_columns(self._seg, len(self.axes), float(t), cols)
        else:
            evaluate = getattr(self.profile, "evaluate", None)
            s = evaluate(t) if evaluate is not None else self.profile.derivatives(float(t))
            lib.traj_line_columns(self._seg, len(self.axes), [float(v) for v in s], cols)
        return ffi.unpack(cols, 7 * len(self.axes))


class Concatenation(MultiAxisTrajectory):
    """Segments one after another; each starts where the previous one ends (checked)."""

    def __init__(self, segments: Sequence[MultiAxisTrajectory]):
        segments = list(segments)
        if not segments:
            raise ValueError("segments must contain at least one trajectory")
        axes = segments[0].axes
        for i, (a, b) in enumerate(zip(segments, segments[1:], strict=False)):
            if b.axes != axes:
                raise ValueError(f"segment {i + 1} has axes {b.axes}, expected {axes}")
            scale = 1.0 + float(np.max(np.abs(a.end)))
            if np.max(np.abs(a.end - b.start)) > 1e-9 * scale:
                raise ValueError(
                    f"segment {i + 1} starts at {b.start.tolist()} but segment {i} ends at "
                    f"{a.end.tolist()}"
                )
        self.segments = segments
        self.axes = axes
        self.start = segments[0].start
        self.end = segments[-1].end
        self.starts = np.concatenate(([0.0], np.cumsum([s.duration for s in segments])))
        self.duration = float(self.starts[-1])
        self._motion = _motion(self)

    def derivatives(self, t) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        if self._motion is not None:  # lines over smooth profiles and holds: all in C
            flat = np.ascontiguousarray(t.reshape(-1))
            out = np.empty((7, len(self.axes), flat.size))
            lib.traj_motion_eval_many(self._motion[0], ffi.from_buffer("double[]", flat),
                                      flat.size, ffi.from_buffer("double[]", out))  # fmt: skip
            return out.reshape((7, len(self.axes), *t.shape))
        flat = t.ravel()
        out = np.zeros((7, len(self.axes), flat.size))
        out[0] = self.start[:, None]
        index = np.searchsorted(self.starts[1:], flat, side="right")  # segment holding each t
        index = np.minimum(index, len(self.segments) - 1)
        for k, seg in enumerate(self.segments):
            mask = index == k
            if np.any(mask):
                out[:, :, mask] = seg.derivatives(flat[mask] - self.starts[k])
        out[0, :, flat < 0] = self.start
        out[:, :, flat >= self.duration] = 0.0
        out[0, :, flat >= self.duration] = self.end
        return out.reshape((7, len(self.axes), *t.shape))

    def columns_at(self, t: float) -> list[float]:
        t = float(t)
        if self._motion is not None:
            motion, cols = self._motion[0], self._motion[1]
            lib.traj_motion_columns(motion, t, cols)
            return ffi.unpack(cols, 7 * len(self.axes))
        if t >= self.duration:
            return self._rest_columns(self.end)
        ends = self.__dict__.get("_ends")
        if ends is None:
            ends = self.starts[1:].tolist()
            self._ends = ends
            self._offsets = self.starts.tolist()
        k = bisect_right(ends, t)
        last = len(self.segments) - 1
        if k > last:
            k = last
        cols = self.segments[k].columns_at(t - self._offsets[k])
        if t < 0.0:
            cols[0::7] = self.start.tolist()
        return cols

    def _rest_columns(self, point: np.ndarray) -> list[float]:
        zeros = (0.0,) * 6
        return [v for p in point.tolist() for v in (p, *zeros)]


def _segment(line: StraightLine):
    """The C ``traj_segment`` of a line (its profile's C evaluator when it is a smooth
    profile, else none: the caller hands the profile's derivatives to C)."""
    seg = ffi.new("traj_segment *")
    seg.kind = lib.TRAJ_LINE
    seg.duration = line.duration
    for i, (p, e, d) in enumerate(zip(line.start.tolist(), line.end.tolist(),
                                      line.direction.tolist(), strict=True)):  # fmt: skip
        seg.start[i], seg.end[i], seg.direction[i] = p, e, d
    c_profile = getattr(line.profile, "_profile", None)
    seg.profile = c_profile() if c_profile is not None else ffi.NULL
    return seg


def _motion(concatenation: Concatenation):
    """The C ``traj_motion`` of a sequence of lines over smooth profiles and holds, or None
    when a segment is anything else (then Python sequences the segments)."""
    segments = concatenation.segments
    na = len(concatenation.axes)
    if na > lib.TRAJ_MAX_AXES:
        return None
    table = ffi.new("traj_segment[]", len(segments))
    for k, seg in enumerate(segments):
        if isinstance(seg, StraightLine) and seg._seg.profile != ffi.NULL:
            table[k] = seg._seg[0]
        elif isinstance(seg, Hold):
            table[k].kind = lib.TRAJ_HOLD
            table[k].duration = seg.duration
            for i, p in enumerate(seg.start.tolist()):
                table[k].start[i] = table[k].end[i] = p
        else:
            return None
    offsets = ffi.new("double[]", len(segments) + 1)
    motion = ffi.new("traj_motion *")
    msg = ffi.new("char[256]")
    if lib.traj_motion_init(motion, na, len(segments), table, offsets, msg, 256):
        raise ValueError(ffi.string(msg).decode())
    # the C offsets are the running sum of the durations, as self.starts (np.cumsum)
    keep = [seg for seg in segments if isinstance(seg, StraightLine)]
    return motion, ffi.new("double[]", 7 * na), table, offsets, keep


def path_norm(values) -> float:
    """The Euclidean norm of a displacement (math.hypot's correctly rounded algorithm, in C:
    ``cosim_norm``, which the trajectory FMU plans with; numpy's norm rounds differently on
    different machines)."""
    values = [float(v) for v in values]
    if len(values) > lib.COSIM_NORM_MAX:
        raise ValueError(f"path_norm: at most {lib.COSIM_NORM_MAX} values, got {len(values)}")
    return lib.cosim_norm(len(values), values)


def _limits_per_axis(limits, axes: tuple[str, ...]) -> dict[str, object]:
    if limits is None:
        return {}
    if isinstance(limits, Mapping):
        unknown = set(limits) - set(axes)
        if unknown:
            raise ValueError(f"limits given for unknown axes {sorted(unknown)}; axes are {axes}")
        return dict(limits)
    return {a: limits for a in axes}


def profile_limits(displacement: np.ndarray, axes, reference: float, limits, path_limits):
    """Limits on s (planned over ``reference``) so that every axis and the path norm comply.

    Axis i moves d_i · s/reference, so its order-k derivative limit L bounds s^(k) by
    L · reference/|d_i|; the translational norm moves ‖d_xyz‖ · s/reference.
    """
    from cosim.trajectory.smooth import Limits

    axes = tuple(axes)
    per_axis = _limits_per_axis(limits, axes)
    bound = {name: math.inf for name in LIMIT_ORDER}
    for i, axis in enumerate(axes):
        lim = per_axis.get(axis)
        if lim is None or displacement[i] == 0:
            continue
        for name in LIMIT_ORDER:
            value = getattr(lim, name)
            if value is not None:
                bound[name] = min(bound[name], value * reference / abs(displacement[i]))
    trans = [i for i, a in enumerate(axes) if a in TRANSLATION_AXES]
    norm = path_norm(displacement[trans]) if trans else 0.0
    if path_limits is not None and norm > 0:
        for name in LIMIT_ORDER:
            value = getattr(path_limits, name)
            if value is not None:
                bound[name] = min(bound[name], value * reference / norm)
    return Limits(**{k: (None if math.isinf(v) else v) for k, v in bound.items()})


def point_to_point(
    start,
    end,
    *,
    axes: Sequence[str] = DEFAULT_AXES,
    limits=None,
    path_limits=None,
    period: float | None = None,
    settling_time: float | None = None,
    duration: float | None = None,
    suppress=(),
) -> StraightLine:
    """Time-optimal synchronised straight move from ``start`` to ``end``.

    ``limits``: one ``Limits`` for every axis, or a mapping axis -> ``Limits`` (units of that
    axis: m or rad per s^k). ``path_limits``: ``Limits`` on the Euclidean norm of the (x, y, z)
    derivatives. ``period``, ``settling_time``, ``duration`` and ``suppress`` go to the 1-D
    planner unchanged. The profile is planned over the translational length (or, for a pure
    rotation, the largest displacement), so its numbers read in metres.
    """
    from cosim.trajectory.smooth import plan

    axes = check_axes(axes)
    p0 = check_point("start", start, len(axes))
    p1 = check_point("end", end, len(axes))
    d = p1 - p0
    trans = [i for i, a in enumerate(axes) if a in TRANSLATION_AXES]
    reference = path_norm(d[trans]) if trans else 0.0
    if reference == 0.0:
        reference = float(np.max(np.abs(d)))
    if reference == 0.0:
        raise ValueError("start and end coincide: a point-to-point move needs a displacement")
    s_limits = profile_limits(d, axes, reference, limits, path_limits)
    profile = plan(
        reference,
        s_limits,
        period=period,
        settling_time=settling_time,
        duration=duration,
        suppress=suppress,
    )
    return StraightLine(p0, p1, profile, axes)
