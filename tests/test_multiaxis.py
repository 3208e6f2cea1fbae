"""Synchronised multi-axis moves and rest-to-rest waypoint legs."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cosim.trajectory import Limits, plan
from cosim.trajectory.baselines import MinimumCrackle
from cosim.trajectory.limits import AsymmetricLimits
from cosim.trajectory.multiaxis import (
    Concatenation,
    Hold,
    MultiAxisTrajectory,
    StraightLine,
    column_names,
    point_to_point,
    profile_limits,
)
from cosim.trajectory.waypoints import rest_to_rest


def test_column_names_follow_the_interface():
    assert column_names(("x", "psi")) == [
        "x", "vx", "ax", "jx", "sx", "cx", "px",
        "psi", "vpsi", "apsi", "jpsi", "spsi", "cpsi", "ppsi",
    ]  # fmt: skip
    with pytest.raises(ValueError, match="axes"):
        column_names(("x", "x"))


def test_synchronised_axes_start_and_end_together():
    lim = {
        "x": Limits(velocity=3.0, acceleration=1.0),
        "y": Limits(velocity=0.5, acceleration=1.0),  # y is the slowest axis
        "z": Limits(velocity=3.0),
        "psi": Limits(velocity=1.0),
    }
    move = point_to_point((0, 0, 0, 0), (10, 4, -2, 1.5), limits=lim, period=0.5)
    t = np.linspace(-1.0, move.duration + 1.0, 20001)
    d = move.derivatives(t)
    moving = np.abs(d[1]) > 1e-9 * np.abs(d[1]).max(axis=1, keepdims=True)
    first = [t[np.argmax(m)] for m in moving]
    last = [t[len(t) - 1 - np.argmax(m[::-1])] for m in moving]
    assert np.ptp(first) == 0.0 and np.ptp(last) == 0.0
    assert last[0] <= move.duration
    # end point and rest
    end = move.derivatives(np.array([move.duration, move.duration + 5.0]))
    assert np.allclose(end[0].T, [10, 4, -2, 1.5]) and np.allclose(end[1:], 0.0)
    # every limit holds, and the slowest axis (y velocity) is the one at its limit
    peaks = move.peaks()
    for axis, l in lim.items():
        for name, value in l.as_dict().items():
            if value is not None:
                assert peaks[axis][name] <= value * (1 + 1e-9)
    assert peaks["y"]["velocity"] == pytest.approx(0.5, rel=1e-6)
    # straight line: every axis is the same normalised profile
    ratio = d[0] / np.array([10, 4, -2, 1.5])[:, None]
    assert np.allclose(ratio, ratio[0])


def test_path_norm_limit_binds():
    move = point_to_point(
        (0, 0, 0), (30, 40, 0), axes=("x", "y", "z"), path_limits=Limits(velocity=1.0), period=1.0
    )
    t = np.linspace(0, move.duration, 20001)
    speed = np.linalg.norm(move.derivatives(t)[1], axis=0)
    assert speed.max() == pytest.approx(1.0, rel=1e-6)


def test_pure_yaw_turn():
    move = point_to_point((1, 2, 3, 0), (1, 2, 3, 2 * math.pi), period=1.0)
    assert move.duration == pytest.approx(16.0)
    assert move.peaks()["psi"]["velocity"] == pytest.approx(8 * 2 * math.pi / 64, rel=1e-6)
    with pytest.raises(ValueError, match="coincide"):
        point_to_point((1, 2, 3, 0), (1, 2, 3, 0), period=1.0)


def test_rest_to_rest_legs_stop_at_each_waypoint():
    pts = [(0, 0, 0, 0), (5, 0, 0, 0), (5, 5, 1, math.pi), (0, 0, 0, 0)]
    lim = Limits(velocity=2.0, acceleration=1.0, jerk=1.0)
    m = rest_to_rest(pts, limits=lim, period=0.5, pauses=0.5)
    assert isinstance(m, Concatenation)
    legs = [s for s in m.segments if isinstance(s, StraightLine)]
    assert len(legs) == 3 and len([s for s in m.segments if isinstance(s, Hold)]) == 2
    assert m.duration == pytest.approx(sum(s.duration for s in legs) + 1.0)
    arrivals = [m.starts[i + 1] for i, s in enumerate(m.segments) if isinstance(s, StraightLine)]
    for t_arr, p in zip(arrivals, pts[1:], strict=True):
        d = m.derivatives(np.array([t_arr]))
        assert np.allclose(d[0, :, 0], p) and np.allclose(d[1:, :, 0], 0.0, atol=1e-9)
    # each leg alone is what the planner gives for that leg (time-optimal per leg)
    for leg, a, b in zip(legs, pts, pts[1:], strict=False):
        alone = point_to_point(a, b, limits=lim, period=0.5)
        assert leg.duration == pytest.approx(alone.duration)
    # continuity of every derivative (to pop) across the segment boundaries: the jump between
    # t_b - h and t_b + h shrinks with h (at rest there, every derivative tends to 0)
    for t_b in m.starts[1:]:
        jumps = []
        for h in (1e-3, 1e-4):
            d = m.derivatives(np.array([t_b - h, t_b + h]))  # (order, axis, 2)
            jumps.append(np.abs(d[..., 1] - d[..., 0]).max(axis=1))  # per derivative order
        for k in range(1, 7):
            assert jumps[1][k] <= 0.2 * jumps[0][k] + 1e-12, (t_b, k)


def test_any_profile_drives_a_line_and_sample_table_agree():
    line = StraightLine((0, 0), (2, -1), MinimumCrackle(1.0, 2.0), axes=("x", "y"))
    t, d = line.sample(0.1)
    assert d.shape == (7, 2, len(t)) and t[-1] == pytest.approx(2.0)
    tt, rows = line.table(0.1)
    assert rows.shape == (len(t), 14)
    assert np.allclose(rows[:, line.column_names().index("vy")], d[1, 1])
    assert np.allclose(d[0, 0], 2 * MinimumCrackle(1.0, 2.0).derivatives(t)[0])


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: point_to_point((0, 0), (1, 1, 1, 1), period=1.0), "start"),
        (lambda: point_to_point((0, 0, 0, 0), (1, math.nan, 0, 0), period=1.0), "end"),
        (lambda: point_to_point((0,) * 4, (1,) * 4, limits={"w": Limits(velocity=1)}), "w"),
        (lambda: rest_to_rest([(0, 0, 0, 0)], period=1.0), "at least 2"),
        (lambda: rest_to_rest([(0,) * 4, (1,) * 4, (1,) * 4], period=1.0), "coincide"),
        (lambda: rest_to_rest([(0,) * 4, (1,) * 4], period=1.0, pauses=[1.0]), "pauses"),
        (lambda: Hold((0, 0, 0, 0), -1.0), "duration"),
        (
            lambda: Concatenation([Hold((0,) * 4, 1.0), Hold((1, 0, 0, 0), 1.0)]),
            "starts at",
        ),
    ],
)
def test_bad_input(call, match):
    with pytest.raises(ValueError, match=match):
        call()


# --------------------------------------------------------------------- time synchronisation

ISSUE_LIMITS = {  # the issue's per-axis limits, with a jerk limit as in Ruckig's figure
    "x": Limits(velocity=1.0, acceleration=10.0, jerk=10.0),
    "y": Limits(velocity=10.0, acceleration=0.2, jerk=10.0),
}


def _ruckig_time_synchronised(target, limits) -> float:
    ruckig = pytest.importorskip("ruckig", reason="ruckig (the reference planner) is absent")
    n = len(target)
    inp = ruckig.InputParameter(n)
    inp.current_position, inp.target_position = [0.0] * n, list(target)
    inp.max_velocity = [lim.velocity for lim in limits]
    inp.max_acceleration = [lim.acceleration for lim in limits]
    inp.max_jerk = [lim.jerk for lim in limits]
    inp.synchronization = ruckig.Synchronization.Time
    traj = ruckig.Trajectory(n)
    assert ruckig.Ruckig(n).calculate(inp, traj) == ruckig.Result.Working
    return traj.duration


def _assert_within(move, limits):
    peaks = move.peaks()
    for axis, lim in limits.items():
        for name, value in lim.finite().items():
            assert peaks[axis][name] <= value * (1 + 1e-9), (axis, name)


def test_time_synchronised_beats_the_straight_line_as_ruckig_does():
    p = 1e-3
    line = point_to_point((0, 0), (10, 5), axes=("x", "y"), limits=ISSUE_LIMITS, period=p)
    sync = point_to_point(
        (0, 0), (10, 5), axes=("x", "y"), limits=ISSUE_LIMITS, period=p, sync="time"
    )
    reference = _ruckig_time_synchronised((10, 5), ISSUE_LIMITS.values())
    # the family is Ruckig's jerk-limited optimum widened by at most 8P/3 (docs/planner.md)
    assert reference <= sync.duration <= reference + 8 * p / 3 + 1e-9
    assert sync.duration < line.duration - 1.5  # 10.63 s against 12.5 s
    _assert_within(sync, ISSUE_LIMITS)
    _assert_within(line, ISSUE_LIMITS)
    # every axis arrives together: at rest at the end point from T on, moving just before
    d = sync.derivatives(np.array([sync.duration - 1e-3, sync.duration, sync.duration + 1.0]))
    assert np.allclose(d[0, :, 1:].T, [10, 5]) and np.all(d[1:, :, 1:] == 0.0)
    assert np.all(np.abs(d[1, :, 0]) > 0)
    # the slowest axis (x) is its own time-optimal plan; y is stretched to it
    alone = point_to_point((0, 0), (10, 0), axes=("x", "y"), limits=ISSUE_LIMITS, period=p)
    assert sync.profiles[0].duration == alone.duration
    assert sync.profiles[1].duration == pytest.approx(sync.duration, rel=1e-12)


axis_limits = st.builds(
    Limits,
    velocity=st.floats(0.2, 5.0),
    acceleration=st.floats(0.2, 5.0),
    jerk=st.one_of(st.just(math.inf), st.floats(0.5, 20.0)),
    crackle=st.one_of(st.just(None), st.floats(5.0, 500.0)),
)
asymmetric = st.builds(
    AsymmetricLimits,
    velocity=st.floats(0.2, 5.0),
    min_velocity=st.floats(-5.0, -0.2),
    acceleration=st.floats(0.2, 5.0),
    min_acceleration=st.one_of(st.just(None), st.floats(-5.0, -0.2)),
    jerk=st.floats(0.5, 20.0),
)
displacement = st.one_of(st.just(0.0), st.floats(-20.0, -0.05), st.floats(0.05, 20.0))


@settings(max_examples=25, deadline=None)
@given(
    st.tuples(displacement, displacement, displacement).filter(lambda d: any(d)),
    st.tuples(axis_limits, axis_limits, st.one_of(axis_limits, asymmetric)),
    st.sampled_from([0.01, 0.1, None]),
)
def test_time_synchronised_properties(d, lims, period):
    axes = ("x", "y", "z")
    limits = dict(zip(axes, lims, strict=True))
    free = [lim for lim, v in zip(lims, d, strict=True) if v]
    if period is None and not any(lim.bounded("crackle") for lim in free):
        with pytest.raises(ValueError, match="period"):
            point_to_point((0,) * 3, d, axes=axes, limits=limits, sync="time")
        return
    sync = point_to_point((0,) * 3, d, axes=axes, limits=limits, period=period, sync="time")
    line = point_to_point((0,) * 3, d, axes=axes, limits=limits, period=period)
    assert sync.duration <= line.duration * (1 + 1e-9)
    # within each axis's limits on the side it moves (asymmetric ones: velocity by direction)
    sides = {a: lim.along(v) for a, lim, v in zip(axes, lims, d, strict=True) if v}
    _assert_within(sync, sides)
    _assert_within(line, sides)
    moving = [p for p in sync.profiles if p is not None]
    assert len(moving) == sum(v != 0 for v in d)
    for p in moving:
        assert p.duration == pytest.approx(sync.duration, rel=1e-9)
    end = sync.derivatives(np.array([sync.duration]))[:, :, 0]
    assert np.allclose(end[0], d, atol=1e-12 * 20) and np.allclose(end[1:], 0.0, atol=1e-9)
    t = 0.37 * sync.duration
    assert np.allclose(sync.columns_at(t), sync.derivatives(np.asarray(t)).T.ravel())


def test_path_limits_bound_the_norm_of_a_time_synchronised_move():
    lim = {"x": Limits(velocity=3.0, acceleration=2.0), "y": Limits(velocity=0.5, acceleration=2.0)}
    path = Limits(velocity=1.0)
    move = point_to_point(
        (0, 0), (8, 3), axes=("x", "y"), limits=lim, path_limits=path, period=0.05, sync="time"
    )
    t = np.linspace(0.0, move.duration, 20001)
    assert np.linalg.norm(move.derivatives(t)[1], axis=0).max() <= 1.0 + 1e-9
    line = point_to_point((0, 0), (8, 3), axes=("x", "y"), limits=lim, path_limits=path,
                          period=0.05)  # fmt: skip
    assert move.duration <= line.duration * (1 + 1e-9)


# --------------------------------------------------------------------- asymmetric limits


def test_descent_slower_than_climb():
    z = AsymmetricLimits(velocity=2.0, min_velocity=-0.5, acceleration=1.0, jerk=2.0)
    for sync in ("line", "time"):
        up = point_to_point((0, 0), (0, 20), axes=("x", "z"), limits={"z": z}, period=0.1,
                            sync=sync)  # fmt: skip
        down = point_to_point((0, 20), (0, 0), axes=("x", "z"), limits={"z": z}, period=0.1,
                              sync=sync)  # fmt: skip
        assert up.peaks()["z"]["velocity"] == pytest.approx(2.0, rel=1e-9)
        assert down.peaks()["z"]["velocity"] == pytest.approx(0.5, rel=1e-9)
        assert down.duration > up.duration + 20.0
        vz = down.derivatives(np.linspace(0, down.duration, 5001))[1, 1]
        assert vz.min() >= -0.5 * (1 + 1e-9) and vz.max() <= 1e-12
    # 1-D: plan() takes the bound on its move's side; acceleration: both signs occur in a
    # rest-to-rest move of the family (it brakes as it accelerates), so the tighter bound holds
    a = AsymmetricLimits(velocity=1.0, min_velocity=-3.0, acceleration=2.0, min_acceleration=-0.5)
    neg, pos = plan(-60.0, a, period=0.1), plan(60.0, a, period=0.1)
    assert neg.peaks()["velocity"] == pytest.approx(3.0) and pos.peaks()["velocity"] == 1.0
    assert neg.peaks()["acceleration"] <= 0.5 * (1 + 1e-12)
    assert pos.peaks()["acceleration"] <= 0.5 * (1 + 1e-12)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"min_velocity": 1.0}, "min_velocity must be a number < 0"),
        ({"min_acceleration": 0.0}, "min_acceleration must be a number < 0"),
        ({"min_velocity": "slow"}, "min_velocity"),
        ({"velocity": math.nan}, "velocity must be a number > 0"),
    ],
)
def test_asymmetric_limits_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        AsymmetricLimits(**kwargs)


# --------------------------------------------------------------------- minimum duration, inf


@pytest.mark.parametrize("sync", ["line", "time"])
def test_minimum_duration_stretches_only_faster_moves(sync):
    lim = Limits(velocity=1.0, acceleration=1.0, jerk=2.0)
    kw = {"axes": ("x", "y"), "limits": lim, "period": 0.1, "sync": sync}
    fastest = point_to_point((0, 0), (3, 1), **kw)
    slow = point_to_point((0, 0), (3, 1), minimum_duration=fastest.duration + 2.0, **kw)
    assert slow.duration == pytest.approx(fastest.duration + 2.0, rel=1e-9)
    _assert_within(slow, {"x": lim, "y": lim})
    same = point_to_point((0, 0), (3, 1), minimum_duration=fastest.duration / 2, **kw)
    assert same.duration == fastest.duration
    with pytest.raises(ValueError, match="not both"):
        point_to_point((0, 0), (3, 1), minimum_duration=9.0, duration=10.0, **kw)


def test_inf_is_unbounded_and_none_its_alias():
    assert Limits(velocity=math.inf) == Limits(velocity=None) == Limits()
    assert Limits().velocity == math.inf and Limits(jerk="inf").jerk == math.inf
    a = point_to_point((0, 0), (3, 1), axes=("x", "y"), period=0.1,
                       limits={"x": Limits(velocity=1.0, acceleration=math.inf)})  # fmt: skip
    b = point_to_point((0, 0), (3, 1), axes=("x", "y"), period=0.1,
                       limits={"x": Limits(velocity=1.0), "y": None})  # fmt: skip
    assert a.duration == b.duration
    s = profile_limits(np.array([3.0, 1.0]), ("x", "y"), 1.0, {"x": Limits(velocity=1.0)}, None)
    assert s.velocity == pytest.approx(1 / 3) and s.acceleration == math.inf


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"sync": "curve"}, "sync must be one of line, time"),
        ({"minimum_duration": -1.0}, "minimum_duration"),
        ({"minimum_duration": math.nan}, "minimum_duration"),
        ({"limits": {"x": 3.0}}, r"limits\['x'\] must be a Limits"),
        ({"path_limits": 2.0}, "path_limits must be a Limits"),
        ({"path_limits": 2.0, "sync": "time"}, "path_limits must be a Limits"),
    ],
)
def test_point_to_point_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        point_to_point((0, 0, 0, 0), (1, 2, 0, 0), period=0.1, **kwargs)


# --------------------------------------------------------------------- exact peaks


def test_peaks_are_the_closed_form_even_when_sampling_misses_them():
    # the issue's case: P = 2 ms over 100 s, where 20 001 samples read crackle 12 % low
    lim = Limits(velocity=1.0, acceleration=2.0, jerk=4.0)
    move = point_to_point((0, 0, 0, 0), (100, 20, 0, 0.5), limits=lim, period=2e-3)
    assert move.duration > 99.0
    peaks = move.peaks()
    profile = move.profile.peaks()
    for i, axis in enumerate(move.axes):
        for name in ("velocity", "crackle", "pop"):
            assert peaks[axis][name] == abs(move.direction[i]) * profile[name]
    # a dense evaluation (50 samples per period around the first crackle pulse) agrees
    t = np.linspace(0.0, 2e-3, 101)
    dense = np.abs(move.derivatives(t)).max(axis=2)
    for i, axis in enumerate(move.axes):
        assert peaks[axis]["crackle"] == pytest.approx(dense[5, i], rel=1e-9, abs=1e-300)
    # a sequence: the largest of its segments'; a hold: zeros
    back = point_to_point(move.end, (0, 0, 0, 0), limits=lim, period=0.01)
    legs = Concatenation([move, Hold(move.end, 1.0), back])
    seq = legs.peaks()
    assert seq["x"]["crackle"] == max(s.peaks()["x"]["crackle"] for s in legs.segments)
    assert Hold((0, 0, 0, 0), 1.0).peaks()["psi"] == dict.fromkeys(
        ("velocity", "acceleration", "jerk", "snap", "crackle", "pop"), 0.0
    )


def test_generic_peaks_refine_the_samples():
    line = StraightLine((0, 0), (2, -1), MinimumCrackle(1.0, 2.0), axes=("x", "y"))
    exact = line.peaks()["y"]["velocity"]  # the profile's own (sampled and refined) peaks
    generic = MultiAxisTrajectory.peaks(line, samples=11)  # 11 samples, then refined
    assert generic["y"]["velocity"] == pytest.approx(exact, rel=1e-6)
    with pytest.raises(ValueError, match="samples"):
        MultiAxisTrajectory.peaks(line, samples=1)
