"""The paper's trajectory planner: rest-to-rest, sinusoidal pop, time-optimal within limits.

``plan(distance, limits, period=..., settling_time=..., duration=..., suppress=...)`` returns a
:class:`~cosim.trajectory.family.SmoothProfile` (or, when a ZV shaper was the cheapest way to
cancel a frequency, that profile shaped). See docs/planner.md and the module docs of
:mod:`.windows`, :mod:`.period` and :mod:`.suppression` for the method.
"""

from __future__ import annotations

from .family import SmoothProfile
from .limits import Limits, check_nonzero, check_positive
from .profile import Profile
from .suppression import modes as _modes
from .suppression import suppress as _suppress
from .suppression import suppress_with_duration
from .windows import (
    BOXES,
    ORDER_NAMES,
    Windows,
    fast_best_multiple,
    fast_fit_duration,
    fast_free_period,
    optimal_windows,
)

#: relative slack when comparing a requested duration with the minimum
_DURATION_RTOL = 1e-12




def _one_call():
    """``cosim._planfast.plan`` (cosim/csrc/planfast.c) when it was built from the C sources
    as they are (the files the cffi core has too), else None (the step-by-step path then
    plans everything)."""
    try:
        from cosim import _planfast
        from cosim._planfast_build import digest
    except ImportError:
        return None
    try:
        if _planfast.digest() != digest():
            return None
    except OSError:  # the sources are not installed: the build is the installed one
        pass
    _planfast.setup(Limits, SmoothProfile)
    return _planfast.plan


_FAST = _one_call()


def plan(
    distance: float,
    limits: Limits | None = None,
    *,
    period: float | None = None,
    settling_time: float | None = None,
    duration: float | None = None,
    suppress=(),
    sine_at: str = "pop",
) -> Profile:
    """Plan a rest-to-rest motion of signed ``distance``.

    Parameters
    ----------
    distance: signed displacement (non-zero, finite).
    limits: bounds on |velocity| .. |pop| (:class:`Limits`; absent = unbounded).
    period: the pop period P in seconds, fixed.
    settling_time: an actuator settling time T_s (s): P is the best integer multiple of it.
    duration: a target duration (s) ≥ the minimum; the profile then takes exactly that long,
        with a lowered cruise velocity.
    suppress: the modes to leave without residual vibration: angular frequencies (rad/s) of
        undamped modes (the shortest exact cancellation), or :class:`.suppression.Mode`
        (or mappings with its keys) giving a damping ratio, a frequency band ±x and a target
        for the worst residual over it (the robust choice: docs/planner.md). The returned
        profile's ``suppression`` attribute reports each mode's worst residual, the option
        chosen and the sensitivity curves.
    sine_at: the derivative that is the sinusoid: "pop" (default, the paper's family, continuous
        up to pop, for multirotors), or one ("crackle") or two ("snap") levels lower — the
        paper's suggestion for cranes and manipulators, which need continuity only to snap
        (section 4); the derivatives above the sine are then discontinuous.

    Without ``period`` or ``settling_time``, P is chosen freely, which needs a limit on the
    pulse or a higher derivative (crackle or pop for the default family) to be finite.
    """
    # Without suppression the whole plan is one C call (cosim/csrc/planfast.c over
    # traj_plan_member, fmus/trajectory/windows.c: the checks, the period, the member, a
    # target duration, the member check, the profile built). It returns None for anything
    # else — other argument types, asymmetric limits, suppression, every error (for its
    # message) — which takes the path below; both give the same numbers bit for bit
    # (tests/test_capi.py).
    if _FAST is not None:
        profile = _FAST(distance, limits, period, settling_time, duration, suppress, sine_at)
        if profile is not None:
            return profile
    return _plan(distance, limits, period, settling_time, duration, suppress, sine_at)


def _plan(distance, limits, period, settling_time, duration, suppress, sine_at) -> Profile:
    """:func:`plan` step by step (the path of every option and of every error message)."""
    distance = check_nonzero("distance", distance)
    limits = Limits() if limits is None else limits
    if not isinstance(limits, Limits):
        raise ValueError(f"limits must be a Limits instance, got {type(limits).__name__}")
    limits = limits.along(distance)  # asymmetric limits: the bounds on this move's side
    omegas = _modes(suppress)
    if sine_at not in BOXES:
        raise ValueError(f"sine_at must be one of {', '.join(BOXES)}, got {sine_at!r}")
    boxes = BOXES[sine_at]
    if duration is not None:
        duration = check_positive("duration", duration)
    p = choose_period(distance, limits, period, settling_time, boxes)
    base = optimal_windows(distance, limits, p, boxes)
    if duration is not None and not omegas:
        return SmoothProfile(distance, fit_duration(distance, limits, base, duration))
    if not omegas:
        return SmoothProfile(distance, base)
    if duration is not None:
        fastest = _suppress(distance, limits, base, omegas).duration
        if duration < fastest * (1 - _DURATION_RTOL):
            raise ValueError(
                f"duration must be ≥ the minimum {fastest:.12g} s for these limits, period and "
                f"suppressed frequencies, got {duration!r}"
            )
        choice = suppress_with_duration(
            distance,
            limits,
            p,
            duration,
            omegas,
            lambda target: fit_duration(distance, limits, base, target),
        )
    else:
        choice = _suppress(distance, limits, base, omegas)
    profile = choice.profile(distance)
    profile.suppression = choice  # worst residuals, options chosen, sensitivity curves
    return profile


def choose_period(
    distance: float,
    limits: Limits,
    period: float | None,
    settling_time: float | None,
    boxes: int = 4,
) -> float:
    """The period P: fixed, the best multiple of ``settling_time``, or free (crackle/pop)."""
    if period is not None and settling_time is not None:
        raise ValueError("give either period or settling_time, not both")
    if period is not None:
        return check_positive("period", period)
    if settling_time is not None:  # in C: the minimiser over P, then the nearest multiples
        return fast_best_multiple(
            distance, limits, check_positive("settling_time", settling_time), boxes
        )
    pulse_and_above = ORDER_NAMES[boxes + 1 :]
    if not any(limits.bounded(name) for name in pulse_and_above):
        raise ValueError(
            "period: give period (s) or settling_time (s) > 0, or a "
            f"{' or '.join(pulse_and_above)} limit (which makes the optimal period finite)"
        )
    return fast_free_period(distance, limits, boxes)  # in C: log T is convex in log P


def fit_duration(distance: float, limits: Limits, base: Windows, target: float) -> Windows:
    """The member of duration ``target`` (≥ base.duration) at base's period: the velocity
    limit is lowered until the profile lasts ``target`` (every other limit kept as given, so
    the acceleration .. pop peaks may stay at their limits; docs/planner.md, "Target
    duration")."""
    if target < base.duration * (1 - _DURATION_RTOL):
        raise ValueError(
            f"duration must be ≥ the minimum {base.duration:.12g} s for these limits and "
            f"period, got {target!r}"
        )
    if target <= base.duration * (1 + _DURATION_RTOL):
        return base
    # in C: regula falsi on the velocity limit
    return fast_fit_duration(distance, limits, base.period, target, base.boxes)

