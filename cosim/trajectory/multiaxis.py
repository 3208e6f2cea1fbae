"""Multi-axis trajectories: x, y, z and yaw ψ moved together, on a straight line or per axis.

Two ways to synchronise a point-to-point move from ``start`` to ``end`` (``point_to_point``'s
``sync``):

- ``"line"`` (the default): one rest-to-rest 1-D profile s(t) along the straight line: axis i is
  ``start_i + d_i · s(t)/S`` (d = end − start, S the profile's distance), so every derivative of
  every axis is the profile's derivative times the constant d_i/S. Limits may be given per axis
  and/or on the Euclidean norm of the translational part (x, y, z): each becomes a limit on s,
  and the tightest one sets the profile. The path is the straight segment.
- ``"time"``: each axis its own 1-D profile within its own limits; the slowest axis alone sets
  the duration T and every other axis is planned to last exactly T (``plan(duration=T)``), so
  all axes start and arrive together (Ruckig's time synchronisation). The path between is not
  straight in general, and without ``suppress`` the move is never longer than the straight
  line's (the line's motion of each axis, at the line's period, is a member within that axis's
  limits; tested). Path (norm) limits are applied per axis as
  ``L·|d_i|/‖d‖``, which bounds the norm by L exactly (Σ (L d_i/‖d‖)² = L²) and conservatively.

Asymmetric limits (:class:`~cosim.trajectory.limits.AsymmetricLimits`: a descent slower than a
climb) apply on the side each axis moves. ``minimum_duration`` stretches a move that would be
shorter (every axis then lasts exactly that long).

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
        """Per axis, the maxima of |derivative| of orders 1..6.

        Lines over smooth profiles, holds, their sequences and time-synchronised moves override
        this with the closed-form peaks (exact; ``samples`` ignored). This generic version
        samples ``samples`` points and refines within one sample step of each sampled maximum
        (401 points): exact to the refinement's resolution when the sample step resolves the
        fastest feature (a quarter of the family's period P), otherwise a lower bound.
        """
        if isinstance(samples, bool) or not isinstance(samples, int) or samples < 2:
            raise ValueError(f"samples must be an integer >= 2, got {samples!r}")
        t = np.linspace(0.0, self.duration, samples)
        d = np.abs(self.derivatives(t))
        step = self.duration / (samples - 1)
        out = {}
        for i, axis in enumerate(self.axes):
            out[axis] = {}
            for k in range(1, 7):
                j = int(np.argmax(d[k, i]))
                tt = np.linspace(max(0.0, t[j] - step), min(self.duration, t[j] + step), 401)
                refined = float(np.abs(self.derivatives(tt)[k, i]).max())
                out[axis][DERIVATIVE_NAMES[k]] = max(float(d[k, i, j]), refined)
        return out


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

    def peaks(self, samples: int = 0) -> dict[str, dict[str, float]]:
        """At rest: every derivative is 0 (``samples`` ignored)."""
        return {axis: dict.fromkeys(DERIVATIVE_NAMES[1:], 0.0) for axis in self.axes}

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
        # the C columns come back by value (or into this call's own buffer): thread-safe
        n = 7 * len(self.axes)
        if self._seg.profile != ffi.NULL:
            return ffi.unpack(lib.traj_segment_columns_at(self._seg, n // 7, float(t)).v, n)
        evaluate = getattr(self.profile, "evaluate", None)
        s = evaluate(t) if evaluate is not None else self.profile.derivatives(float(t))
        cols = ffi.new("double[]", n)
        lib.traj_line_columns(self._seg, len(self.axes), [float(v) for v in s], cols)
        return ffi.unpack(cols, n)

    def peaks(self, samples: int = 20001) -> dict[str, dict[str, float]]:
        """Per axis, |d_i/S| times the profile's peaks: exact for a smooth profile (its closed
        form), else the profile's own ``peaks(samples)``."""
        return _scaled_peaks(self.axes, self.profile, np.abs(self.direction), samples)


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
        if self._motion is not None:  # by value from C: thread-safe
            return ffi.unpack(lib.traj_motion_columns_at(self._motion[0], t).v, 7 * len(self.axes))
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

    def peaks(self, samples: int = 20001) -> dict[str, dict[str, float]]:
        """The largest of the segments' peaks, per axis and order (each segment at rest at its
        ends, so nothing happens at a junction that a segment does not contain)."""
        out = {axis: dict.fromkeys(DERIVATIVE_NAMES[1:], 0.0) for axis in self.axes}
        for seg in self.segments:
            for axis, values in seg.peaks(samples).items():
                for name, v in values.items():
                    out[axis][name] = max(out[axis][name], v)
        return out


