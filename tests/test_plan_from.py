"""plan_from (cosim/trajectory/from_state.py, fmus/trajectory/from_state.c): motions of the
family from any state — exact start and end states, every limit kept (dense sampling and the
closed-form extrema), bit for bit the rest-to-rest plan at rest, one-line refusals, exact
durations, synchronised axes, continuity up to pop at every junction, the C core under
valgrind."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys

import numpy as np
import pytest
from conftest import require, unavailable
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cosim import _csources
from cosim._native import ffi, lib
from cosim.trajectory import Limits, State, plan, plan_from, plan_from_axes, plan_from_motion
from cosim.trajectory.family import pulse_starts

NAMES = ("velocity", "acceleration", "jerk", "snap", "crackle", "pop")
#: a multirotor-like axis (m, s) and a slower, pop-limited one
LIMITS = (
    Limits(2.0, 3.0, 4.0, 20.0, 50.0, 1000.0),
    Limits(1.0, 0.5, 0.4, 1.0, 5.0, 40.0),
)
PERIOD = 0.2


def _scale(state) -> float:
    return max(1.0, float(np.max(np.abs(state))))


def _check_motion(pf, start: np.ndarray, target: State, limits: Limits) -> None:
    """Exact start (1e-9), exact end (1e-9), every limit on a dense grid and by peaks()."""
    at0 = pf.derivatives(0.0)
    # per order: 1e-9 of the order's own scale (its limit where finite, its value, 1)
    scale = [max(1.0, abs(start[0]))] + [
        max(1.0, abs(start[r]), limits.bound(n) if math.isfinite(limits.bound(n)) else 0.0)
        for r, n in enumerate(NAMES, start=1)
    ]
    assert np.all(np.abs(at0 - start) <= 1e-9 * np.array(scale)), (at0, start)
    end = pf.derivatives(pf.duration)
    want = np.array([target.position, target.velocity, 0, 0, 0, 0, 0])
    assert np.allclose(end, want, rtol=0, atol=1e-9 * _scale(want)), (end, want)
    just_before = pf.derivatives(pf.duration * (1 - 1e-12))
    assert abs(just_before[0] - target.position) <= 1e-9 * _scale(want)
    assert abs(just_before[1] - target.velocity) <= 1e-9 * _scale(want)
    t = np.linspace(0.0, pf.duration, 4001)
    d = np.abs(pf.derivatives(t))
    peaks = pf.peaks()
    for order, name in enumerate(NAMES, start=1):
        bound = limits.bound(name)
        sampled = float(d[order].max())
        assert sampled <= bound * (1 + 1e-9), f"{name}: sampled {sampled} > {bound}"
        assert peaks[name] <= bound * (1 + 1e-9), f"{name}: peak {peaks[name]} > {bound}"
        # (below 1e-12 of the limit a sampled value is rounding noise of the closed form)
        low = sampled * (1 - 1e-9) - 1e-12 * bound
        assert peaks[name] >= low, f"{name}: peak {peaks[name]} < {sampled}"


@pytest.mark.parametrize(
    "distance, limits, options",
    [
        (1.0, LIMITS[0], {"period": PERIOD}),
        (-3.0, LIMITS[0], {"period": PERIOD}),
        (0.01, LIMITS[1], {"period": 0.5}),
        (50.0, LIMITS[0], {"period": PERIOD, "duration": 40.0}),
        (7.0, LIMITS[0], {}),  # the free period (crackle and pop limited)
        (7.0, LIMITS[1], {"settling_time": 0.03}),
        (64.0, Limits(crackle=2.0, pop=2 * math.pi), {"period": 1.0}),  # the paper's base case
    ],
)
def test_at_rest_it_is_plan_bit_for_bit(distance, limits, options):
    want = plan(distance, limits, **options)
    got = plan_from(State(0.0), State(distance), limits, **options)
    assert got.duration == want.duration
    t = np.linspace(-0.5, want.duration + 0.5, 3001)
    assert np.array_equal(got.derivatives(t), want.derivatives(t))
    assert np.array_equal(np.signbit(got.derivatives(t)), np.signbit(want.derivatives(t)))
    assert got.peaks() == pytest.approx(want.peaks(), rel=1e-15)
    assert got.rest_to_rest and got.brake_duration == 0.0


def test_at_rest_elsewhere_is_plan_shifted():
    want = plan(2.5, LIMITS[0], period=PERIOD)
    got = plan_from(State(10.0), State(12.5), LIMITS[0], period=PERIOD)
    t = np.linspace(0.0, want.duration, 501)
    expect = want.derivatives(t)
    expect[0] += 10.0
    assert np.array_equal(got.derivatives(t), expect)


family_moves = st.tuples(
    st.sampled_from(range(len(LIMITS))),
    st.floats(min_value=-10.0, max_value=10.0).filter(lambda d: abs(d) > 1e-3),
    st.floats(min_value=0.0, max_value=1.0),
    st.floats(min_value=-10.0, max_value=10.0),
    st.floats(min_value=-1.0, max_value=1.0),
)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(move=family_moves)
def test_a_state_on_a_family_motion_is_never_refused(move):
    """A replan from anywhere on a rest-to-rest motion (pop included: the pulse in progress is
    finished, so pop is continuous too) to any target within the velocity limit."""
    which, d0, frac, p1, v1_frac = move
    limits = LIMITS[which]
    base = plan(d0, limits, period=PERIOD)
    start = base.derivatives(frac * base.duration)
    target = State(p1, v1_frac * limits.velocity)
    pf = plan_from(State(*start), target, limits, period=PERIOD)
    _check_motion(pf, start, target, limits)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(move=family_moves)
def test_a_replan_of_a_motion_is_never_slower_than_finishing_it(move):
    """plan_from_motion: the replan or, when shorter, the motion finished and a plan from rest
    at its end to the target; never longer than that (to rounding), exact at both ends."""
    which, d0, frac, p1, v1_frac = move
    limits = LIMITS[which]
    base = plan(d0, limits, period=PERIOD)
    t0 = frac * base.duration
    target = State(p1, v1_frac * limits.velocity)
    pf = plan_from_motion(base, t0, target, limits)
    _check_motion(pf, base.derivatives(t0), target, limits)
    finish = plan_from(State(base.distance), target, limits, period=PERIOD)
    assert pf.duration <= (base.duration - t0 + finish.duration) * (1 + 1e-12)


within = st.floats(min_value=-1.0, max_value=1.0)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(fractions=st.tuples(*[within] * 6), p1=st.floats(-5.0, 5.0), v1=within)
def test_any_start_within_the_limits_is_planned_or_refused_in_one_line(fractions, p1, v1):
    """A start of arbitrary derivatives within the limits: either a motion that keeps every
    limit, or one ValueError line saying the start cannot be braked within them (e.g. a jerk
    at its limit with a snap still raising it, or a crackle and pop on no pulse the limits
    allow at this period)."""
    limits = LIMITS[0]
    values = [f * limits.bound(n) for f, n in zip(fractions, NAMES, strict=True)]
    if values[4] == 0.0:
        values[5] = 0.0  # a crackle pulse starts with zero pop
    start = np.array([0.0, *values])
    target = State(p1, v1 * limits.velocity)
    try:
        pf = plan_from(State(*start), target, limits, period=PERIOD)
    except ValueError as exc:
        text = str(exc)
        assert text.startswith("start: ") and "\n" not in text, text
        return
    _check_motion(pf, start, target, limits)


@pytest.mark.parametrize(
    "start, target",
    [  # each refused by the sequential brake (the snap brought to 0 before the jerk's turn)
        ((0.0, 0.01, 0.29, -0.37, -9.03, -1.17), (8.4, -1.2)),
        ((0.0, -0.35, 1.59, -0.29, 8.26, -47.72), (4.4, 1.0)),
        ((0.0, 1.48, -1.22, -2.9, 1.75, 35.79), (-7.6, -1.2)),
        ((0.0, -1.58, 1.93, 1.24, 3.82, -24.46), (-1.6, 1.5)),
    ],
)
def test_the_overlapped_brake_plans_starts_the_sequential_one_refused(start, target):
    """The snap taken straight to a plateau against the acceleration left (not to 0 first),
    the jerk then held and brought back: these starts (refused before it, each braked past
    the velocity limit) are planned, every limit kept, exact at both ends; and a start on
    the same brake's own motion (the plan's state within its brake) is planned too."""
    limits = LIMITS[0]
    goal = State(*target)
    pf = plan_from(State(*start), goal, limits, period=PERIOD)
    _check_motion(pf, np.array([*start, 0.0]), goal, limits)
    assert 0.0 < pf.brake_duration < pf.duration
    mid = pf.derivatives(0.5 * pf.brake_duration)
    again = plan_from(State(*mid), goal, limits, period=PERIOD)
    _check_motion(again, mid, goal, limits)


def test_every_junction_is_continuous_up_to_pop():
    """Across every piece boundary (brake stages, ramps, cruise) the seven derivatives agree on
    both sides, to the rounding of the piece's own closed form."""
    base = plan(6.0, LIMITS[0], period=PERIOD)
    start = base.derivatives(0.37 * base.duration)
    pf = plan_from(State(*start), State(-2.0, 0.5), LIMITS[0], period=PERIOD)
    assert pf.pieces > 10 and not pf.rest_to_rest
    starts = pf.junctions()
    eps = 1e-10 * pf.duration
    left, right = pf.derivatives(starts - eps), pf.derivatives(starts + eps)
    scale = np.array([LIMITS[0].velocity * pf.duration, *[LIMITS[0].bound(n) for n in NAMES]])
    for order in range(7):
        jump = np.abs(right[order] - left[order]).max() / scale[order]
        assert jump < 1e-6, f"order {order} jumps by {jump} of its limit"


