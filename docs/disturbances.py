"""The cube mission under wind and a motor fault (the table in docs/physics.md), printed as
Markdown: a thin caller of ``cosim.paper.disturbances``, where the closed loop, the
disturbances and the metrics are defined (``cosim paper`` writes the same table into its
report, section "Disturbances").

    .venv/bin/python docs/disturbances.py               # the table (about 11 s of CPU)
    .venv/bin/python docs/disturbances.py --only wind   # its wind rows
    .venv/bin/python docs/disturbances.py --only faults # its motor-fault rows
    .venv/bin/python docs/disturbances.py --scale 0.25  # a 16 m cube (peak 3.5 m/s)
    .venv/bin/python docs/disturbances.py --quick       # 10 s of the mission, no faults
"""

from __future__ import annotations

import argparse
import datetime
import math
import time

from cosim.paper.disturbances import LEVELS, REFERENCES, DisturbanceSetup, FlightRunner, flights


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="10 s of the mission, no faults")
    ap.add_argument("--only", choices=("wind", "faults"), help="one half of the table")
    ap.add_argument(
        "--scale",
        type=float,
        default=1.0,
        help="of the cube's 64 m edge (default 1: the paper's mission)",
    )
    args = ap.parse_args(argv)
    setup = DisturbanceSetup(
        scale=args.scale,
        duration=10.0 if args.quick else None,
        levels=() if args.only == "faults" else LEVELS,
        losses=() if args.quick or args.only == "wind" else (0.2, 0.4, 0.6),
    )
    start = time.perf_counter()
    print(
        f"# measured {datetime.date.today().isoformat()}, docs/disturbances.py "
        f"({'10 s, quick' if args.quick else 'the whole 34 s mission'}, cube edge "
        f"{64 * args.scale:g} m, 1 ms steps)\n"
    )
    print(
        "| disturbance | reference | error RMS / max [m] | peak tilt [deg] | rotor accel. "
        "RMS / peak [rad/s²] | di/dt RMS [A/s] | mixer saturated [ms] | recovery [s] |"
    )
    print("|---|---|---|---|---|---|---|---|")
    run = FlightRunner()
    for f in flights(setup):
        if args.only == "faults" and not f.loss:
            continue  # the calm row belongs to the wind half
        r = run(f)
        if r.error:
            raise SystemExit(f"docs/disturbances.py: {f.row}, {f.reference}: {r.error}")
        m = r.metrics
        rec = "" if not f.loss else ("never" if math.isinf(m["recovery"])
                                     else f"{m['recovery']:.2f}")  # fmt: skip
        print(f"| {f.row} | {REFERENCES[f.reference]} | {m['rms']:.3f} / {m['max']:.3f} | "
              f"{m['tilt']:.1f} | {m['wdot_rms']:.0f} / {m['wdot_max']:.0f} | "
              f"{m['didt_rms']:.0f} | {int(m['saturated'])} | {rec} |", flush=True)  # fmt: skip
    print(f"\n({time.perf_counter() - start:.0f} s)")


if __name__ == "__main__":
    main()
