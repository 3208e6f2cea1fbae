"""The window widths of the smooth family: the time-optimal choice within given limits.

The family (docs/planner.md): velocity = Hann_P * Box(w1) * Box(w2) * Box(w3) * Box(w4), with the
crackle pulse G(1 - cos 2πt/P) on [0, P]. With ``y0 = G·P`` (the snap peak) the peaks are the
prefix products of ``(y0, w1, w2, w3, w4)``:

    snap = y0, jerk = y0·w1, acceleration = y0·w1·w2, velocity = y0·w1·w2·w3,
    displacement = y0·w1·w2·w3·w4, duration = P + w1 + w2 + w3 + w4,

and the nesting conditions (every plateau ≥ 0) read ``w_k ≥ P + w_1 + ... + w_{k-1}``.
Minimising the duration is a geometric programme. Its optimum is the lexicographic maximum of
``(y0, w1, w2, w3)``: raising an earlier factor while lowering a later (longer) one keeps the
products and shortens the motion, so each factor in turn takes the largest value for which the
remaining ones, at their minimal nesting, still meet every limit. That gives the closed form in
:func:`optimal_windows` (written in C, ``fmus/trajectory/windows.c``, bound here, for 2..4
boxes); :func:`windows_with_fixed` applies the same rule when some widths are prescribed
(vibration suppression), solving each step by bisection. Tests compare both with a
numerical optimiser. The searches over the period (free, or a multiple of a settling time)
and over the velocity limit (a target duration) are in C too (:func:`fast_free_period`,
:func:`fast_best_multiple`, :func:`fast_fit_duration`; docs/planner.md, "The period P").
Every member returned is checked (``traj_check_member``): a plan that is not a finite member
of the family is one line naming the period and the range of periods that work.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from cosim._native import ffi, lib

from .limits import Limits

#: relative tolerance of the feasibility checks
_TOL = 1e-13


#: derivative names by order
ORDER_NAMES = ("displacement", "velocity", "acceleration", "jerk", "snap", "crackle", "pop")
#: number of boxes for each choice of the sinusoidal derivative (``sine_at``)
BOXES = {"pop": 4, "crackle": 3, "snap": 2}


@dataclass(frozen=True)
class Windows:
    """One member of the family: period P, gain G and the box widths (seconds).

    Four boxes: the paper's family (crackle G(1 − cos), pop a sine). Fewer boxes put the pulse
    lower: with k boxes the derivative of order k + 1 is G(1 − cos 2πt/P) and order k + 2 the
    sine (k = 2: jerk pulses, sinusoidal snap — the paper's suggestion for cranes and
    manipulators, section 4).
    """

    period: float
    gain: float
    widths: tuple[float, ...]

    def __post_init__(self):
        try:
            widths = tuple(float(w) for w in self.widths)
            period, gain = float(self.period), float(self.gain)
        except (TypeError, ValueError):
            raise ValueError(
                f"Windows needs a period, a gain and 2..4 widths (numbers), got "
                f"{self.period!r}, {self.gain!r}, {self.widths!r}"
            ) from None
        # 2..4 widths, every number finite and > 0, the nesting, finite peaks (one C check)
        if len(widths) not in (2, 3, 4) or lib.traj_check_windows(
            period, gain, list(widths), len(widths), ffi.NULL, 0
        ):
            msg = ffi.new("char[256]")
            lib.traj_check_windows(period, gain, list(widths), len(widths), msg, 256)
            raise ValueError(ffi.string(msg).decode())
        object.__setattr__(self, "period", period)
        object.__setattr__(self, "gain", gain)
        object.__setattr__(self, "widths", widths)

    @classmethod
    def _checked(cls, period: float, gain: float, widths: tuple[float, ...]) -> Windows:
        """A member the C check has just accepted (floats): built without checking again."""
        w = object.__new__(cls)
        object.__setattr__(w, "period", period)
        object.__setattr__(w, "gain", gain)
        object.__setattr__(w, "widths", widths)
        return w

    @property
    def duration(self) -> float:
        return self.period + sum(self.widths)

    @property
    def boxes(self) -> int:
        return len(self.widths)

    def peaks(self) -> dict[str, float]:
        """The exact maxima of |derivative| (valid because the nesting conditions hold):
        ``traj_peaks`` (fmus/trajectory/cascade.c; the C library's ``ctraj_peaks`` too)."""
        out = ffi.new("double[7]")
        lib.traj_peaks(self.period, self.gain, list(self.widths), len(self.widths), out)
        return {ORDER_NAMES[order]: out[order] for order in range(6, -1, -1)}


def _bounds(limits: Limits):
    """The six limits (velocity .. pop) as a C array, inf where absent (the fields are
    floats, inf = unbounded: cosim/trajectory/limits.py)."""
    lim = limits
    return ffi.new(
        "double[6]", (lim.velocity, lim.acceleration, lim.jerk, lim.snap, lim.crackle, lim.pop)
    )


def gain_cap(limits: Limits, period: float, boxes: int = 4) -> float:
    """The largest G·P that the limits on orders ≥ ``boxes`` allow at period P (order k peak
    G·P, order k + 1: 2G, order k + 1 + j: G (2π/P)^j); ``traj_gain_cap``."""
    return lib.traj_gain_cap(_bounds(limits), float(period), int(boxes))


def prefix_caps(limits: Limits, period: float, boxes: int) -> tuple[float, ...]:
    """Bounds on the prefix products (y0, y0 w1, …): orders k, k − 1, …, 1."""
    return (gain_cap(limits, period, boxes),) + tuple(
        limits.bound(ORDER_NAMES[boxes - j]) for j in range(1, boxes)
    )


def optimal_windows(distance: float, limits: Limits, period: float, boxes: int = 4) -> Windows:
    """The time-optimal member of the family for ``|distance|`` at a fixed period P.

    Closed form of the lexicographic rule (module docstring), in C (``fmus/trajectory/
    windows.c``, which the trajectory FMU plans with): ``traj_optimal_windows`` for the paper's
    four boxes, ``traj_optimal_windows_k`` for 2 or 3 (the tests compare it with the
    bisection of :func:`windows_with_fixed` and with a numerical optimiser). Every limit may
    be absent. A plan that is not a finite member is one line naming the period and its range.
    """
    if boxes not in (2, 3, 4):
        raise ValueError(f"boxes must be 2, 3 or 4, got {boxes!r}")
    gain, widths = ffi.new("double *"), ffi.new("double[4]")
    bounds = _bounds(limits)
    lib.traj_optimal_windows_k(float(distance), bounds, float(period), boxes, gain, widths)
    return _checked(distance, bounds, float(period), boxes, gain[0], widths, "period")


def _member_ok(distance: float, bounds, period: float, boxes: int) -> bool:
    gain, widths = ffi.new("double *"), ffi.new("double[4]")
    lib.traj_optimal_windows_k(distance, bounds, period, boxes, gain, widths)
    return not lib.traj_check_member(distance, period, gain[0], widths, boxes, ffi.NULL, 0)


def _checked(
    distance: float, bounds, period: float, boxes: int, gain: float, widths, name: str
) -> Windows:
    """The member (P, G, widths) if it is a finite member of the family moving
    ``|distance|``, else one ``ValueError`` line (:func:`period_error`)."""
    d = float(distance)
    if not lib.traj_check_member(d, period, gain, widths, boxes, ffi.NULL, 0):
        return Windows._checked(period, gain, tuple(widths)[:boxes])
    msg = ffi.new("char[256]")
    lib.traj_check_member(d, period, gain, widths, boxes, msg, 256)
    raise period_error(
        d, period, name, lambda p: _member_ok(d, bounds, p, boxes), ffi.string(msg).decode()
    )


def period_error(distance: float, period: float, name: str, ok, why: str) -> ValueError:
    """One line naming ``name`` and the range of periods whose plans are finite members
    (``ok(P)``) for this distance and these limits. They form an interval: its end on the
    side of ``period`` is bisected (in log P) from the nearest power of ten inside it."""
    exponents = sorted(range(-300, 301, 10), key=lambda e: abs(e - math.log10(period)))
    good = next((10.0**e for e in exponents if ok(10.0**e)), None)
    if good is None:
        return ValueError(
            f"{name} = {period!r} s gives no finite plan for distance {distance!r} ({why})"
        )
    lo, hi = sorted((math.log(good), math.log(period)))
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        if not lo < mid < hi:
            break
        if (period < good) == ok(math.exp(mid)):
            hi = mid
        else:
            lo = mid
    edge = math.exp(hi if period < good else lo)
    side = f">= {edge:.6g}" if period < good else f"<= {edge:.6g}"
    return ValueError(
        f"{name} must be {side} s for a finite plan of distance {distance!r} with these "
        f"limits, got {period!r} ({why})"
    )


def _search_args(distance, limits, boxes, name: str, value) -> tuple[float, object]:
    """distance (finite, non-zero), limits, boxes (2..4) and the search's own positive
    number checked (one line naming the parameter); the distance and the C bounds back."""
    d = float(distance)
    if not (math.isfinite(d) and d != 0.0):
        raise ValueError(f"distance must be a finite non-zero number, got {distance!r}")
    if not isinstance(limits, Limits):
        raise ValueError(f"limits must be a Limits instance, got {type(limits).__name__}")
    if boxes not in (2, 3, 4):
        raise ValueError(f"boxes must be 2, 3 or 4, got {boxes!r}")
    if name and not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return d, _bounds(limits)


def fast_free_period(distance: float, limits: Limits, boxes: int = 4) -> float:
    """The period of the shortest plan (a limit on the pulse's order or above needed): log T
    is convex in log P, so the samples' convexity bound finds it between proven bounds
    (``traj_free_period``, fmus/trajectory/windows.c)."""
    d, bounds = _search_args(distance, limits, boxes, "", None)
    p = lib.traj_free_period(d, bounds, boxes)
    if not (math.isfinite(p) and p > 0):
        raise ValueError(
            f"period: no finite optimal period for distance {distance!r} with these limits "
            "(a limit on the pulse or above makes it finite; give period or settling_time)"
        )
    return p


def fast_best_multiple(distance: float, limits: Limits, settling_time: float, boxes: int = 4):
    """The multiple n·T_s (n ≥ 1) of the shortest plan (``traj_best_multiple``)."""
    d, bounds = _search_args(distance, limits, boxes, "settling_time", settling_time)
    p = lib.traj_best_multiple(d, bounds, boxes, float(settling_time))
    if not (math.isfinite(p) and p > 0):
        raise period_error(
            d, float(settling_time), "settling_time",
            lambda p: _member_ok(d, bounds, p, boxes), "no multiple of it gives a finite plan",
        )  # fmt: skip
    return p


def fast_fit_duration(
    distance: float, limits: Limits, period: float, target: float, boxes: int = 4
) -> Windows:
    """The member lasting ``target`` at ``period``, the velocity limit lowered
    (``traj_fit_duration``; the caller has checked that ``target`` ≥ the minimum)."""
    _search_args(distance, limits, boxes, "period", period)
    d, bounds = _search_args(distance, limits, boxes, "duration", target)
    gain, widths = ffi.new("double *"), ffi.new("double[4]")
    if lib.traj_fit_duration(d, bounds, float(period), boxes, float(target), gain,
                             widths):  # fmt: skip
        raise ValueError(f"duration = {target!r} s is below the minimum for these limits")
    return _checked(distance, bounds, float(period), boxes, gain[0], widths, "duration")


def _completion(y: list, k: int, fixed: dict[int, float], last: int, d: float) -> list | None:
    """Fill y[k+1:] : fixed widths as given, free ones at minimal nesting, y[last] by distance."""
    y = list(y)
    n = len(y) - 1  # the period sits in the last slot
    for j in range(k + 1, n):
        if j in fixed:
            y[j] = fixed[j]
        elif j != last:
            y[j] = period_of(y) + sum(y[1:j])
    prod = math.prod(y[i] for i in range(n) if i != last)
    y[last] = d / prod
    return y


def period_of(y: list) -> float:  # the period is stored in the last slot of the work vector
    return y[-1]


def _upper_ok(y: list, fixed: dict[int, float], last: int, caps: tuple) -> bool:
    """The constraints that tighten as an earlier factor grows (see windows_with_fixed)."""
    p = period_of(y)
    prod = 1.0
    for j in range(last):  # prefix products below the distance-determined width
        prod *= y[j]
        if prod > caps[j] * (1 + _TOL):
            return False
    for j in range(1, last + 1):  # nesting of the fixed widths below it, and of itself
        if (j in fixed or j == last) and y[j] < (p + sum(y[1:j])) * (1 - _TOL):
            return False
    return True


def windows_with_fixed(
    distance: float, limits: Limits, period: float, fixed: dict[int, float], boxes: int = 4
) -> Windows | None:
    """The time-optimal member with some widths prescribed (``fixed``: index 1..k -> seconds).

    Returns ``None`` when no member of the family has those widths within the limits.
    Each free factor, in order, takes the largest value for which the later free widths at
    minimal nesting and the distance-determined width still satisfy the constraints that
    tighten as it grows; the remaining constraints are checked at the end.
    """
    p = period
    d = abs(distance)
    n = boxes
    caps = prefix_caps(limits, p, n)
    free = [j for j in range(1, n + 1) if j not in fixed]
    if not free:
        return None
    last = max(free)
    y = [0.0] * (n + 1) + [p]
    for j, value in fixed.items():
        y[j] = value
    for k in [0] + [j for j in free if j != last]:
        lo = 0.0 if k == 0 else p + sum(y[1:k])

        def ok(x: float, k: int = k) -> bool:
            trial = list(y)
            trial[k] = x
            full = _completion(trial, k, fixed, last, d)
            return _upper_ok(full, fixed, last, caps)

        start = lo if k else min(caps[0], d)
        if k == 0:
            # y0 -> 0 makes every prefix product vanish: search downward for a feasible value
            x = start
            while not ok(x):
                x *= 0.5
                if x < 1e-300:
                    return None
            lo = x
        elif not ok(lo):
            return None
        hi = max(lo, 1e-300) * 2.0
        while ok(hi):
            lo, hi = hi, hi * 2.0
            if hi > 1e300:
                return None
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if mid <= lo or mid >= hi:
                break
            if ok(mid):
                lo = mid
            else:
                hi = mid
        y[k] = lo
    y[last] = d / math.prod(y[i] for i in range(n + 1) if i != last)
    # final check of every constraint
    prod = 1.0
    for j in range(n):
        prod *= y[j]
        if prod > caps[j] * (1 + 1e-9):
            return None
    for j in range(1, n + 1):
        if y[j] < (p + sum(y[1:j])) * (1 - 1e-9):
            return None
    return Windows(p, y[0] / p, tuple(y[1 : n + 1]))