def test_exact_duration():
    base = plan(4.0, LIMITS[0], period=PERIOD)
    start = base.derivatives(0.3 * base.duration)
    fastest = plan_from(State(*start), State(9.0), LIMITS[0], period=PERIOD)
    slower = plan_from(State(*start), State(9.0), LIMITS[0], period=PERIOD,
                       duration=1.3 * fastest.duration)  # fmt: skip
    assert slower.duration == pytest.approx(1.3 * fastest.duration, rel=1e-9)
    _check_motion(slower, start, State(9.0), LIMITS[0])
    with pytest.raises(ValueError, match=r"^duration must be >= the minimum"):
        plan_from(State(*start), State(9.0), LIMITS[0], period=PERIOD,
                  duration=0.9 * fastest.duration)  # fmt: skip


def test_axes_arrive_together():
    """x, y, z, yaw from a moving state to a target state vector: one duration, each axis
    exact at both ends and within its limits (per axis, and on the norm by √N)."""
    starts = [State(0.0, 0.6, 0.3), State(1.0, -0.5), State(2.0, 0.0, 0.0, 1.0), State(0.3)]
    targets = [State(5.0), State(-3.0, 0.2), State(2.0), State(1.2)]
    yaw = Limits(1.0, 2.0, 4.0, 20.0, 50.0, 1000.0)
    per_axis = [LIMITS[0], LIMITS[0], LIMITS[0], yaw]
    m = plan_from_axes(starts, targets, per_axis, period=PERIOD, names="x y z psi".split())
    durations = [a.duration for a in m.axes]
    assert max(durations) - min(durations) <= 1e-9 * max(durations), durations
    for a, s, t, lim in zip(m.axes, starts, targets, per_axis, strict=True):
        _check_motion(a, np.array(s.as_tuple()), t, lim)
    assert m.derivatives(np.linspace(0, m.duration, 11)).shape == (4, 7, 11)
    norm = Limits(2.0, 3.0, 4.0, 20.0, 50.0, 1000.0)
    m2 = plan_from_axes(starts[:3], [State(3.0), State(0.0), State(1.0)], norm, norm=True,
                        period=PERIOD)  # fmt: skip
    t = np.linspace(0.0, m2.duration, 2001)
    d = m2.derivatives(t)
    for order, name in enumerate(NAMES, start=1):
        assert np.sqrt((d[:, order] ** 2).sum(axis=0)).max() <= norm.bound(name) * (1 + 1e-9)


