"""Planning of many 1-D profiles at once (arrays of distances, limits, periods).

The closed form is the one of :func:`cosim.trajectory.windows.optimal_windows`, written once in
C (``traj_optimal_windows`` in ``fmus/trajectory/windows.c``); here it runs over the arrays in
one C loop (``traj_optimal_windows_many``), so each plan is bit-identical to the scalar one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cosim._native import ffi, lib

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
    try:
        arr = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()
    except (TypeError, ValueError):
        raise ValueError(
            f"{name} limits must be numbers > 0 (inf = unbounded), one or {n}, got {value!r}"
        ) from None
    bad = np.flatnonzero(~(arr > 0))  # also NaN
    if bad.size:
        raise ValueError(
            f"{name} limits must be > 0 (inf = unbounded), got {float(arr[bad[0]])!r} at index "
            f"{bad[0]}"
        )
    return arr


def plan_batch(distance, period, **limits) -> BatchPlan:
    """Plan ``len(distance)`` time-optimal profiles at fixed periods.

    ``distance`` (non-zero) and ``period`` (> 0) are arrays (or scalars, broadcast); each limit
    keyword (velocity .. pop) is an array, a scalar or None (``inf`` entries = unbounded; NaN
    is refused). Every plan is checked to be a finite member of the family (one line naming
    the first index that is not).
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
    bounds = np.column_stack([_limit_array(limits.get(name), n, name) for name in LIMIT_NAMES])
    bounds = np.ascontiguousarray(bounds)
    gain, widths = np.empty(n), np.empty((n, 4))
    lib.traj_optimal_windows_many(
        n,
        ffi.from_buffer("double[]", np.ascontiguousarray(dist)),
        ffi.from_buffer("double[]", bounds),
        ffi.from_buffer("double[]", p),
        ffi.from_buffer("double[]", gain, require_writable=True),
        ffi.from_buffer("double[]", widths, require_writable=True),
    )
    # the cheap part of traj_check_member over the arrays; the suspects checked in C
    area = gain * p * widths.prod(axis=1)
    suspect = ~(np.isfinite(area) & np.isfinite(gain) & (gain > 0)) | (
        np.abs(area - np.abs(dist)) > 1e-9 * np.abs(dist)
    )
    for i in np.flatnonzero(suspect):
        msg = ffi.new("char[256]")
        if lib.traj_check_member(float(dist[i]), float(p[i]), float(gain[i]),
                                 widths[i].tolist(), 4, msg, 256):  # fmt: skip
            raise ValueError(f"plan {i}: {ffi.string(msg).decode()} (period {float(p[i])!r} s)")
    return BatchPlan(dist, p, gain, widths)
