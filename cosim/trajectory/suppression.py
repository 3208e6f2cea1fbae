"""Zero residual vibration at given angular frequencies, at the least added duration.

An undamped mode ω driven by the profile keeps an oscillation proportional to |F(ω)|, the
Fourier transform of its acceleration: the product of the transforms of the Hann pulse (zeros
at ωP = 2πk, k ≥ 2) and of the four boxes (zeros at ω·w = 2πk, k ≥ 1). So a width that is a
whole number of periods 2π/ω cancels that mode exactly. Each frequency is given one width (the
other widths re-optimised jointly under all limits), or, when every such choice costs more, a
ZV input shaper (two half-amplitude copies π/ω apart), which adds exactly π/ω; so the added
duration never exceeds π/ω per frequency.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

from .limits import Limits
from .windows import Windows, windows_with_fixed

#: how many near-by multiples of 2π/ω are tried per width
_MULTIPLES_BELOW, _MULTIPLES_ABOVE = 1, 2
#: single-frequency options kept per frequency for the joint search
_KEEP = 4


@dataclass(frozen=True)
class Suppression:
    """The windows chosen and the frequencies left to a ZV shaper."""

    windows: Windows
    shaped: tuple[float, ...]  # frequencies (rad/s) cancelled by a ZV shaper

    @property
    def duration(self) -> float:
        return self.windows.duration + sum(math.pi / w for w in self.shaped)


def is_cancelled(windows: Windows, omega: float, rtol: float = 1e-12) -> bool:
    """True if ω already lies on a zero of the profile's spectrum."""
    turns = [omega * w / (2 * math.pi) for w in windows.widths]
    hann = omega * windows.period / (2 * math.pi)
    if hann >= 2 - rtol and abs(hann - round(hann)) <= rtol * hann:
        return True
    return any(k >= 1 - rtol and abs(k - round(k)) <= rtol * k for k in turns)


def _options(distance: float, limits: Limits, base: Windows, omega: float) -> list[dict]:
    """Single-frequency choices {width index: multiple of 2π/ω}, best first."""
    tau = 2 * math.pi / omega
    found = []
    for i in range(1, base.boxes + 1):
        k0 = base.widths[i - 1] / tau
        for k in range(math.floor(k0) - _MULTIPLES_BELOW, math.ceil(k0) + _MULTIPLES_ABOVE + 1):
            if k < 1:
                continue
            w = windows_with_fixed(distance, limits, base.period, {i: k * tau}, base.boxes)
            if w is not None:
                found.append((w.duration, {i: k * tau}))
    found.sort(key=lambda item: item[0])
    return [fixed for _, fixed in found[:_KEEP]]


def suppress(distance: float, limits: Limits, base: Windows, omegas) -> Suppression:
    """The shortest way to cancel every frequency in ``omegas`` (rad/s)."""
    todo = [w for w in dict.fromkeys(omegas) if not is_cancelled(base, w)]
    if not todo:
        return Suppression(base, ())
    per_frequency = [_options(distance, limits, base, w) + [None] for w in todo]
    best: Suppression | None = None
    for combo in itertools.product(*per_frequency):
        fixed: dict[int, float] = {}
        clash = False
        for choice in combo:
            if choice is None:
                continue
            ((i, value),) = choice.items()
            if i in fixed and not math.isclose(fixed[i], value, rel_tol=1e-12):
                clash = True
                break
            fixed[i] = value
        if clash:
            continue
        windows = (
            windows_with_fixed(distance, limits, base.period, fixed, base.boxes) if fixed else base
        )
        if windows is None:
            continue
        shaped = tuple(w for w, choice in zip(todo, combo, strict=True) if choice is None)
        candidate = Suppression(windows, shaped)
        if best is None or candidate.duration < best.duration:
            best = candidate
    assert best is not None  # the all-ZV combination is always feasible
    return best


def _limit_fit(solve, hi: float, target: float) -> Windows | None:
    """Bisect one limit so that ``solve(value)`` lasts ``target`` (None if it cannot)."""
    hi_w = solve(hi)
    if hi_w is None or hi_w.duration > target * (1 + 1e-12):
        return None
    lo = hi
    for _ in range(200):
        lo /= 2.0
        w = solve(lo)
        if w is None:
            return None  # the prescribed widths pin this quantity: another limit must give
        if w.duration > target:
            break
    else:
        return None
    for _ in range(200):
        mid = math.sqrt(lo * hi)
        if not lo < mid < hi:
            break
        w = solve(mid)
        if w is not None and w.duration > target:
            lo = mid
        else:
            hi = mid
    best = solve(hi)
    if best is None or not math.isclose(best.duration, target, rel_tol=1e-9):
        return None
    return best


#: the limits lowered, in this order, to stretch a suppressed profile to a target duration
_STRETCH = ("velocity", "acceleration", "jerk", "snap")


def _stretch(distance: float, limits: Limits, period: float, fixed, target: float, boxes: int = 4):
    """The member with the ``fixed`` widths lasting ``target``: one limit lowered until it does."""
    fastest = windows_with_fixed(distance, limits, period, fixed, boxes)
    if fastest is None or fastest.duration > target * (1 + 1e-12):
        return None
    for name in _STRETCH:
        values = limits.as_dict()

        def solve(v, name=name, values=values):
            values[name] = v
            return windows_with_fixed(distance, Limits(**values), period, fixed, boxes)

        w = _limit_fit(solve, fastest.peaks()[name], target)
        if w is not None:
            return w
    return None


def suppress_with_duration(
    distance: float, limits: Limits, period: float, target: float, omegas, fit
) -> Suppression:
    """Cancel every frequency in a profile lasting exactly ``target`` seconds.

    In-family choices first (a width set to a multiple of 2π/ω, then one limit — velocity,
    else acceleration, jerk, snap — lowered until the duration is the target); the gentlest
    (lowest velocity peak) wins. Otherwise ZV shapers on a base fitted to ``target`` minus their
    π/ω. ``fit(target)`` fits the unsuppressed base to a duration (ValueError below the minimum).
    """
    todo = list(dict.fromkeys(omegas))
    base = fit(target)
    if all(is_cancelled(base, w) for w in todo):
        return Suppression(base, ())
    per_frequency = []
    for omega in todo:
        tau = 2 * math.pi / omega
        opts = []
        for i in range(1, base.boxes + 1):
            k0 = base.widths[i - 1] / tau
            opts += [{i: k * tau} for k in range(math.floor(k0) - 1, math.ceil(k0) + 2) if k >= 1]
        per_frequency.append(opts)
    found: list[Suppression] = []
    for combo in itertools.product(*per_frequency):
        fixed: dict[int, float] = {}
        clash = False
        for choice in combo:
            ((i, value),) = choice.items()
            if i in fixed and not math.isclose(fixed[i], value, rel_tol=1e-12):
                clash = True
            fixed[i] = value
        if clash:
            continue
        w = _stretch(distance, limits, period, fixed, target, base.boxes)
        if w is not None:
            found.append(Suppression(w, ()))
    if found:
        return min(found, key=lambda s: s.windows.peaks()["velocity"])
    shaped_time = sum(math.pi / w for w in todo)
    try:
        shaped_base = fit(target - shaped_time)
    except ValueError:
        raise ValueError(
            f"duration {target!r} s is too short to cancel the frequencies {todo} rad/s with "
            f"these limits; a longer duration is needed"
        ) from None
    return Suppression(shaped_base, tuple(todo))
