"""The smooth family's duration against the true minimum time under the same limits, by move
length: the table of docs/planner.md ("Optimality: the gap to the true minimum time").

Run: ``python docs/optimality_gap.py [intervals]`` (at least 200 intervals, and at least 8 per
period P of the family's profile: long moves need long grids; a few minutes on one core). The
reference is :func:`cosim.trajectory.optimal.minimum_time` (an LP on a uniform grid); its grid
error (N against N/2) is printed beside each gap.
"""

from __future__ import annotations

import math
import sys

from cosim.trajectory import Limits, plan
from cosim.trajectory.optimal import family_gap, minimum_time

#: a small multirotor's limits (the issue's drone move): m/s .. m/s⁶
DRONE = Limits(velocity=2.0, acceleration=3.0, jerk=10.0, snap=50.0, crackle=500.0, pop=5000.0)
#: the same up to snap (crackle and pop unbounded): for the reduced family with the sine at snap
TO_SNAP = Limits(velocity=2.0, acceleration=3.0, jerk=10.0, snap=50.0)
DISTANCES = (0.01, 0.1, 0.5, 1.0, 2.0, 5.0, 10.0, 50.0)


def main(intervals: int = 200) -> None:
    print("| D (m) | N | family (s) | minimum (s) | gap | grid error | minimum at the family's own "
          "peaks (s) | gap | sine at snap (s) | minimum to snap (s) | gap |")  # fmt: skip
    print("|---" * 11 + "|")
    for d in DISTANCES:
        family = plan(d, DRONE)
        n = max(intervals, 2 * math.ceil(4 * family.duration / family.period))
        g = family_gap(d, DRONE, intervals=n)
        own = Limits(**{k: v for k, v in family.peaks().items() if k != "displacement"})
        m_own = minimum_time(d, own, intervals=n, upper=g.family, coarse=False)
        s = family_gap(d, TO_SNAP, sine_at="snap", intervals=n, coarse=False)
        print(
            f"| {d:g} | {n} | {g.family:.4g} | {g.reference.duration:.4g} | +{100 * g.ratio:.1f} % "
            f"| {g.reference.grid_error:.1e} | {m_own.duration:.4g} | "
            f"+{100 * (g.family / m_own.duration - 1):.1f} % | {s.family:.4g} | "
            f"{s.reference.duration:.4g} | +{100 * s.ratio:.1f} % |",
            flush=True,
        )


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 200)
