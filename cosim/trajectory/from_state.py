"""Planning from any state: a motion of the smooth family from where the vehicle is now.

``plan_from(start, target, limits, period=..., settling_time=..., duration=...)`` returns a
:class:`FromProfile` that starts exactly in ``start`` (position .. crackle, and pop where
given) and ends exactly in ``target`` (position and velocity; acceleration .. pop zero),
within every limit. The construction and its optimality are in docs/planner.md, "Planning
from any state"; the maths is written once, in C (``fmus/trajectory/from_state.c``), which
reuses the rest-to-rest closed form (``traj_optimal_windows``): from rest to rest,
``plan_from(State(0), State(d), L)`` is ``plan(d, L)`` bit for bit. :func:`plan_from_motion`
replans a motion in progress and is never slower than finishing it first.

:func:`plan_from_axes` plans N axes (x, y, z, yaw ...) that arrive together: each axis is
planned alone, then every faster axis is stretched to the slowest one's duration with the
exact-duration option (its cruise slowed, or cruises at its end speeds), or all to the least
common duration above it that every axis reaches.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from cosim._native import ffi, lib

from .limits import LIMIT_NAMES, Limits, check_positive
from .profile import PEAK_NAMES, Profile
from .smooth import choose_period

#: the plan's 7.9 kB without cffi's zero fill: traj_plan_from_deferred_values sets every
#: field but the pieces and the rest-to-rest member first (fmus/trajectory/from_state.c,
#: plan_from_args), refused or not; the build (traj_from_complete) clears a plan whole
_UNCLEARED = ffi.new_allocator(should_clear_after_alloc=False)

#: the state's fields, lowest derivative first (position .. pop)
STATE_NAMES = ("position", "velocity", "acceleration", "jerk", "snap", "crackle", "pop")


@dataclass(frozen=True)
class State:
    """A 1-D state: position and its derivatives (units of the axis per power of seconds).

    ``pop`` defaults to 0: a start with crackle ≠ 0 and pop 0 is taken at a crackle pulse's
    peak (the replan finishes that pulse's second half). With a pop, the start lies on a
    pulse ``G(1 − cos(φ + 2πτ/P))`` whose G and φ follow from crackle and pop, and the replan
    finishes it: pop is then continuous across the junction too. A target uses only
    ``position`` and ``velocity`` (the motion ends with acceleration .. pop zero).
    """

    position: float
    velocity: float = 0.0
    acceleration: float = 0.0
    jerk: float = 0.0
    snap: float = 0.0
    crackle: float = 0.0
    pop: float = 0.0

    def __post_init__(self):
        for name in STATE_NAMES:
            value = getattr(self, name)
            try:
                v = math.nan if isinstance(value, bool) else float(value)
            except (TypeError, ValueError):
                v = math.nan
            if not math.isfinite(v):
                raise ValueError(f"{name} must be a finite number, got {value!r}")
            object.__setattr__(self, name, v)

    def as_tuple(self) -> tuple[float, ...]:
        """(position, velocity, acceleration, jerk, snap, crackle, pop)"""
        return (self.position, self.velocity, self.acceleration, self.jerk, self.snap,
                self.crackle, self.pop)  # fmt: skip

    @classmethod
    def of(cls, values: Sequence[float]) -> State:
        """A state from up to seven numbers, position first (missing ones are 0)."""
        values = list(values)
        if not 1 <= len(values) <= 7:
            raise ValueError(f"a state needs 1..7 numbers (position .. pop), got {len(values)}")
        return cls(*values)


def _bounds(limits: Limits) -> tuple[float, ...]:
    """velocity .. pop of a (symmetric) Limits, as the C core's bounds[6] (inf = none)"""
    return (limits.velocity, limits.acceleration, limits.jerk, limits.snap, limits.crackle,
            limits.pop)  # fmt: skip


def _check_state(name: str, value) -> State:
    if not isinstance(value, State):
        raise ValueError(f"{name} must be a State, got {type(value).__name__}")
    return value


class FromProfile(Profile):
    """A motion of the family from ``start`` to ``target`` (closed form, in C).

    ``derivatives(t)`` gives absolute positions (``start.position`` at ``t = 0``); before 0
    it returns the start state, at and after ``duration`` the end state moving at the target
    velocity. ``distance`` is the displacement ``target.position − start.position``;
    ``brake_duration`` the length of the brake part, ``cruise_velocity`` the velocity vc of
    the velocity-boundary part. Safe to evaluate from any number of threads.

    A plan from :func:`plan_from` comes searched but not built (``traj_plan_from_deferred``:
    its duration and the rest are the built plan's, bit for bit); its pieces are built at
    the first evaluation (``traj_from_complete``), as ``plan`` defers its segment states.
    """

    _built = None  # the built plan (an instance's own once built)

    def __init__(
        self, start: State, target: State, limits: Limits, period: float, plan, pending=None
    ):
        self.start = start
        self.target = target
        self.limits = limits
        self.period = period if type(period) is float else float(period)
        self._pending = plan
        if pending is None:  # (plan_from knows: its plans come pending, not built)
            pending = plan.pending
        if not pending:  # (else the class's None until the first evaluation builds it)
            self._built = plan
        self.distance = target.position - start.position
        self.duration = plan.duration

    @property
    def brake_duration(self) -> float:
        return self._pending.brake_duration

    @property
    def cruise_velocity(self) -> float:
        return self._pending.cruise_velocity

    @property
    def pieces(self) -> int:
        return self._pending.n_pieces

    @property
    def rest_to_rest(self) -> bool:
        return bool(self._pending.rest)

    @property
    def _plan(self):
        """The built plan (built once, at the first use: two threads that race here each
        build the same plan, and one is kept)."""
        built = self._built
        if built is None:
            built = ffi.new("traj_from_plan *")
            msg = ffi.new("char[256]")
            if lib.traj_from_complete(self._pending, built, msg, 256):
                raise RuntimeError(ffi.string(msg).decode())
            self._built = built
        return built

    def __reduce__(self):
        """Pickled as its inputs (planned again on load)."""
        if getattr(self, "_motion", None) is not None:
            motion, t0 = self._motion
            return (plan_from_motion, (motion, t0, self.target, self.limits))
        return (_replan, (self.start, self.target, self.limits, self.period, self.duration))

    def junctions(self) -> np.ndarray:
        """The times where the pieces meet (brake stages, pulses and gaps of the ramps, the
        cruise); empty for the rest-to-rest member (its own segments: ``plan``'s)."""
        plan = self._plan
        return np.array([plan.pieces[i].start for i in range(1, plan.n_pieces)])

    def evaluate(self, t: float) -> tuple[float, ...]:
        """Position .. pop at one time ``t`` [s] as plain floats (``traj_from_state_at``)."""
        return tuple(lib.traj_from_state_at(self._plan, float(t)).v)

    def derivatives(self, t) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        flat = np.ascontiguousarray(t.reshape(-1))
        out = np.empty((7, flat.size))
        lib.traj_from_eval_many(
            self._plan, ffi.from_buffer("double[]", flat), flat.size,
            ffi.from_buffer("double[]", out), flat.size,
        )  # fmt: skip
        return out.reshape((7,) + t.shape)

    def peaks(self, samples: int = 0) -> dict[str, float]:
        """The maxima of |velocity| .. |pop| (``traj_from_peaks``: exact for the rest-to-rest
        member; elsewhere 16 samples per piece refined by a golden section around the
        largest; ``samples`` is ignored) and the displacement."""
        out = ffi.new("double[6]")
        lib.traj_from_peaks(self._plan, out)
        values = dict(zip(LIMIT_NAMES, ffi.unpack(out, 6), strict=True))
        values["displacement"] = abs(self.distance)
        return {name: values[name] for name in PEAK_NAMES}


def _replan(start, target, limits, period, duration):
    return plan_from(start, target, limits, period=period, duration=duration)


def _resolve_period(start: State, target: State, limits: Limits, period, settling_time) -> float:
    """P as :func:`~cosim.trajectory.smooth.plan` chooses it for the displacement (fixed, the
    best multiple of ``settling_time``, or free); a free or settled P needs a displacement."""
    if period is not None and settling_time is not None:
        raise ValueError("give either period or settling_time, not both")
    if period is not None:
        return check_positive("period", period)
    d = target.position - start.position
    if d == 0.0:
        raise ValueError(
            "period: give period (s) when the target position equals the start's (the "
            "period is otherwise chosen for the displacement)"
        )
    return choose_period(d, limits, None, settling_time)


def plan_from(
    start: State,
    target: State,
    limits: Limits | None = None,
    *,
    period: float | None = None,
    settling_time: float | None = None,
    duration: float | None = None,
) -> FromProfile:
    """Plan a motion of the family from ``start`` to ``target``.

    Parameters
    ----------
    start: the state now (position .. crackle, pop optional), within the limits.
    target: the position and velocity to reach (|velocity| within the velocity limit).
    limits: bounds on |velocity| .. |pop| (:class:`Limits`, symmetric; absent = unbounded).
    period: the pop period P (s), fixed; or ``settling_time``: P is its best multiple for
        the displacement, as in ``plan``; neither: the free optimal P for the displacement
        (needs a crackle or pop limit).
    duration: the exact duration (s), ≥ the minimum (the cruise is slowed).

    Raises ``ValueError`` with one line for an infeasible request (a start outside the
    limits, a start whose brake would exceed a limit, a target velocity beyond the limit).
    """
    if type(start) is not State:
        start = _check_state("start", start)
    if type(target) is not State:
        target = _check_state("target", target)
    if limits is None:
        limits = Limits()
    elif type(limits) is not Limits:
        raise ValueError(
            f"limits must be a (symmetric) Limits instance, got {type(limits).__name__}"
        )
    if duration is not None:
        duration = check_positive("duration", duration)
    if type(period) is float and settling_time is None and 0.0 < period < math.inf:
        p = period  # (the common case: a fixed period, as _resolve_period returns it)
    else:
        p = _resolve_period(start, target, limits, period, settling_time)
    plan = _UNCLEARED("traj_from_plan *")
    # every number as an argument (no arrays to convert), no message unless refused
    if lib.traj_plan_from_deferred_values(
        start.position, start.velocity, start.acceleration, start.jerk, start.snap,
        start.crackle, start.pop, target.position, target.velocity, limits.velocity,
        limits.acceleration, limits.jerk, limits.snap, limits.crackle, limits.pop, p,
        0.0 if duration is None else duration, plan, ffi.NULL, 0,
    ):  # fmt: skip
        msg = ffi.new("char[256]")
        lib.traj_plan_from_deferred(
            start.as_tuple(), (target.position, target.velocity), _bounds(limits), p,
            0.0 if duration is None else duration, plan, msg, 256,
        )  # fmt: skip
        raise ValueError(ffi.string(msg).decode())
    return FromProfile(start, target, limits, p, plan, True)


def plan_from_motion(
    motion, t: float, target: State, limits: Limits | None = None, *, duration: float | None = None
) -> FromProfile:
    """The replan at time ``t`` of ``motion`` (a rest-to-rest :class:`~.family.SmoothProfile`
    of the paper's family, planned within ``limits``) towards ``target``, at its period.

    :func:`plan_from` from its state at ``t``, or — when that is longer, or refused —
    finishing ``motion`` and planning from rest at its end: never slower than finishing it,
    never refused (``traj_plan_from_motion``). With ``duration``: :func:`plan_from` alone.
    Positions are in the motion's frame (it starts at 0).
    """
    from .family import SmoothProfile

    if not isinstance(motion, SmoothProfile) or len(motion.widths) != 4:
        raise ValueError("motion must be a SmoothProfile of the paper's family (four boxes)")
    target = _check_state("target", target)
    limits = Limits() if limits is None else limits
    if type(limits) is not Limits:
        raise ValueError(
            f"limits must be a (symmetric) Limits instance, got {type(limits).__name__}"
        )
    t = float(t)
    if duration is not None:
        duration = check_positive("duration", duration)
    plan = ffi.new("traj_from_plan *")
    msg = ffi.new("char[256]")
    if lib.traj_plan_from_motion(
        motion._profile(), t, (target.position, target.velocity), _bounds(limits),
        0.0 if duration is None else duration, plan, msg, 256,
    ):  # fmt: skip
        raise ValueError(ffi.string(msg).decode())
    start = State(*motion.evaluate(t))
    out = FromProfile(start, target, limits, motion.period, plan)
    out._motion = (motion, t)
    return out


class MultiFromProfile:
    """N axes planned from a start state vector to a target state vector, arriving together.

    ``axes[i]`` is axis i's :class:`FromProfile`, all of one ``duration``;
    ``derivatives(t)`` has shape ``(n_axes, 7, *shape(t))``.
    """

    def __init__(self, axes: list[FromProfile], names: tuple[str, ...]):
        self.axes = axes
        self.names = names
        self.duration = max((a.duration for a in axes), default=0.0)

    def derivatives(self, t) -> np.ndarray:
        return np.stack([a.derivatives(t) for a in self.axes])

    def peaks(self) -> list[dict[str, float]]:
        return [a.peaks() for a in self.axes]


def plan_from_axes(
    starts: Sequence[State],
    targets: Sequence[State],
    limits: Limits | Sequence[Limits] | None = None,
    *,
    norm: bool = False,
    period: float | None = None,
    settling_time: float | None = None,
    duration: float | None = None,
    names: Sequence[str] | None = None,
) -> MultiFromProfile:
    """Plan N axes together: every axis arrives at ``duration`` or the slowest one's time.

    ``limits``: one :class:`Limits` for every axis, or one per axis. ``norm=True`` reads a
    single ``limits`` as bounds on the norm of the vector of the axes' derivatives: each axis
    then gets the limits divided by √N (|x| ≤ √N max|x_i|), which keeps the norm within them
    (conservative: exact only when every axis is at its peak at once). The period: given,
    or chosen (as in :func:`plan_from`) on the axis with the longest displacement, one P for
    all. Each axis is planned alone, then every moving axis planned to last the slowest one's
    duration exactly (the cruise slowed, or cruises at its end speeds, a dwell at rest) or,
    where the construction cannot last that long at this period (every velocity ramp lasts
    at least 8 P), every axis the least common duration above it; so a request is refused
    only where an axis is refused alone (the C function ``traj_plan_from_axes``, which the
    trajectory FMU's replan calls too). With ``duration``: exactly that long, or refused.
    The straight-line construction is not used: start and target velocities need not be
    collinear.
    """
    starts, targets = list(starts), list(targets)
    n = len(starts)
    if n == 0 or len(targets) != n:
        raise ValueError(f"targets must hold one State per start ({n} starts), got {len(targets)}")
    if limits is None or isinstance(limits, Limits):
        shared = Limits() if limits is None else limits
        if norm:
            shared = shared.scaled(1.0 / math.sqrt(n))
        per_axis = [shared] * n
    else:
        if norm:
            raise ValueError("norm=True needs one Limits (the bounds on the vector's norm)")
        per_axis = list(limits)
        if len(per_axis) != n:
            raise ValueError(
                f"limits must be one Limits or {n} (one per axis), got {len(per_axis)}"
            )
    names = tuple(names) if names is not None else tuple(f"axis{i}" for i in range(n))
    if len(names) != n:
        raise ValueError(f"names must hold {n} names, got {len(names)}")
    if n > lib.TRAJ_FROM_MAX_AXES:
        raise ValueError(f"starts must hold at most {lib.TRAJ_FROM_MAX_AXES} axes, got {n}")
    for i in range(n):
        _check_state(f"starts[{i}]", starts[i])
        _check_state(f"targets[{i}]", targets[i])
        if type(per_axis[i]) is not Limits:
            raise ValueError(
                f"limits must be (symmetric) Limits instances, got {type(per_axis[i]).__name__}"
            )
    if period is None:
        moves = [abs(t.position - s.position) for s, t in zip(starts, targets, strict=True)]
        i = max(range(n), key=moves.__getitem__)
        period = _resolve_period(starts[i], targets[i], per_axis[i], None, settling_time)
    else:
        period = _resolve_period(starts[0], targets[0], per_axis[0], period, settling_time)
    if duration is not None:
        duration = check_positive("duration", duration)
    plans = [ffi.new("traj_from_plan *") for _ in range(n)]
    bad = ffi.new("int *")
    msg = ffi.new("char[256]")
    flat_bounds = [x for limits_i in per_axis for x in _bounds(limits_i)]
    if lib.traj_plan_from_axes(
        n, [x for s in starts for x in s.as_tuple()],
        [x for t in targets for x in (t.position, t.velocity)], flat_bounds, period,
        0.0 if duration is None else duration, ffi.new("traj_from_plan *[]", plans), bad,
        msg, 256,
    ):  # fmt: skip
        why = ffi.string(msg).decode()
        raise ValueError(f"{names[bad[0]]}: {why}" if bad[0] >= 0 else why)
    axes = [
        FromProfile(s, t, lim, period, p)
        for s, t, lim, p in zip(starts, targets, per_axis, plans, strict=True)
    ]
    return MultiFromProfile(axes, names)