class TimeSynchronised(MultiAxisTrajectory):
    """Each axis driven by its own rest-to-rest profile, all of one duration: the axes start and
    arrive together, each within its own limits (``point_to_point(sync="time")``).

    ``profiles[i]`` moves axis i by ``end_i − start_i`` (None for an axis that does not move);
    the durations must agree (to 1e-9 relative).
    """

    def __init__(self, start, end, profiles: Sequence[Profile | None], axes=DEFAULT_AXES):
        self.axes = check_axes(axes)
        self.start = check_point("start", start, len(self.axes))
        self.end = check_point("end", end, len(self.axes))
        profiles = list(profiles)
        if len(profiles) != len(self.axes):
            raise ValueError(f"profiles: one per axis ({len(self.axes)}), got {len(profiles)}")
        d = self.end - self.start
        durations = []
        for axis, di, prof in zip(self.axes, d.tolist(), profiles, strict=True):
            if prof is None:
                if di != 0.0:
                    raise ValueError(f"profiles: axis {axis} moves by {di!r} but has no profile")
                continue
            if not isinstance(prof, Profile):
                raise ValueError(
                    f"profiles: axis {axis} needs a Profile, got {type(prof).__name__}"
                )
            if abs(prof.distance - di) > 1e-9 * max(1.0, abs(di)):
                raise ValueError(
                    f"profiles: axis {axis} moves by {di!r}, its profile by {prof.distance!r}"
                )
            durations.append(float(prof.duration))
        if not durations:
            raise ValueError("start and end coincide: a point-to-point move needs a displacement")
        self.duration = max(durations)
        if min(durations) < self.duration * (1 - 1e-9):
            raise ValueError(
                f"profiles must share one duration (time synchronisation), got {durations}"
            )
        self.profiles = profiles

    def derivatives(self, t) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        out = np.zeros((7, len(self.axes), *t.shape))
        for i, prof in enumerate(self.profiles):
            if prof is not None:
                out[:, i] = prof.derivatives(t)
            out[0, i] += self.start[i]
        return out

    def columns_at(self, t: float) -> list[float]:
        t = float(t)
        cols: list[float] = []
        for p0, prof in zip(self.start.tolist(), self.profiles, strict=True):
            if prof is None:
                cols += (p0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
                continue
            evaluate = getattr(prof, "evaluate", None)
            s = evaluate(t) if evaluate is not None else prof.derivatives(t).tolist()
            cols += (p0 + s[0], *s[1:])
        return cols

    def peaks(self, samples: int = 20001) -> dict[str, dict[str, float]]:
        """Per axis, its profile's peaks (closed form for a smooth profile)."""
        out = {}
        for axis, prof in zip(self.axes, self.profiles, strict=True):
            if prof is None:
                out[axis] = dict.fromkeys(DERIVATIVE_NAMES[1:], 0.0)
            else:
                out[axis] = _scaled_peaks((axis,), prof, np.ones(1), samples)[axis]
        return out


def _scaled_peaks(axes, profile: Profile, factors: np.ndarray, samples: int):
    """``{axis: {name: factor · profile peak}}`` for velocity .. pop."""
    values = profile.peaks(samples)
    return {
        axis: {name: float(f) * values[name] for name in DERIVATIVE_NAMES[1:]}
        for axis, f in zip(axes, factors.tolist(), strict=True)
    }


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
    from cosim.trajectory.limits import Limits

    if limits is None:
        return {}
    if isinstance(limits, Mapping):
        unknown = set(limits) - set(axes)
        if unknown:
            raise ValueError(f"limits given for unknown axes {sorted(unknown)}; axes are {axes}")
        out = dict(limits)
    else:
        out = {a: limits for a in axes}
    for axis, lim in out.items():
        if lim is not None and not isinstance(lim, Limits):
            raise ValueError(f"limits[{axis!r}] must be a Limits instance, got {lim!r}")
    return out


def profile_limits(displacement: np.ndarray, axes, reference: float, limits, path_limits):
    """Limits on s (planned over ``reference``) so that every axis and the path norm comply.

    Axis i moves d_i · s/reference, so its order-k derivative limit L bounds s^(k) by
    L · reference/|d_i| (on the side axis i moves, for asymmetric limits); the translational
    norm moves ‖d_xyz‖ · s/reference. ``math.inf`` = unbounded throughout.
    """
    from cosim.trajectory.limits import Limits

    axes = tuple(axes)
    per_axis = _limits_per_axis(limits, axes)
    bound = dict.fromkeys(LIMIT_ORDER, math.inf)
    for i, axis in enumerate(axes):
        lim = per_axis.get(axis)
        if lim is None or displacement[i] == 0:
            continue
        side = lim.along(displacement[i])
        for name in LIMIT_ORDER:
            bound[name] = min(bound[name], side.bound(name) * reference / abs(displacement[i]))
    trans = [i for i, a in enumerate(axes) if a in TRANSLATION_AXES]
    norm = path_norm(displacement[trans]) if trans else 0.0
    if path_limits is not None and norm > 0:
        path_limits = _check_limits("path_limits", path_limits)
        for name in LIMIT_ORDER:
            bound[name] = min(bound[name], path_limits.bound(name) * reference / norm)
    return Limits(**bound)


def _check_limits(name: str, value):
    from cosim.trajectory.limits import Limits

    if not isinstance(value, Limits):
        raise ValueError(f"{name} must be a Limits instance, got {value!r}")
    return value


#: the ways to synchronise the axes of a point-to-point move
SYNC_MODES = ("line", "time")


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
    minimum_duration: float | None = None,
    sync: str = "line",
    suppress=(),
) -> StraightLine | TimeSynchronised:
    """The family's fastest synchronised move from ``start`` to ``end``, at rest at both ends
    (time-optimal among the family's members; docs/planner.md states the gap to the true
    minimum time).

    ``limits``: one ``Limits`` for every axis, or a mapping axis -> ``Limits`` (units of that
    axis: m or rad per s^k; :class:`~cosim.trajectory.limits.AsymmetricLimits` for bounds that
    depend on the direction; ``math.inf`` = unbounded). ``path_limits``: ``Limits`` on the
    Euclidean norm of the (x, y, z) derivatives. ``sync``: ``"line"`` (one profile along the
    straight segment; a :class:`StraightLine`) or ``"time"`` (each axis its own profile within
    its own limits, all arriving together; a :class:`TimeSynchronised`, never longer).
    ``duration``: the exact duration (s); ``minimum_duration``: a floor (s; a faster move is
    stretched to it, ≥ 0, 0 = none). ``period``, ``settling_time`` and ``suppress`` go to the
    1-D planner unchanged. A line's profile is planned over the translational length (or, for
    a pure rotation, the largest displacement), so its numbers read in metres.
    """
    axes = check_axes(axes)
    p0 = check_point("start", start, len(axes))
    p1 = check_point("end", end, len(axes))
    if sync not in SYNC_MODES:
        raise ValueError(f"sync must be one of {', '.join(SYNC_MODES)}, got {sync!r}")
    floor = _minimum_duration(minimum_duration)
    if duration is not None and floor > 0:
        raise ValueError("give either duration (exact) or minimum_duration (a floor), not both")
    d = p1 - p0
    if not np.any(d != 0):
        raise ValueError("start and end coincide: a point-to-point move needs a displacement")
    if sync == "time":
        profiles = _time_synchronised(
            d, axes, limits, path_limits, period, settling_time, duration, floor, suppress
        )
        return TimeSynchronised(p0, p1, profiles, axes)
    common = {"period": period, "settling_time": settling_time, "suppress": suppress}
    profile = _line_profile(d, axes, limits, path_limits, duration=duration, **common)
    if profile.duration < floor:
        profile = _line_profile(d, axes, limits, path_limits, duration=floor, **common)
    return StraightLine(p0, p1, profile, axes)


