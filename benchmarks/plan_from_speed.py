"""Planning from any state: µs per 1-D plan_from against Ruckig's Python API on the same random
start/target/limit sets (Ruckig jerk-limited: it takes no snap .. pop limits), measured in the
same run (goal: <= 2x Ruckig), and the durations on thousands of cases (issue 34, item 2):

- against a numerical optimum of the same construction: the brake as built, then the
  velocity-boundary part's vc over a dense grid (every ramp from the closed form; ratio >= 1
  means the planner's own search found the construction's optimum);
- against finishing the motion in progress and planning rest to rest from its end
  (``plan_from`` from the state alone, and ``plan_from_motion`` which includes that
  candidate: its ratio is <= 1 by construction);
- against Ruckig's time-optimal jerk-limited duration (ours is longer: smooth to pop);
- refusals: starts drawn uniformly within the limits (velocity .. crackle, pop 0), each either
  planned, or shown infeasible (every motion within the limits leaves them: the
  fastest-descent bound below), or refused without being shown infeasible; the refused ones
  classed by the brake stage that fails (the lowest order whose start value, set to 0 with
  every higher one, makes the start plannable);
- synchronised axes (``plan_from_axes``): random 3-axis requests (starts at up to ±0.5 V and
  ±0.3 A, targets within ±3 m at rest or moving at up to ±0.5 V, P = 0.5 s): refusals, and
  how often and by how much the common duration exceeds the slowest axis's minimum.

- against the previous library (``--baseline REV``, by default 95651a5, the last before the
  closed-form ramps): its ``fmus/trajectory/from_state.c`` at that revision (``git show``)
  compiled with the tree's other sources and loaded beside the current one: the C search's µs
  of both in the same run, and how many of the study's durations changed and by how much.

    python benchmarks/plan_from_speed.py [--plans 1000] [--cases 3000] [--grid 4001]
                                         [--starts 2000] [--requests 1000] [--baseline REV]
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import cffi
import numpy as np
from plan_speed import median_us  # the same timing as the planner's benchmark (this folder)

from cosim import _csources
from cosim._native import ffi, lib
from cosim.trajectory import Limits, State, plan, plan_from, plan_from_axes, plan_from_motion

PERIOD = 0.2
BASE = (2.0, 3.0, 4.0, 20.0, 50.0, 1000.0)  # velocity .. pop (m, s): a multirotor axis


def cases(n: int, seed: int):
    """(motion, t0, start state, target, limits): the start on a rest-to-rest motion of the
    family (so Ruckig's acceleration bound holds there too), limits scaled at random."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        s = 10 ** rng.uniform(-0.5, 0.5)
        limits = Limits(*(b * s for b in BASE))
        motion = plan(rng.uniform(-10, 10), limits, period=PERIOD)
        t0 = rng.uniform(0, motion.duration)
        start = motion.derivatives(t0)
        target = State(rng.uniform(-10, 10), rng.uniform(-1, 1) * limits.velocity)
        out.append((motion, t0, start, target, limits))
    return out


def ruckig_setup(ruckig):
    otg, inp, traj = ruckig.Ruckig(1), ruckig.InputParameter(1), ruckig.Trajectory(1)

    def solve(start, target, limits) -> float:
        inp.current_position = [float(start[0])]
        inp.current_velocity = [float(start[1])]
        inp.current_acceleration = [float(start[2])]
        inp.target_position = [target.position]
        inp.target_velocity = [target.velocity]
        inp.target_acceleration = [0.0]
        inp.max_velocity = [limits.velocity]
        inp.max_acceleration = [limits.acceleration]
        inp.max_jerk = [limits.jerk]
        if otg.calculate(inp, traj) != ruckig.Result.Working:
            return math.nan
        return traj.duration

    return solve


def c_calls(timed) -> tuple[float, float, float]:
    """µs per C call through cffi on the same cases (arrays made beforehand): the search alone
    (``traj_plan_from_deferred``: what ``plan_from`` calls), the search and the build
    (``traj_plan_from``: the C library's and the FMU's call), and the build of a searched plan
    (``traj_from_complete``: what the first evaluation of a ``plan_from`` profile costs)."""
    args = search_args(timed)
    plan, built, msg = ffi.new("traj_from_plan *"), ffi.new("traj_from_plan *"), ffi.NULL
    pending = [ffi.new("traj_from_plan *") for _ in args]
    for p, (s, t, b) in zip(pending, args, strict=True):
        lib.traj_plan_from_deferred(s, t, b, PERIOD, 0.0, p, msg, 0)
    search = median_us(lambda s, t, b: lib.traj_plan_from_deferred(s, t, b, PERIOD, 0.0, plan,
                                                                   msg, 0), args)  # fmt: skip
    whole = median_us(lambda s, t, b: lib.traj_plan_from(s, t, b, PERIOD, 0.0, plan, msg, 0),
                      args)  # fmt: skip
    build = median_us(lambda p: lib.traj_from_complete(p, built, msg, 0),
                      [(p,) for p in pending])  # fmt: skip
    return search, whole, build


def baseline_library(rev: str, folder: Path):
    """The C library with ``fmus/trajectory/from_state.c`` as it was at ``rev`` (the tree's
    other C sources as they are), loaded beside the current one; None (and why, printed) when
    git or a C compiler is missing or the revision is unknown."""
    root = Path(__file__).resolve().parent.parent
    if shutil.which("git") is None or shutil.which("gcc") is None:
        print("no baseline: git and gcc are needed")
        return None
    old = subprocess.run(["git", "-C", str(root), "show", f"{rev}:fmus/trajectory/from_state.c"],
                         capture_output=True, text=True)  # fmt: skip
    if old.returncode != 0:
        print(f"no baseline: {old.stderr.strip().splitlines()[0]}")
        return None
    fmus = _csources.FMUS
    src = folder / "from_state.c"
    src.write_text(old.stdout)
    out = folder / "libbaseline.so"
    others = ["common/cosim_model.c", "trajectory/cascade.c", "trajectory/windows.c"]
    subprocess.run(["gcc", *_csources.CFLAGS, "-fPIC", "-shared", "-Wl,-Bsymbolic",
                    f"-I{fmus / 'trajectory'}", f"-I{fmus}", "-o", str(out), str(src),
                    *(str(fmus / o) for o in others), "-lm"],
                   check=True, capture_output=True, text=True, timeout=300)  # fmt: skip
    abi = cffi.FFI()  # (the extension's own ffi.dlopen binds these names to the extension)
    abi.cdef(
        "int traj_plan_from_deferred(const double *, const double *, const double *, double,"
        " double, void *, char *, size_t);"
        "int traj_plan_from_deferred_values(double, double, double, double, double, double,"
        " double, double, double, double, double, double, double, double, double, double,"
        " double, void *, char *, size_t);"
    )
    return abi.dlopen(str(out))


def search_args(timed):
    """The timed cases as the C search's arguments (arrays made beforehand)."""
    args = []
    for _, _, start, target, lim in timed:
        args.append((ffi.new("double[7]", [float(x) for x in start]),
                     ffi.new("double[2]", [target.position, target.velocity]),
                     ffi.new("double[6]", [lim.velocity, lim.acceleration, lim.jerk, lim.snap,
                                           lim.crackle, lim.pop])))  # fmt: skip
    return args


def durations(library, study) -> list[float]:
    """The minimal duration of each study case by ``library``'s search (nan: refused)."""
    plan, out = ffi.new("traj_from_plan *"), []
    for _, _, start, target, lim in study:
        rc = library.traj_plan_from_deferred_values(
            *(float(x) for x in start), target.position, target.velocity, lim.velocity,
            lim.acceleration, lim.jerk, lim.snap, lim.crackle, lim.pop, PERIOD, 0.0, plan,
            ffi.NULL, 0,
        )  # fmt: skip
        out.append(math.nan if rc else plan.duration)
    return out


def compare_baseline(old, timed, study) -> None:
    """The C search of the previous library against the current one (same run, interleaved
    rounds), and the study's durations of both."""
    args = search_args(timed)
    plan = ffi.new("traj_from_plan *")
    now, before = [], []
    for _ in range(3):
        for library, into in ((lib, now), (old, before)):
            f = library.traj_plan_from_deferred
            into.append(median_us(lambda s, t, b, f=f: f(s, t, b, PERIOD, 0.0, plan, ffi.NULL, 0),
                                  args, repeat=3))  # fmt: skip
    a, b = float(np.median(now)), float(np.median(before))
    print(f"the C search against the previous library (same run, 3 interleaved rounds): "
          f"{a:.2f} µs now, {b:.2f} µs before ({b / a:.2f}x faster)")  # fmt: skip
    new_d, old_d = np.array(durations(lib, study)), np.array(durations(old, study))
    refused = np.isnan(new_d) != np.isnan(old_d)
    both = ~np.isnan(new_d) & ~np.isnan(old_d)
    rel = (new_d[both] - old_d[both]) / old_d[both]
    changed = rel != 0.0
    longer = rel > 1e-12
    print(f"the {len(study)} study durations against the previous library: {int(changed.sum())} "
          f"changed (relative change min {rel.min():.2e}, max {rel.max():.2e}); "
          f"{int(longer.sum())} longer by more than 1e-12; {int(refused.sum())} refused by "
          "one and not the other")  # fmt: skip


def construction_optimum(pf, target: State, limits: Limits, grid: int) -> float:
    """The brake as built, then min over vc (a dense grid in [-V, V] plus v0 and v1) of the
    ramps' and cruise's duration with the exact displacement (the three-box closed form
    ``traj_optimal_duration_k`` for each ramp)."""
    b3 = ffi.new("double[6]", [limits.acceleration, limits.jerk, limits.snap,
                               limits.crackle, limits.pop, math.inf])  # fmt: skip
    tb = pf.brake_duration
    state = pf.derivatives(tb) if tb > 0 else np.array(pf.start.as_tuple())
    p0, v0 = float(state[0]), float(state[1])
    v1, d = target.velocity, target.position - p0
    if pf.rest_to_rest:
        return pf.duration  # the four-box member: the rest-to-rest optimum (tests/)

    def ramp(dv: float) -> float:
        return 0.0 if abs(dv) < 1e-200 else lib.traj_optimal_duration_k(abs(dv), b3, PERIOD, 3)

    best = math.inf
    vmax = limits.velocity
    for vc in [*np.linspace(-vmax, vmax, grid), v0, v1]:
        ta, tb2 = ramp(vc - v0), ramp(v1 - vc)
        gap = d - (ta * (v0 + vc) + tb2 * (vc + v1)) / 2.0
        if gap == 0.0:
            tc = 0.0
        elif vc == 0.0 or (gap > 0) != (vc > 0):
            continue
        else:
            tc = gap / vc
        best = min(best, ta + tb2 + tc)
    return tb + best


def shown_infeasible(x, bounds, dt: float = 1e-3, horizon: float = 20.0) -> bool:
    """True if every motion from x = (velocity .. crackle) within ``bounds`` (velocity ..
    pop) leaves them. For any such motion, order r is bounded below by its fastest descent:
    crackle(t) >= max(c0 - Q t, -C) and x_r(t) >= max(x_r(0) + int_0^t lb_(r+1), -X_r)
    (|pop| <= Q, and each order's derivative is at least the lower bound of the next); if
    x_r(0) + int lb_(r+1) exceeds +X_r somewhere, so does every motion (and the same
    mirrored). The bound ignores the family's shapes and its period: a start it does not
    show infeasible may still be."""
    t = np.arange(int(horizon / dt) + 1) * dt

    def integral(y):
        return np.concatenate(([0.0], np.cumsum((y[1:] + y[:-1]) * 0.5 * dt)))

    for sign in (1.0, -1.0):
        xs = [sign * v for v in x]
        lb = np.maximum(xs[4] - bounds[5] * t, -bounds[4])  # crackle
        for r in (3, 2, 1, 0):  # snap .. velocity
            raw = xs[r] + integral(lb)
            if raw.max() > bounds[r] * (1 + 1e-9):
                return True
            lb = np.maximum(raw, -bounds[r])
    return False


def family_estimate_infeasible(x, bounds, period: float = PERIOD) -> bool:
    """An estimate, not a proof: True if a motion of the family from x = (velocity ..
    crackle, pop 0) must leave the limits when (a) the crackle pulse in progress is
    finished first (pop 0: its peak, its second half at P' = max(P, pi |c0|/Q), as
    plan_from does) and (b) from there the crackle is taken as averaging at most C/2 (the
    family's pulses G(1 - cos), 2G <= C: each pulse's mean crackle is half its peak), i.e.
    :func:`shown_infeasible` with C/2 from the state after the half pulse."""
    v, a, j, s, c = x
    if c != 0.0:
        p2 = max(period, math.pi * abs(c) / bounds[5])
        n = 400
        dt = 0.5 * p2 / n
        w = 2.0 * math.pi / p2
        for i in range(n):  # the second half: crackle c/2 (1 + cos w tau), midpoint rule
            ck = 0.5 * c * (1.0 + math.cos(w * (i + 0.5) * dt))
            v += dt * (a + dt * (j / 2 + dt * (s / 6 + dt * ck / 24)))
            a += dt * (j + dt * (s / 2 + dt * ck / 6))
            j += dt * (s + dt * ck / 2)
            s += dt * ck
            if abs(s) > bounds[3] or abs(j) > bounds[2] or abs(a) > bounds[1]:
                return True  # the half pulse alone leaves a limit
    half = list(bounds)
    half[4] = bounds[4] / 2.0
    return shown_infeasible([v, a, j, s, 0.0], half)


STAGES = ("crackle", "snap", "jerk", "acceleration")
CHECK = "planned yet shown infeasible"
ESTIMATE = "refused, not shown infeasible, infeasible for the family by the estimate"
CHECK_ESTIMATE = "planned yet infeasible for the family by the estimate"


def refusals(n: int, seed: int) -> dict[str, int]:
    """The refusal study on ``n`` seeded starts uniform within BASE (velocity .. crackle in
    [-limit, limit], pop 0) and targets uniform in position [-10, 10], velocity in [-V, V]."""
    rng = np.random.default_rng(seed)
    limits = Limits(*BASE)
    count = dict.fromkeys(("planned", "shown infeasible", *STAGES), 0)
    count[CHECK] = 0
    count[ESTIMATE] = 0
    count[CHECK_ESTIMATE] = 0

    def planned(x, p0, target) -> bool:
        try:
            plan_from(State(p0, *x), target, limits, period=PERIOD)
        except ValueError:
            return False
        return True

    for _ in range(n):
        x = list(rng.uniform(-1, 1, 5) * np.array(BASE[:5]))
        p0 = rng.uniform(-5, 5)
        target = State(rng.uniform(-10, 10), rng.uniform(-1, 1) * BASE[0])
        ok, infeasible = planned(x, p0, target), shown_infeasible(x, BASE)
        if ok:
            count["planned"] += 1
            count[CHECK] += infeasible
            count[CHECK_ESTIMATE] += family_estimate_infeasible(x, BASE)
            continue
        if infeasible:
            count["shown infeasible"] += 1
            continue
        count[ESTIMATE] += family_estimate_infeasible(x, BASE)
        for k, stage in enumerate(STAGES):  # crackle (index 4) down to acceleration (1)
            y = x[: 4 - k] + [0.0] * (k + 1)
            if planned(y, p0, target) or stage == STAGES[-1]:
                count[stage] += 1
                break
    return count


def synchronised(n: int, seed: int, moving: bool) -> tuple[int, list[float]]:
    """``n`` seeded 3-axis requests at P = 0.5 s: (refused, common duration / slowest alone - 1
    of each planned one)."""
    rng = np.random.default_rng(seed)
    limits, period, refused, above = Limits(*BASE), 0.5, 0, []
    for _ in range(n):
        starts = [State(rng.uniform(-3, 3), rng.uniform(-0.5, 0.5) * BASE[0],
                        rng.uniform(-0.3, 0.3) * BASE[1]) for _ in range(3)]  # fmt: skip
        targets = [State(rng.uniform(-3, 3), rng.uniform(-0.5, 0.5) * BASE[0] if moving else 0.0)
                   for _ in range(3)]  # fmt: skip
        try:
            m = plan_from_axes(starts, targets, limits, period=period)
        except ValueError:
            refused += 1
            continue
        alone = max(plan_from(s, t, limits, period=period).duration
                    for s, t in zip(starts, targets, strict=True))  # fmt: skip
        above.append(m.duration / alone - 1.0)
    return refused, above


def quantiles(x) -> str:
    x = np.asarray(x)
    q = np.percentile(x, [0, 10, 50, 90, 100])
    return "min {:.4f}  p10 {:.4f}  median {:.4f}  p90 {:.4f}  max {:.4f}".format(*q)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plans", type=int, default=1000, help="cases timed")
    ap.add_argument("--cases", type=int, default=3000, help="cases of the duration study")
    ap.add_argument("--grid", type=int, default=4001, help="vc samples of the optimum check")
    ap.add_argument("--starts", type=int, default=2000, help="starts of the refusal study")
    ap.add_argument("--requests", type=int, default=1000, help="3-axis requests synchronised")
    ap.add_argument("--baseline", default="95651a5",
                    help="git revision of the previous from_state.c ('' for none)")  # fmt: skip
    args = ap.parse_args()
    try:
        import ruckig
    except ImportError:
        ruckig = None

    timed = cases(args.plans, 0)
    print(f"load average at the start: {', '.join(f'{x:.1f}' for x in os.getloadavg())} "
          f"({os.cpu_count()} cores)")  # fmt: skip
    items = [(State(*c[2]), c[3], c[4]) for c in timed]
    ours = median_us(lambda s, t, lim: plan_from(s, t, lim, period=PERIOD), items)
    print(f"plan_from (Python API, fixed P, all six limits): {ours:8.2f} µs per plan (median)")
    at_rest = [(State(0.0), State(c[3].position), c[4]) for c in timed]
    rest = median_us(lambda s, t, lim: plan_from(s, t, lim, period=PERIOD), at_rest)
    print(f"plan_from from rest to rest:                      {rest:8.2f} µs per plan")
    motion = median_us(lambda m, t0, t, lim: plan_from_motion(m, t0, t, lim),
                       [(c[0], c[1], c[3], c[4]) for c in timed])  # fmt: skip
    print(f"plan_from_motion (the finish candidate included): {motion:8.2f} µs per plan")
    search, whole, build = c_calls(timed)
    print(f"the C call alone (cffi): the search {search:.2f} µs (plan_from's), the search and "
          f"the build {whole:.2f} µs (traj_plan_from), the build at the first evaluation "
          f"{build:.2f} µs")  # fmt: skip
    if ruckig is not None:
        solve = ruckig_setup(ruckig)
        theirs = median_us(solve, [(c[2], c[3], c[4]) for c in timed])
        print(f"Ruckig (Python API, jerk-limited, same cases):    {theirs:8.2f} µs per plan")
        print(f"ratio plan_from / Ruckig: {ours / theirs:.2f}x (goal <= 2x); plan_from and its "
              f"first evaluation: {(ours + build) / theirs:.2f}x")  # fmt: skip
    else:
        print("Ruckig is not installed: no ratio")
    study = cases(args.cases, 1)
    if args.baseline:
        with tempfile.TemporaryDirectory() as folder:
            old = baseline_library(args.baseline, Path(folder))
            if old is not None:
                compare_baseline(old, timed, study)
    print(f"load average at the end: {', '.join(f'{x:.1f}' for x in os.getloadavg())}")

    opt, fin, fin_motion, vs_ruckig, refused = [], [], [], [], 0
    for m, t0, start, target, limits in study:
        try:
            pf = plan_from(State(*start), target, limits, period=PERIOD)
        except ValueError:
            refused += 1
            continue
        opt.append(pf.duration / construction_optimum(pf, target, limits, args.grid))
        after = plan_from(State(m.distance), target, limits, period=PERIOD).duration
        finish = m.duration - t0 + after
        fin.append(pf.duration / finish)
        fin_motion.append(plan_from_motion(m, t0, target, limits).duration / finish)
        if ruckig is not None:
            vs_ruckig.append(pf.duration / solve(start, target, limits))
    n = len(opt)
    print(f"\n{args.cases} cases (starts on family motions, random targets and limits), "
          f"{refused} refused")  # fmt: skip
    print(f"plan_from / construction optimum (vc grid {args.grid}): {quantiles(opt)}")
    slower = sum(r > 1 + 1e-9 for r in fin)
    print(f"plan_from / (finish + plan from rest):        {quantiles(fin)}  "
          f"({slower} of {n} slower)")  # fmt: skip
    slower_m = sum(r > 1 + 1e-9 for r in fin_motion)
    print(f"plan_from_motion / (finish + plan from rest): {quantiles(fin_motion)}  "
          f"({slower_m} of {n} slower)")  # fmt: skip
    if vs_ruckig:
        shorter = sum(r < 1 - 1e-9 for r in vs_ruckig)
        print(f"plan_from / Ruckig (jerk-limited optimum):    {quantiles(vs_ruckig)}  "
              f"({shorter} of {n} shorter than Ruckig)")  # fmt: skip

    count = refusals(args.starts, 2)
    refused = args.starts - count["planned"] - count["shown infeasible"]
    print(
        f"\n{args.starts} starts uniform within the limits (seed 2): {count['planned']} planned, "
        f"{count['shown infeasible']} shown infeasible, {refused} refused without being "
        "shown infeasible, by the failing brake stage: "
        + ", ".join(f"{s} {count[s]}" for s in STAGES)
        + f"; planned yet shown infeasible (the bound's check): {count[CHECK]}"
    )
    print(
        f"of the {refused} refused without being shown infeasible, {count[ESTIMATE]} are "
        "infeasible for the family by an estimate (the pulse in progress finished, then the "
        "crackle averaging at most C/2); planned yet so estimated (the estimate's check): "
        f"{count[CHECK_ESTIMATE]}"
    )

    for moving in (False, True):
        refused, above = synchronised(args.requests, 1, moving)
        longer = [a for a in above if a > 1e-9]
        print(
            f"\n{args.requests} 3-axis requests (plan_from_axes, P = 0.5 s, targets "
            f"{'moving' if moving else 'at rest'}): {refused} refused; {len(longer)} last longer "
            "than the slowest axis alone"
            + (f" (median +{100 * np.median(longer):.1f}%, max +{100 * max(longer):.1f}%)"
               if longer else "")  # fmt: skip
        )


if __name__ == "__main__":
    main()