@pytest.mark.parametrize(
    "start, target, message",
    [
        (State(0.0, 3.0), State(1.0), r"^start velocity must be within the velocity limit"),
        (State(0.0, 0, 0, 0, 0, 0, 5.0), State(1.0), r"^start: pop must be 0 when crackle is 0"),
        (State(0.0), State(1.0, 2.5), r"^target velocity must be within the velocity limit"),
        (State(0.0, 0, 0, 4.0, 20.0), State(1.0), r"^start: braking"),
    ],
)
def test_infeasible_requests_are_one_line(start, target, message):
    with pytest.raises(ValueError, match=message) as info:
        plan_from(start, target, LIMITS[0], period=PERIOD)
    assert "\n" not in str(info.value)


def test_bad_arguments_name_themselves():
    with pytest.raises(ValueError, match=r"^velocity must be a finite number"):
        State(0.0, math.nan)
    with pytest.raises(ValueError, match=r"^start must be a State"):
        plan_from((0.0,), State(1.0), LIMITS[0], period=PERIOD)
    with pytest.raises(ValueError, match=r"^period: give period"):
        plan_from(State(1.0, 0.5), State(1.0), LIMITS[0])


def test_longer_than_ruckigs_jerk_limited_optimum():
    """Ruckig's time-optimal third-order motion on the same start, target and limits (no
    snap .. pop limits) is never longer than ours, which is smooth to pop."""
    ruckig = pytest.importorskip("ruckig", reason="ruckig is not installed (the comparison)")
    limits = LIMITS[0]
    rng = np.random.default_rng(7)
    for _ in range(20):
        base = plan(rng.uniform(-8, 8), limits, period=PERIOD)
        start = base.derivatives(rng.uniform(0, base.duration))
        target = State(rng.uniform(-8, 8), rng.uniform(-1, 1))
        ours = plan_from(State(*start), target, limits, period=PERIOD)
        inp = ruckig.InputParameter(1)
        inp.current_position, inp.current_velocity = [start[0]], [start[1]]
        inp.current_acceleration = [start[2]]
        inp.target_position, inp.target_velocity = [target.position], [target.velocity]
        inp.target_acceleration = [0.0]
        inp.max_velocity, inp.max_acceleration = [limits.velocity], [limits.acceleration]
        inp.max_jerk = [limits.jerk]
        traj = ruckig.Trajectory(1)
        assert ruckig.Ruckig(1).calculate(inp, traj) == ruckig.Result.Working
        assert traj.duration <= ours.duration * (1 + 1e-9)


