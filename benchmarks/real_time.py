"""Pacing error of ``cosim run --real-time``: how late communication points are at 1 ms steps.

    .venv/bin/python benchmarks/real_time.py [--seconds 3] [--step 0.001] [--factor 1]

Runs a two-gain loop (the cheapest FMUs: the master's own cost) and the quad cube mission,
paced, in the Python and the C loop, and prints the share of late steps, the median, 99th
percentile and worst lateness, and the longest run of late steps (run.json's
stats.real_time), beside the unpaced run's wall time per step (run.json's wall time of the
master, start-up included) measured in the same run.
"""

from __future__ import annotations

import argparse

import cosim


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--step", type=float, default=0.001)
    ap.add_argument("--factor", type=float, default=1.0)
    a = ap.parse_args()
    ring = cosim.scenario("ring", {"src": {"kind": "gain", "parameters": {"offset": 1.0}},
                                   "g": {"kind": "gain"}},
                          ["src.y -> g.u", "g.y ~> src.u"], step=a.step,
                          stop_time=a.seconds)  # fmt: skip
    quad = cosim.load_scenario("quad_cube").with_(stop_time=a.seconds, step=a.step)
    print(f"{'scenario':10s} {'loop':7s} {'free us/step':>12s} {'late %':>7s} {'p50 us':>7s} "
          f"{'p99 us':>7s} {'worst ms':>8s} {'run':>4s}")
    for sc in (ring, quad):
        for backend in ("python", "native"):
            f = cosim.simulate(sc, backend=backend)
            free = f.metrics.get("wall_time_s", float("nan")) / sc.n_steps
            r = cosim.simulate(sc, backend=backend, real_time=a.factor)
            s = r.record.stats["real_time"]
            print(f"{sc.name:10s} {backend:7s} {free * 1e6:12.1f} "
                  f"{100 * s['late_steps'] / s['steps']:7.2f} {s['p50_lateness_s'] * 1e6:7.1f} "
                  f"{s['p99_lateness_s'] * 1e6:7.1f} {s['worst_lateness_s'] * 1e3:8.3f} "
                  f"{s['longest_late_run']:4d}")


if __name__ == "__main__":
    main()
