"""The common evaluation interface of every 1-D motion profile.

A profile moves from 0 to ``distance`` in ``duration`` seconds and is at rest outside
``[0, duration]``. ``derivatives(t)`` returns the position and its time derivatives 1..6
(velocity, acceleration, jerk, snap, crackle, pop) at the times ``t``: an array of shape
``(7, *t.shape)``. Every planner (the smooth family, the classical baselines, shaped
commands) implements it, so the CLI, the FMUs and the reports treat them alike.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod

import numpy as np

#: names of the derivatives, by order
DERIVATIVE_NAMES = ("position", "velocity", "acceleration", "jerk", "snap", "crackle", "pop")
#: the peak names used in reports and JSON (displacement = |distance|)
PEAK_NAMES = ("pop", "crackle", "snap", "jerk", "acceleration", "velocity", "displacement")


def sample_times(duration: float, dt: float) -> np.ndarray:
    """Times ``0, dt, 2 dt, ...`` up to ``duration`` inclusive (the end is always the last)."""
    if isinstance(dt, bool) or not (isinstance(dt, int | float) and math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a finite number > 0, got {dt!r}")
    n = int(math.floor(duration / dt + 1e-9))
    t = np.arange(n + 1) * dt
    if duration - t[-1] > 1e-9 * max(1.0, duration):
        t = np.append(t, duration)
    return t


class Profile(ABC):
    """A rest-to-rest 1-D motion profile evaluated in closed form."""

    distance: float
    duration: float

    @abstractmethod
    def derivatives(self, t) -> np.ndarray:
        """Position and derivatives 1..6 at times ``t`` (array of shape ``(7, *shape(t))``)."""

    def __call__(self, t, order: int = 0) -> np.ndarray:
        if not 0 <= order <= 6:
            raise ValueError(f"order must be an integer in 0..6, got {order!r}")
        return self.derivatives(t)[order]

    def sample(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Times ``0, dt, ..., duration`` (the last one inclusive) and the derivatives there."""
        t = sample_times(self.duration, dt)
        return t, self.derivatives(t)

    def peaks(self, samples: int = 20001) -> dict[str, float]:
        """Maxima of |derivative| (sampled densely, then refined around each maximum)."""
        t = np.linspace(0.0, self.duration, samples)
        d = np.abs(self.derivatives(t))
        out = {}
        step = self.duration / (samples - 1)
        for order in range(1, 7):
            i = int(np.argmax(d[order]))
            lo, hi = max(0.0, t[i] - step), min(self.duration, t[i] + step)
            tt = np.linspace(lo, hi, 401)
            out[DERIVATIVE_NAMES[order]] = float(
                max(d[order, i], np.abs(self.derivatives(tt)[order]).max())
            )
        out["displacement"] = abs(float(self.distance))
        return {name: out[name] for name in PEAK_NAMES}

    def integral_abs(self, order: int, samples: int = 200001) -> float:
        """∫|d^order s/dt^order| dt over the profile (trapezoidal on a dense grid)."""
        t = np.linspace(0.0, self.duration, samples)
        y = np.abs(self.derivatives(t)[order])
        return float(np.sum((y[1:] + y[:-1]) * 0.5 * np.diff(t)))
