"""Rotor currents at a replan junction (issue 34, item 4): the x500 quad of
cosim/scenarios/quad_cube.toml (geometric controller, four BLDC motors with their ESC speed
loops, rigid body) flies a reference in x that changes its target mid-flight, three ways,
each played through the same table FMU (fmus/table) at the 1 ms step:

- replan: the smooth family's replan from the state in flight (``plan_from`` from position ..
  pop: what the trajectory FMU's replan computes, tests/test_trajectory_replan.py), continuous
  through pop at the junction;
- stop-and-go: the first motion finished, then a rest-to-rest plan to the new target;
- Ruckig: up to the junction the same smooth motion, then Ruckig's time-optimal jerk-limited
  replan from its position, velocity and acceleration (same velocity, acceleration and jerk
  limits; its jerk jumps at the junction and at every switch; its jerk fed forward from the
  1 ms samples, its snap as 0; and again with position, velocity and acceleration only, its
  jerk not fed forward, as a jerk-limited setpoint stream would be flown).

Printed per way: the time to reach the new target, and the motors' |di/dt| (A/s, the largest
of the four, from the 1 ms current samples) in the 0.3 s after its junction against the 0.3 s
before it (stop-and-go: where the second motion starts from rest), over the whole flight, and
the range of the currents within 0.3 s of the junction.

    python benchmarks/replan_junction.py [--to -1.0] [--at 0.45]
"""

from __future__ import annotations

import argparse
import math
import re
import tempfile
from pathlib import Path

import numpy as np

import cosim
from cosim.spec import parse_scenario
from cosim.trajectory import Limits, State, plan, plan_from

PERIOD = 0.2
LIMITS = Limits(2.0, 3.0, 4.0, 20.0, 50.0, 1000.0)  # velocity .. pop (m, s): a multirotor axis
STEP = 0.001
SCENARIO = Path(cosim.__file__).parent / "scenarios" / "quad_cube.toml"


def smooth_way(first, t_r: float, goal: float):
    """The first motion up to t_r, then plan_from from its state (pop included)."""
    replan = plan_from(State(*first.derivatives(t_r)), State(goal), LIMITS, period=PERIOD)

    def at(t):
        t = np.asarray(t)
        return np.where(t < t_r, first.derivatives(t), replan.derivatives(t - t_r))

    return at, t_r + replan.duration


def stop_and_go(first, goal: float):
    second = plan(goal - first.distance, LIMITS, period=PERIOD)

    def at(t):
        t = np.asarray(t)
        after = second.derivatives(t - first.duration)
        after[0] += first.distance
        return np.where(t < first.duration, first.derivatives(t), after)

    return at, first.duration + second.duration


def ruckig_way(first, t_r: float, goal: float, ruckig, feed_jerk: bool = True):
    now = first.derivatives(t_r)
    otg, inp, traj = ruckig.Ruckig(1), ruckig.InputParameter(1), ruckig.Trajectory(1)
    inp.current_position, inp.current_velocity = [float(now[0])], [float(now[1])]
    inp.current_acceleration = [float(now[2])]
    inp.target_position, inp.target_velocity, inp.target_acceleration = [goal], [0.0], [0.0]
    inp.max_velocity, inp.max_acceleration = [LIMITS.velocity], [LIMITS.acceleration]
    inp.max_jerk = [LIMITS.jerk]
    if otg.calculate(inp, traj) != ruckig.Result.Working:
        raise SystemExit("Ruckig refused the replan")

    def at(t):
        t = np.asarray(t, dtype=float)
        out = first.derivatives(np.minimum(t, t_r))
        late = t >= t_r
        for i in np.flatnonzero(late):
            p, v, a = traj.at_time(min(t[i] - t_r, traj.duration))[:3]
            out[0, i], out[1, i], out[2, i] = p[0], v[0], a[0]
        # jerk from the samples (piecewise constant: exact between switches), snap 0
        acc = out[2, late]
        jerk = np.append(np.diff(acc) / STEP, 0.0)
        out[3, late], out[4:, late] = (jerk if feed_jerk else 0.0), 0.0
        return out

    return at, t_r + traj.duration


