"""Input shaping: the classical anti-sway anchor (ZV and ZVD shapers) applied to any profile.

A shaper is a train of impulses ``A_i`` at times ``t_i`` (``Σ A_i = 1``). Convolving a command
with it leaves the final value unchanged and, for a linear mode of natural frequency ``ω`` and
damping ``ζ``, cancels the residual vibration when

    Σ A_i exp(ζ ω t_i) exp(j ω_d t_i) = 0,     ω_d = ω √(1 − ζ²)

(Singer & Seering 1990, "Preshaping command inputs to reduce system vibration"). With
``K = exp(−ζπ/√(1−ζ²))``:

- ZV  (zero vibration):            A = (1, K) / (1 + K),            t = (0, T/2)
- ZVD (zero vibration, derivative): A = (1, 2K, K²) / (1 + K)²,     t = (0, T/2, T)

where ``T = 2π/ω_d`` is the damped period. ZVD also zeroes the derivative of the residual with
respect to ω at the design point, so it is more robust to a wrong frequency, at the price of
twice the added delay.

``ShapedProfile(base, shaper)`` is the convolution of a :class:`Profile` with the impulse train:
every derivative of the shaped command is the same weighted sum of shifted copies of the base's
derivative, so a command that is continuous to pop stays continuous to pop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cosim.trajectory.profile import Profile


def _as_float(value) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def _check_frequency(omega: float, zeta: float) -> None:
    w, z = _as_float(omega), _as_float(zeta)
    if not (math.isfinite(w) and w > 0):
        raise ValueError(f"omega (natural frequency, rad/s) must be finite and > 0, got {omega!r}")
    if not (math.isfinite(z) and 0.0 <= z < 1.0):
        raise ValueError(f"zeta (damping ratio) must be in [0, 1), got {zeta!r}")


@dataclass(frozen=True, init=False)
class Shaper:
    """An impulse train: ``amplitudes`` (sum 1) at non-decreasing ``times`` (s) starting at 0."""

    amplitudes: tuple[float, ...]
    times: tuple[float, ...]

    def __init__(self, amplitudes, times):
        a = tuple(float(x) for x in amplitudes)
        t = tuple(float(x) for x in times)
        if len(a) == 0 or len(a) != len(t):
            raise ValueError(
                "amplitudes and times must be non-empty and of equal length, "
                f"got {len(a)} and {len(t)}"
            )
        if not all(math.isfinite(x) for x in a + t):
            raise ValueError("amplitudes and times must be finite numbers")
        if abs(sum(a) - 1.0) > 1e-9:
            raise ValueError(f"amplitudes must sum to 1 (unity static gain), got {sum(a)!r}")
        if t[0] != 0.0 or any(t2 < t1 for t1, t2 in zip(t, t[1:], strict=False)):
            raise ValueError(f"times must start at 0 and be non-decreasing (s), got {t!r}")
        object.__setattr__(self, "amplitudes", a)
        object.__setattr__(self, "times", t)

    @property
    def duration(self) -> float:
        """The delay the shaper adds to a command (s): the time of its last impulse."""
        return self.times[-1]

    def residual_vibration(self, omega: float, zeta: float = 0.0) -> float:
        """Residual vibration of a mode (ω, ζ) relative to an unshaped step (1 = no reduction).

        Singer & Seering's V(ω, ζ) = exp(−ζωt_n) |Σ A_i exp(ζωt_i) exp(jω_d t_i)|.
        """
        _check_frequency(omega, zeta)
        wd = omega * math.sqrt(1.0 - zeta * zeta)
        tn = self.times[-1]
        c = sum(
            a * math.exp(zeta * omega * (ti - tn)) * math.cos(wd * ti)
            for a, ti in zip(self.amplitudes, self.times, strict=True)
        )
        s = sum(
            a * math.exp(zeta * omega * (ti - tn)) * math.sin(wd * ti)
            for a, ti in zip(self.amplitudes, self.times, strict=True)
        )
        return math.hypot(c, s)


def _damping_factor(zeta: float) -> float:
    return math.exp(-zeta * math.pi / math.sqrt(1.0 - zeta * zeta))


def zv(omega: float, zeta: float = 0.0) -> Shaper:
    """Zero-vibration shaper for a mode of natural frequency ``omega`` (rad/s), damping ``zeta``."""
    _check_frequency(omega, zeta)
    k = _damping_factor(zeta)
    half_period = math.pi / (omega * math.sqrt(1.0 - zeta * zeta))
    return Shaper((1.0 / (1.0 + k), k / (1.0 + k)), (0.0, half_period))


def zvd(omega: float, zeta: float = 0.0) -> Shaper:
    """Zero-vibration-and-derivative shaper (three impulses over one damped period)."""
    _check_frequency(omega, zeta)
    k = _damping_factor(zeta)
    half_period = math.pi / (omega * math.sqrt(1.0 - zeta * zeta))
    n = (1.0 + k) ** 2
    return Shaper((1.0 / n, 2.0 * k / n, k * k / n), (0.0, half_period, 2.0 * half_period))


class ShapedProfile(Profile):
    """A profile convolved with a shaper: Σ A_i · base(t − t_i), same distance, longer duration."""

    def __init__(self, base: Profile, shaper: Shaper):
        if not isinstance(base, Profile):
            raise ValueError(f"base must be a Profile, got {type(base).__name__}")
        if not isinstance(shaper, Shaper):
            raise ValueError(f"shaper must be a Shaper, got {type(shaper).__name__}")
        self.base = base
        self.shaper = shaper
        self.distance = float(base.distance)
        self.duration = float(base.duration) + shaper.duration

    def derivatives(self, t) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        out = np.zeros((7, *t.shape))
        for a, ti in zip(self.shaper.amplitudes, self.shaper.times, strict=True):
            out += a * self.base.derivatives(t - ti)
        return out

    def __repr__(self) -> str:
        return f"ShapedProfile(base={self.base!r}, shaper={self.shaper!r})"