def _line_profile(d, axes, limits, path_limits, **options) -> Profile:
    """The profile s(t) of the straight line by ``d``, planned over the translational length
    (or, for a pure rotation, the largest displacement)."""
    from cosim.trajectory.smooth import plan

    trans = [i for i, a in enumerate(axes) if a in TRANSLATION_AXES]
    reference = path_norm(d[trans]) if trans else 0.0
    if reference == 0.0:
        reference = float(np.max(np.abs(d)))
    return plan(reference, profile_limits(d, axes, reference, limits, path_limits), **options)


def _minimum_duration(value) -> float:
    if value is None:
        return 0.0
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = math.nan
    if isinstance(value, bool) or not (math.isfinite(v) and v >= 0):
        raise ValueError(f"minimum_duration (s) must be a finite number >= 0, got {value!r}")
    return v


def _time_synchronised(d, axes, limits, path_limits, period, settling_time, duration, floor,
                       suppress) -> list[Profile | None]:  # fmt: skip
    """One profile per axis (None where it does not move), all lasting the slowest one's
    duration (or ``duration``, or at least ``floor``)."""
    from cosim.trajectory.limits import Limits
    from cosim.trajectory.smooth import plan

    per_axis = _limits_per_axis(limits, axes)
    trans = [i for i, a in enumerate(axes) if a in TRANSLATION_AXES]
    norm = path_norm(d[trans]) if trans else 0.0
    if path_limits is not None:
        path_limits = _check_limits("path_limits", path_limits)
    own: dict[int, Limits] = {}
    for i, axis in enumerate(axes):
        if d[i] == 0:
            continue
        lim = per_axis.get(axis)
        side = Limits() if lim is None else lim.along(d[i])
        if path_limits is not None and i in trans:
            share = abs(d[i]) / norm  # the norm of (L d_i/‖d‖)_i is L
            side = Limits(**{n: min(side.bound(n), path_limits.bound(n) * share)
                             for n in LIMIT_ORDER})  # fmt: skip
        own[i] = side
    free = period is None and settling_time is None
    alone = {
        i for i, lim in own.items() if not free or lim.bounded("crackle") or lim.bounded("pop")
    }
    if not alone:
        raise ValueError(
            "period: give period (s) or settling_time (s) > 0, or a crackle or pop limit on at "
            "least one moving axis (which makes the optimal period finite)"
        )
    common = {"period": period, "settling_time": settling_time, "suppress": suppress}
    fastest = {i: plan(float(d[i]), own[i], **common) for i in sorted(alone)}
    periods = {i: _period_of(prof) for i, prof in fastest.items()}
    if len(alone) < len(own):
        # a free period and an axis with no crackle or pop limit: it takes the straight
        # line's period, at which the line's own motion of that axis is feasible, so the
        # axis is never slower than on the line (and neither, at their own best period, are
        # the others)
        line = _line_profile(d, axes, limits, path_limits, **common)
        p_ref = _period_of(line)
        if p_ref is None:
            raise ValueError("period: the straight line's profile has no period to share")
        for i in own.keys() - alone:
            fastest[i] = plan(float(d[i]), own[i], period=p_ref, suppress=suppress)
            periods[i] = p_ref
    longest = max(prof.duration for prof in fastest.values())
    target = duration if duration is not None else max(longest, floor)
    profiles: list[Profile | None] = [None] * len(axes)
    for i, prof in fastest.items():
        if duration is None and prof.duration >= target * (1 - 1e-12):
            profiles[i] = prof  # the slowest axis (or one as slow): already lasts T
            continue
        if periods[i] is None:
            raise ValueError(f"axis {axes[i]}: its profile has no period to stretch it with")
        # stretched to T on its own period
        profiles[i] = plan(float(d[i]), own[i], period=periods[i], duration=target,
                           suppress=suppress)  # fmt: skip
    return profiles


def _period_of(profile: Profile) -> float | None:
    """The pop period of a smooth profile (of the base of a shaped one), else None."""
    while profile is not None and not hasattr(profile, "period"):
        profile = getattr(profile, "base", None)
    return None if profile is None else float(profile.period)