def fly(way, stop: float, folder: Path, name: str):
    """The quad following `way` in x (y, z, yaw held at 0): time, motor currents (4, n)."""
    t = np.arange(int(round(stop / STEP)) + 1) * STEP
    ref = way(t)
    table = folder / f"{name}.csv"
    rows = np.column_stack([t, ref[0], ref[1], ref[2], ref[3], ref[4]])
    np.savetxt(table, rows, delimiter=",", header="t,x,vx,ax,jx,sx", comments="", fmt="%.17g")
    text = SCENARIO.read_text()
    text = re.sub(r"^stop_time = .*$", f"stop_time = {stop!r}", text, flags=re.M)
    text = re.sub(r'^ *"trajectory\.[a-z]+ -> controller\.[a-z_]+",\n', "", text, flags=re.M)
    text = text.replace(
        "connections = [\n",
        "connections = [\n"
        + "".join(
            f'  "reference.y{k} -> controller.{c}",\n'
            for k, c in enumerate(("x_ref", "vx_ref", "ax_ref", "jx_ref", "sx_ref"), start=1)
        ),
    )
    text = re.sub(
        r"\[components\.trajectory\]\nkind = \"trajectory\"\nparameters = .*\n",
        f'[components.reference]\nkind = "table"\nparameters = {{ file = "{table}" }}\n',
        text,
    )
    text = re.sub(r"^reference = .*$", 'reference = ["reference.y1"]', text, flags=re.M)
    text = re.sub(r"^flown = .*$", 'flown = ["body.x"]', text, flags=re.M)
    text = re.sub(r"^(output =|\[bus\]|mode = \"peer\"|connect =|listen =|publish_every =).*\n",
                  "", text, flags=re.M)  # fmt: skip
    text = text.replace("record = [\n", 'record = [\n  "body.x",\n')
    path = folder / f"{name}.toml"
    path.write_text(text)
    result = cosim.simulate(parse_scenario(text, path), backend="native")
    if not result.ok:
        raise SystemExit(f"{name}: {result.error}")
    currents = np.array([result[f"motor_{k}.current"] for k in range(1, 5)])
    return np.asarray(result.time), currents, np.asarray(result["body.x"])


def didt(time, currents, lo: float, hi: float) -> float:
    """max over the motors of |di/dt| between lo and hi [s] (A/s)."""
    rate = np.abs(np.diff(currents, axis=1)) / np.diff(time)
    mid = 0.5 * (time[1:] + time[:-1])
    keep = (mid >= lo) & (mid <= hi)
    return float(rate[:, keep].max())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--distance", type=float, default=4.0, help="the first motion (m)")
    ap.add_argument("--to", type=float, default=-1.0, help="the new target (m)")
    ap.add_argument("--at", type=float, default=0.45, help="the junction, as a fraction of "
                    "the first motion")  # fmt: skip
    args = ap.parse_args()
    first = plan(args.distance, LIMITS, period=PERIOD)
    t_r = round(args.at * first.duration / STEP) * STEP  # on a step
    ways = {"replan (ours)": smooth_way(first, t_r, args.to),
            "stop-and-go": stop_and_go(first, args.to)}  # fmt: skip
    try:
        import ruckig
    except ImportError:
        ruckig = None
        print("Ruckig is not installed: its replan is not flown")
    if ruckig is not None:
        ways["Ruckig replan"] = ruckig_way(first, t_r, args.to, ruckig)
        ways["Ruckig, no jerk"] = ruckig_way(first, t_r, args.to, ruckig, feed_jerk=False)
    stop = math.ceil(max(end for _, end in ways.values()) + 2.0)  # whole seconds: whole steps
    print(
        f"x500 quad, x: {args.distance} m rest to rest (P = {PERIOD} s, limits {LIMITS}); "
        f"at t = {t_r:.3f} s the target becomes {args.to} m; {stop:.1f} s flown, 1 ms step"
    )
    with tempfile.TemporaryDirectory() as tmp:
        for name, (way, end) in ways.items():
            j = first.duration if name == "stop-and-go" else t_r  # its junction
            time, currents, x = fly(way, stop, Path(tmp), re.sub(r"\W+", "_", name))
            before = didt(time, currents, j - 0.3, j)
            after = didt(time, currents, j, j + 0.3)
            whole = didt(time, currents, 0.5, stop)
            err = float(np.abs(x[time > end + 1.0] - args.to).max())
            near = (time >= j - 0.3) & (time <= j + 0.3)
            span = float(np.ptp(currents[:, near], axis=1).max())
            print(
                f"{name:15s} at the target {end:6.3f} s; max |di/dt| [A/s]: 0.3 s before the "
                f"junction {before:8.1f}, 0.3 s after {after:8.1f}, whole flight "
                f"{whole:8.1f}; current range within 0.3 s of it {span:6.3f} A; "
                f"|x - target| 1 s after the end {err:.1e} m"
            )
    if not math.isfinite(t_r):
        raise SystemExit("no junction")


if __name__ == "__main__":
    main()
