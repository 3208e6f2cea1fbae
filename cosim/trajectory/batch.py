"""Vectorised planning of many 1-D profiles at once (arrays of distances, limits, periods).

The same closed form as :func:`cosim.trajectory.windows.optimal_windows`, on numpy arrays:
one pass of array arithmetic plus a few Newton sweeps for the cubic/quartic roots.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .family import SmoothProfile
from .limits import LIMIT_NAMES
from .windows import Windows


@dataclass(frozen=True)
class BatchPlan:
    """Per-plan arrays: ``period``, ``gain``, ``widths`` (N, 4), ``duration``, ``distance``."""

    distance: np.ndarray
    period: np.ndarray
    gain: np.ndarray
    widths: np.ndarray

    @property
    def duration(self) -> np.ndarray:
        return self.period + self.widths.sum(axis=1)

    def __len__(self) -> int:
        return self.distance.size

    def profile(self, i: int) -> SmoothProfile:
        """The i-th plan as a profile."""
        w = Windows(float(self.period[i]), float(self.gain[i]), tuple(map(float, self.widths[i])))
        return SmoothProfile(float(self.distance[i]), w)


def _limit_array(value, n: int, name: str) -> np.ndarray:
    if value is None:
        return np.full(n, np.inf)
    arr = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()
    arr[np.isnan(arr)] = np.inf  # NaN marks "unbounded" in a column of limits
    if (arr <= 0).any():
        raise ValueError(f"{name} limits must be > 0 (or NaN/None for unbounded)")
    return arr


def _quadratic_root(b: np.ndarray, c: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore", over="ignore"):
        r = 2.0 * c / (b + np.sqrt(b * b + 4.0 * c))
    return np.where(np.isinf(c), np.inf, r)


def _shifted_root(b: np.ndarray, c: np.ndarray, n: int) -> np.ndarray:
    """Root y ≥ b of y**(n-1)(y - b) = c, Newton from above (see windows._shifted_root)."""
    finite = np.isfinite(c)
    cf = np.where(finite, c, 1.0)
    with np.errstate(divide="ignore", over="ignore"):
        y = b + np.minimum(cf ** (1.0 / n), cf / b ** (n - 1))
    for _ in range(60):
        yn2 = y ** (n - 2)
        f = yn2 * y * (y - b) - cf
        df = yn2 * (n * y - (n - 1) * b)
        step = f / df
        y = y - step
        if np.all(np.abs(step) <= 1e-15 * y):
            break
    return np.where(finite, np.where(cf > 0, y, b), np.inf)


def plan_batch(distance, period, **limits) -> BatchPlan:
    """Plan ``len(distance)`` time-optimal profiles at fixed periods.

    ``distance`` (non-zero) and ``period`` (> 0) are arrays (or scalars, broadcast); each limit
    keyword (velocity .. pop) is an array, a scalar or None (NaN entries = unbounded).
    """
    unknown = set(limits) - set(LIMIT_NAMES)
    if unknown:
        raise ValueError(f"unknown limit {sorted(unknown)}; accepted: {', '.join(LIMIT_NAMES)}")
    dist = np.atleast_1d(np.asarray(distance, dtype=float))
    n = dist.size
    if not np.all(np.isfinite(dist)) or np.any(dist == 0):
        raise ValueError("distance must be finite and non-zero everywhere")
    p = np.broadcast_to(np.asarray(period, dtype=float), (n,)).copy()
    if not np.all(np.isfinite(p)) or np.any(p <= 0):
        raise ValueError("period must be a finite number > 0 everywhere")
    lim = {name: _limit_array(limits.get(name), n, name) for name in LIMIT_NAMES}
    d = np.abs(dist)
    p2 = p * p
    snap_cap = np.minimum.reduce(
        [lim["snap"], lim["crackle"] * p / 2.0, lim["pop"] * p2 / (2.0 * np.pi)]
    )
    y0 = np.minimum.reduce(
        [
            snap_cap,
            lim["jerk"] / p,
            lim["acceleration"] / (2 * p2),
            lim["velocity"] / (8 * p2 * p),
            d / (64 * p2 * p2),
        ]
    )
    l1, l2, l3, l4 = lim["jerk"] / y0, lim["acceleration"] / y0, lim["velocity"] / y0, d / y0
    w1 = np.minimum.reduce(
        [
            l1,
            _quadratic_root(p, l2),
            _shifted_root(p, l3 / 2.0, 3) - p,
            _shifted_root(p, l4 / 8.0, 4) - p,
        ]
    )
    w1 = np.maximum(w1, p)
    b = p + w1
    w2 = np.minimum.reduce(
        [l2 / w1, _quadratic_root(b, l3 / w1), _shifted_root(b, l4 / (2.0 * w1), 3) - b]
    )
    w2 = np.maximum(w2, b)
    e = b + w2
    w12 = w1 * w2
    w3 = np.maximum(np.minimum(l3 / w12, _quadratic_root(e, l4 / w12)), e)
    w4 = l4 / (w12 * w3)
    return BatchPlan(dist, p, y0 / p, np.column_stack([w1, w2, w3, w4]))
