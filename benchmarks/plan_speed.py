"""Planner speed: µs per 1-D plan (the Python API — fixed P, free P, a settling time, a target
duration — and the batch planner) next to Ruckig's in the same run (ratios; goals: the Python
API at a fixed P <= 1.0x Ruckig's Python API, the batch planner <= 0.5x per plan; free P,
settling_time and duration= each <= 50 µs per plan), and evaluation throughput (samples/s
with all 7 derivatives, through the C evaluator of fmus/trajectory/cascade.c) as a ratio to a
numpy degree-5 polynomial measured in the same run (target: >= 5).

    python benchmarks/plan_speed.py [--plans 2000] [--batch 100000] [--samples 2000000]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from cosim.trajectory import Limits, plan
from cosim.trajectory.batch import plan_batch


def median_us(fn, items, repeat: int = 5) -> float:
    """Median over ``repeat`` rounds of the mean µs per call of ``fn`` over ``items``, in CPU
    time of this process (``time.process_time``: on a shared machine the wall clock also
    counts the time other processes hold the cores)."""
    rounds = []
    for _ in range(repeat):
        t0 = time.process_time()
        for item in items:
            fn(*item)
        rounds.append((time.process_time() - t0) / len(items) * 1e6)
    return statistics.median(rounds)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plans", type=int, default=2000)
    ap.add_argument("--batch", type=int, default=100_000)
    ap.add_argument("--samples", type=int, default=2_000_000)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    n = args.plans
    dist = 10 ** rng.uniform(-1, 2, n)
    v, a, j = (10 ** rng.uniform(-0.5, 1, n) for _ in range(3))
    period = 0.01
    cases = [
        (float(dist[i]), Limits(velocity=float(v[i]), acceleration=float(a[i]), jerk=float(j[i])))
        for i in range(n)
    ]

    ours = median_us(lambda d, lim: plan(d, lim, period=period), cases)
    print(f"smooth plan (Python API, V/A/J, fixed P): {ours:8.2f} µs per plan (median)")
    snap_cases = [
        (
            d,
            Limits(
                velocity=lim.velocity,
                acceleration=lim.acceleration,
                jerk=lim.jerk,
                snap=50.0,
                crackle=5000.0,
            ),
        )
        for d, lim in cases
    ]
    ours_all = median_us(lambda d, lim: plan(d, lim, period=period), snap_cases)
    print(f"smooth plan (Python API, V/A/J/S/C):      {ours_all:8.2f} µs per plan (median)")
    # the options that search (the same V/A/J/S/C cases; the crackle limit makes P finite)
    few = snap_cases[: max(50, n // 4)]
    targets = [(d, lim, 1.5 * plan(d, lim, period=period).duration) for d, lim in few]
    options = {
        "free P": median_us(lambda d, lim: plan(d, lim), few),
        "settling_time 12.5 ms": median_us(lambda d, lim: plan(d, lim, settling_time=0.0125), few),
        "duration= 1.5 T_min": median_us(
            lambda d, lim, target: plan(d, lim, period=period, duration=target), targets
        ),
        "sine_at='snap'": median_us(
            lambda d, lim: plan(d, lim, period=period, sine_at="snap"), few
        ),
        "sine_at='snap', free P": median_us(lambda d, lim: plan(d, lim, sine_at="snap"), few),
    }
    for name, us in options.items():
        verdict = "meets" if us <= 50.0 else "MISSES"
        print(
            f"smooth plan, {name + ':':24s} {us:8.2f} µs per plan (median; {us / ours_all:5.2f}x "
            f"fixed P; {verdict} the 50 µs target)"
        )

    try:
        from ruckig import InputParameter, Ruckig, Trajectory
    except ImportError:
        print("ruckig not installed: no reference figure")
        ruckig_us = None
    else:
        otg, traj = Ruckig(1), Trajectory(1)

        def ruckig_plan(d, lim):
            inp = InputParameter(1)
            inp.current_position, inp.target_position = [0.0], [d]
            inp.max_velocity = [lim.velocity]
            inp.max_acceleration = [lim.acceleration]
            inp.max_jerk = [lim.jerk]
            otg.calculate(inp, traj)

        ruckig_us = median_us(ruckig_plan, cases)
        print(f"ruckig (jerk-limited, same cases, via Python): {ruckig_us:8.2f} µs per plan")
        print(f"  ratio smooth / ruckig: fixed P {ours / ruckig_us:.2f}", end="")
        print(f", V/A/J/S/C {ours_all / ruckig_us:.2f}", end="")
        for name, us in options.items():
            print(f", {name} {us / ruckig_us:.2f}", end="")
        print()
        for name, us in (("V/A/J", ours), ("V/A/J/S/C", ours_all)):
            verdict = "meets" if us <= ruckig_us else "MISSES"
            ratio = us / ruckig_us
            print(f"  Python API, {name}, fixed P: {ratio:.2f}x Ruckig ({verdict} <= 1.0x)")

    m = args.batch
    bd = 10 ** rng.uniform(-1, 2, m)
    bv, ba, bj = (10 ** rng.uniform(-0.5, 1, m) for _ in range(3))
    plan_batch(bd[:100], period, velocity=bv[:100], acceleration=ba[:100], jerk=bj[:100])
    rounds = []
    for _ in range(5):  # CPU time, as the per-plan figures above
        t0 = time.process_time()
        plan_batch(bd, period, velocity=bv, acceleration=ba, jerk=bj, snap=50.0)
        rounds.append((time.process_time() - t0) / m * 1e6)
    batch_us = statistics.median(rounds)
    print(
        f"batch planner ({m} plans): {batch_us:8.3f} µs per plan; "
        f"speed-up over the Python API: {ours / batch_us:.1f}x"
    )
    if ruckig_us is not None:
        verdict = "meets" if batch_us <= 0.5 * ruckig_us else "MISSES"
        print(f"  batch per plan: {batch_us / ruckig_us:.2f}x Ruckig ({verdict} <= 0.5x)")

    profile = plan(64.0, period=1.0)
    t = np.linspace(0.0, profile.duration, args.samples)
    profile.derivatives(t[:1000])
    # baseline in the same run: numpy evaluating one polynomial of degree 5 and its 6 derivatives
    coeffs = [np.polynomial.Polynomial([0, 0, 0, 10, -15, 6])]
    for _ in range(6):
        coeffs.append(coeffs[-1].deriv())
    x = t / profile.duration

    def polynomial() -> None:
        for c in coeffs:
            c(x)

    # best of 5 rounds each, interleaved (the machine is shared: the least disturbed round);
    # every round allocates its output, as a caller's call does
    ours, poly = [], []
    for _ in range(5):
        t0 = time.perf_counter()
        profile.derivatives(t)
        ours.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        polynomial()
        poly.append(time.perf_counter() - t0)
    rate, poly_rate = args.samples / min(ours), args.samples / min(poly)
    print(
        f"evaluation: {rate / 1e6:6.2f} M samples/s (all 7 derivatives, C evaluator); "
        f"numpy degree-5 polynomial baseline: {poly_rate / 1e6:6.2f} M samples/s "
        f"(ratio {rate / poly_rate:.2f}, target >= 5)"
    )
    one = [float(v) for v in np.linspace(0.0, profile.duration, 20001)]
    rounds = []
    for _ in range(5):
        t0 = time.perf_counter()
        for v in one:
            profile.evaluate(v)
        rounds.append((time.perf_counter() - t0) / len(one) * 1e6)
    print(f"one time (evaluate, the trajectory FMU's path): {min(rounds):6.3f} µs per call")


if __name__ == "__main__":
    main()