def _velocity_part_optimum(pf, target: State, limits: Limits, grid: int) -> float:
    """The brake as built, then the least duration of the velocity part over vc on a grid in
    [-V, V] plus v0 and v1, each ramp from windows.c's three-box closed form
    (``traj_optimal_duration_k``, not the search's own ramp): the construction's optimum to
    the grid's resolution."""
    b3 = ffi.new("double[6]", [limits.acceleration, limits.jerk, limits.snap, limits.crackle,
                               limits.pop, math.inf])  # fmt: skip
    state = pf.derivatives(pf.brake_duration)
    p0, v0 = float(state[0]), float(state[1])
    v1, d = target.velocity, target.position - p0

    def ramp(dv: float) -> float:
        return 0.0 if abs(dv) < 1e-100 else lib.traj_optimal_duration_k(abs(dv), b3, PERIOD, 3)

    best = math.inf
    for vc in [*np.linspace(-limits.velocity, limits.velocity, grid), v0, v1]:
        ta, tb = ramp(vc - v0), ramp(v1 - vc)
        gap = d - (ta * (v0 + vc) + tb * (vc + v1)) / 2.0
        if gap == 0.0:
            best = min(best, ta + tb)
        elif vc != 0.0 and (gap > 0) == (vc > 0):
            best = min(best, ta + tb + gap / vc)
    return pf.brake_duration + best


