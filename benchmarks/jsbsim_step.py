"""Time one 1 ms step of JsbsimBody against MultirotorBody in the same process.

Prints µs per step of each (best of 5 repeats of 2000 steps with rotor speeds that change every
step, and with speeds held constant) and the ratio JSBSim / RK4. Usage:
``python benchmarks/jsbsim_step.py [--steps N] [--substep S]``.
"""

from __future__ import annotations

import argparse
import math
import time

from cosim.models.jsbsim_body import JsbsimBody
from cosim.models.multirotor import MultirotorBody, x500


def per_step(body, inputs, repeats: int) -> float:
    best = math.inf
    n = len(inputs)
    for _ in range(repeats):
        body.reset()
        t0 = time.perf_counter()
        for u in inputs:
            body.step(1e-3, **u)
        best = min(best, (time.perf_counter() - t0) / n)
    return best * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--substep", type=float, default=1e-3, help="max_substep [s]")
    args = parser.parse_args()
    af = x500(max_substep=args.substep)
    w = af.hover_omega()
    varying = [
        {f"omega_{i + 1}": w * (1 + 0.02 * math.sin(0.01 * k + i)) for i in range(4)}
        for k in range(args.steps)
    ]
    held = [{f"omega_{i + 1}": w for i in range(4)}] * args.steps
    print(f"1 ms steps, max_substep {args.substep:g} s, best of {args.repeats}")
    for name, inputs in (("changing rotor speeds", varying), ("held rotor speeds", held)):
        rk4 = per_step(MultirotorBody(af), inputs, args.repeats)
        jsb = per_step(JsbsimBody(af), inputs, args.repeats)
        print(
            f"{name:22s} MultirotorBody {rk4:7.1f} us/step  JsbsimBody {jsb:7.1f} us/step  "
            f"ratio {jsb / rk4:5.2f}"
        )


if __name__ == "__main__":
    main()
