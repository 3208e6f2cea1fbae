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
    for i in range(1, 5):
        k0 = base.widths[i - 1] / tau
        for k in range(math.floor(k0) - _MULTIPLES_BELOW, math.ceil(k0) + _MULTIPLES_ABOVE + 1):
            if k < 1:
                continue
            w = windows_with_fixed(distance, limits, base.period, {i: k * tau})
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
        windows = windows_with_fixed(distance, limits, base.period, fixed) if fixed else base
        if windows is None:
            continue
        shaped = tuple(w for w, choice in zip(todo, combo, strict=True) if choice is None)
        candidate = Suppression(windows, shaped)
        if best is None or candidate.duration < best.duration:
            best = candidate
    assert best is not None  # the all-ZV combination is always feasible
    return best