def test_the_velocity_search_finds_the_constructions_optimum():
    """On seeded starts on family motions (random limits, targets): plan_from is never
    longer than the least duration of its own brake and a velocity part through any vc of a
    401-point grid (the search's ramps per regime, its monotone zones and roots checked
    against windows.c's closed form)."""
    rng = np.random.default_rng(11)
    worse = []
    for _ in range(150):
        limits = Limits(*(b * 10 ** rng.uniform(-0.5, 0.5) for b in (2, 3, 4, 20, 50, 1000)))
        base = plan(rng.uniform(-10, 10), limits, period=PERIOD)
        start = base.derivatives(rng.uniform(0, base.duration))
        target = State(rng.uniform(-10, 10), rng.uniform(-1, 1) * limits.velocity)
        pf = plan_from(State(*start), target, limits, period=PERIOD)
        if pf.rest_to_rest:
            continue
        optimum = _velocity_part_optimum(pf, target, limits, 401)
        if pf.duration > optimum * (1 + 1e-9):
            worse.append((pf.duration / optimum, start, target, limits))
    assert not worse, worse[:3]


def test_cli_from_to_prints_json():
    out = subprocess.run(
        [sys.executable, "-m", "cosim.cli", "plan", "--from", "0,1,0.5,0,0,0", "--to", "4,0",
         "--velocity", "2", "--acceleration", "3", "--jerk", "4", "--snap", "20",
         "--crackle", "50", "--pop", "1000", "--period", "0.2", "--json"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    info = json.loads(out.stdout)
    pf = plan_from(State(0, 1, 0.5), State(4.0), LIMITS[0], period=PERIOD)
    assert info["duration"] == pytest.approx(pf.duration, rel=1e-12)
    assert info["start"]["velocity"] == 1.0 and info["target"]["position"] == 4.0
    bad = subprocess.run(
        [sys.executable, "-m", "cosim.cli", "plan", "--from", "0,1,x", "--to", "4,0"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert bad.returncode != 0 and "--from" in bad.stderr


DRIVER = r"""
#include "trajectory/trajectory.h"
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

static traj_from_plan plan; /* 7.7 kB: static, as a caller on a small stack would */

int main(void)
{
    const double b[6] = {2.0, 3.0, 4.0, 20.0, 50.0, 1000.0};
    const double starts[5][7] = {{0, 0, 0, 0, 0, 0, 0},
                                 {0, 1.0, 0.5, 0.3, 0.2, 0.1, 0},
                                 {FAMILY_STATE},
                                 {0, 1.9, 2.9, 3.9, 19.0, 0, 0},
                                 {0, -0.35, 1.59, -0.29, 8.26, -47.72, 0}}; /* overlapped */
    const double target[2] = {3.0, 0.5};
    char msg[256];
    int i, k, fails = 0, refused = 0;
    for (i = 0; i < 5; i++) {
        double out[7], t[500], many[3500], peaks[6];
        if (traj_plan_from(starts[i], target, b, 0.2, 0.0, &plan, msg, sizeof msg)) {
            refused++;
            continue;
        }
        for (k = 0; k < 500; k++) {
            t[k] = plan.duration * k / 499.0;
        }
        traj_from_eval_many(&plan, t, 500, many, 500);
        traj_from_eval(&plan, plan.duration, out);
        fails += fabs(out[0] - target[0]) > 1e-9 || fabs(many[499] - target[0]) > 1e-9;
        traj_from_peaks(&plan, peaks);
        for (k = 0; k < 6; k++) {
            fails += peaks[k] > b[k] * (1 + 1e-9);
        }
    }
    { /* replans of a motion in progress: never refused */
        static traj_profile motion;
        double gain, widths[4], out[7];
        traj_optimal_windows(5.0, b, 0.2, &gain, widths);
        fails += traj_profile_init(&motion, 5.0, 0.2, gain, widths, 4, msg, sizeof msg) != 0;
        for (k = 0; k <= 20; k++) {
            double t0 = motion.duration * k / 20.0;
            if (traj_plan_from_motion(&motion, t0, target, b, 0.0, &plan, msg, sizeof msg)) {
                fails++;
                continue;
            }
            traj_from_eval(&plan, plan.duration, out);
            fails += fabs(out[0] - target[0]) > 1e-9;
        }
    }
    { /* synchronised axes (traj_plan_from_axes): x cannot last y's 10 s exactly at P = 0.5 */
        static traj_from_plan axes[3];
        const double s3[21] = {1.2495287654878302, -0.3833620989288389, 0.02424208188784438, 0,
                               0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0.5, 0.3, 0, 0, 0, 0};
        const double t3[6] = {-0.47756456867075814, -0.05450404294368916, 12.0, 0.0, 1.0, 0.2};
        double b3[18], out[7];
        traj_from_plan *const each[3] = {&axes[0], &axes[1], &axes[2]};
        int bad;
        for (k = 0; k < 18; k++) {
            b3[k] = b[k % 6];
        }
        if (traj_plan_from_axes(3, s3, t3, b3, 0.5, 0.0, each, &bad, msg, sizeof msg)) {
            fails++;
        } else {
            for (k = 0; k < 3; k++) {
                traj_from_eval(&axes[k], axes[k].duration, out);
                fails += fabs(out[0] - t3[2 * k]) > 1e-9 || fabs(out[1] - t3[2 * k + 1]) > 1e-9;
                fails += fabs(axes[k].duration - axes[0].duration) > 1e-12 * axes[0].duration;
            }
            fails += !(axes[0].duration > 10.0);
        }
    }
    printf("%d refused, %d failed\n", refused, fails);
    return fails ? 1 : 0;
}
"""


def run_under_valgrind(src) -> subprocess.CompletedProcess:
    """The C driver ``src`` compiled with the planner's C sources (the project's flags) and
    run under valgrind's memcheck: its completed process, asserted free of errors and leaks."""
    fmus = _csources.FMUS
    exe = src.with_suffix("")
    sources = ["common/cosim_model.c", "trajectory/cascade.c", "trajectory/windows.c",
               "trajectory/from_state.c"]  # fmt: skip
    subprocess.run(
        ["gcc", *_csources.CFLAGS, "-g", f"-I{fmus}", "-o", str(exe), str(src),
         *(str(fmus / s) for s in sources), "-lm"],
        check=True, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    run = subprocess.run(
        ["valgrind", "-q", "--error-exitcode=99", "--leak-check=full", str(exe)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert run.returncode == 0, f"{run.stdout}\n{run.stderr}"
    return run


def test_c_core_is_clean_under_valgrind(tmp_path):
    require("gcc", "builds the plan_from C driver")
    if shutil.which("valgrind") is None:
        unavailable("valgrind is not installed (the memory check of the C core)")
    src = tmp_path / "driver.c"
    base = plan(1.0, LIMITS[0], period=PERIOD)  # a state mid-pulse: crackle and pop != 0
    pulses, _ = pulse_starts(base.widths)
    state = base.derivatives(pulses[5] + PERIOD / 3)
    assert state[5] != 0.0 and state[6] != 0.0
    src.write_text(DRIVER.replace("FAMILY_STATE", ", ".join(repr(float(x)) for x in state)))
    run = run_under_valgrind(src)
    assert run.stdout.strip() == "1 refused, 0 failed", run.stdout
    assert run.stderr.strip() == "", run.stderr
