"""Suppression speed: µs per plan with one and two suppressed frequencies (exact cancellation)
and with robust modes (damping, a ±2 % band, a 1 mm target), beside the fixed-P plan of the
same moves in the same run (the ratio is what to compare across machines; the issue's goal is
≤ 50 µs per plan).

    python benchmarks/suppress_speed.py [--plans 40] [--repeat 3]

Each plan's best of the rounds, then the median and mean over the moves.

The moves: random distances 0.1–100 m, V/A/J limits 10^-0.5 .. 10, P = 0.01 s; the modes:
ω = 2π/(0.6 .. 3 s) (a crane's pendulum range), a second one at 2.3 ω.
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np

from cosim.trajectory import Limits, plan
from cosim.trajectory.suppression import Mode


def per_plan_us(fn, items, repeat: int) -> tuple[float, float]:
    """Median and mean over ``items`` of each plan's best time over ``repeat`` rounds [µs]
    (the best of the rounds drops the pauses other processes cause on a shared machine)."""
    best = [math.inf] * len(items)
    for _ in range(repeat):
        for j, item in enumerate(items):
            t0 = time.perf_counter()
            fn(*item)
            best[j] = min(best[j], time.perf_counter() - t0)
    us = [1e6 * b for b in best]
    return statistics.median(us), statistics.fmean(us)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plans", type=int, default=40)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    n = args.plans
    dist = 10 ** rng.uniform(-1, 2, n)
    v, a, j = (10 ** rng.uniform(-0.5, 1, n) for _ in range(3))
    omega = 2 * np.pi / rng.uniform(0.6, 3.0, n)
    period = 0.01
    cases = [
        (float(dist[i]), Limits(velocity=float(v[i]), acceleration=float(a[i]),
                                jerk=float(j[i])), float(omega[i]))
        for i in range(n)
    ]  # fmt: skip

    def robust(w):
        return Mode(w, zeta=0.02, band=0.02, residual=1e-3)

    runs = {
        "fixed P (no suppression)": lambda d, lim, w: plan(d, lim, period=period),
        "1 frequency, exact": lambda d, lim, w: plan(d, lim, period=period, suppress=[w]),
        "2 frequencies, exact": lambda d, lim, w: plan(
            d, lim, period=period, suppress=[w, 2.3 * w]
        ),
        "1 robust mode (ζ 0.02, ±2 %, 1 mm)": lambda d, lim, w: plan(
            d, lim, period=period, suppress=[robust(w)]
        ),
        "2 robust modes": lambda d, lim, w: plan(
            d, lim, period=period, suppress=[robust(w), robust(2.3 * w)]
        ),
    }
    # a target the options cannot meet is a one-line refusal: count those separately
    results = {}
    for name, fn in runs.items():
        refused = 0

        def call(d, lim, w, fn=fn):
            nonlocal refused
            try:
                fn(d, lim, w)
            except ValueError:
                refused += 1

        results[name] = (*per_plan_us(call, cases, args.repeat), refused // args.repeat)
    fixed = results["fixed P (no suppression)"][0]
    print(f"{n} moves, each plan's best of {args.repeat} rounds")
    print("| plan | median µs per plan | mean µs | median × fixed P | refused (target unmet) |")
    print("|---|---|---|---|---|")
    for name, (median, mean, refused) in results.items():
        print(f"| {name} | {median:.1f} | {mean:.1f} | {median / fixed:.1f} | {refused} |")


if __name__ == "__main__":
    main()
