"""Choice of the pop period P: fixed, an integer multiple of an actuator settling time, or free.

The paper (section 4) ties P to the actuator: P equals the settling time of the rotor-speed
transient (eq. 11) or an integer multiple of it. When P is not tied, a crackle or pop limit
keeps the optimum finite (with G ≤ C/2 the snap peak G·P vanishes as P → 0, and the duration is
at least 16 P), and P is chosen to minimise the duration.

The planner searches in C (``traj_free_period`` and ``traj_best_multiple``,
fmus/trajectory/windows.c, bound by :mod:`.windows`), relying on log T being convex in log P.
The functions here assume nothing about the shape of T(P) — a scan of 200 periods and a
golden section, every candidate multiple compared — and are the tests' reference for those
searches (tests/test_planner_properties.py).
"""

from __future__ import annotations

import math
from collections.abc import Callable

#: golden ratio conjugate
_INVPHI = (math.sqrt(5.0) - 1.0) / 2.0


def best_multiple(
    duration_of: Callable[[float], float], settling_time: float, floor: float = 16.0
) -> float:
    """The integer multiple n·Ts (n ≥ 1) of the settling time with the shortest duration.

    Every duration is at least ``floor``·P (16 P for the paper's four boxes, 2^k P for k), so
    multiples beyond the best duration / floor are never
    better; all candidates up to that bound are compared (coarsely, then exhaustively around
    the best, when there are very many).
    """
    best_n, best_t = 1, duration_of(settling_time)
    n_max = int(best_t / (floor * settling_time)) + 1
    if n_max <= 4096:
        candidates = range(2, n_max + 1)
    else:
        coarse = sorted({int(round(1.01**k)) for k in range(int(math.log(n_max, 1.01)) + 2)})
        for n in coarse:
            if n > n_max:
                break
            t = duration_of(n * settling_time)
            if t < best_t:
                best_n, best_t = n, t
        lo, hi = max(2, int(best_n / 1.05) - 1), min(n_max, int(best_n * 1.05) + 2)
        candidates = range(lo, hi + 1)
    for n in candidates:
        if floor * n * settling_time >= best_t:
            break
        t = duration_of(n * settling_time)
        if t < best_t:
            best_n, best_t = n, t
    return best_n * settling_time


def free_period(
    duration_of: Callable[[float], float], guess: float = 1.0, floor: float = 16.0
) -> float:
    """The period minimising the duration, when a crackle or pop limit makes it finite.

    A log-spaced scan of (0, T(guess)/floor] (every duration is at least floor·P, so no period
    above that can beat ``guess``), then a golden-section refinement of the best bracket in
    log P.
    """
    p_hi = duration_of(guess) / floor
    logs = [math.log(p_hi) + k * math.log(1e-9) / 199 for k in range(200)][::-1]
    values = [duration_of(math.exp(x)) for x in logs]
    i = min(range(len(values)), key=values.__getitem__)
    a = logs[max(i - 1, 0)]
    b = logs[min(i + 1, len(logs) - 1)]
    c = b - _INVPHI * (b - a)
    d = a + _INVPHI * (b - a)
    fc, fd = duration_of(math.exp(c)), duration_of(math.exp(d))
    for _ in range(200):
        if abs(b - a) < 1e-13:
            break
        if fc < fd:
            b, d, fd = d, c, fc
            c = b - _INVPHI * (b - a)
            fc = duration_of(math.exp(c))
        else:
            a, c, fc = c, d, fd
            d = a + _INVPHI * (b - a)
            fd = duration_of(math.exp(d))
    best = min((values[i], logs[i]), (fc, c), (fd, d))
    return math.exp(best[1])
