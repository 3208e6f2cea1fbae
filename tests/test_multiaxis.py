"""Synchronised multi-axis moves and rest-to-rest waypoint legs."""

import math

import numpy as np
import pytest

from cosim.trajectory import Limits
from cosim.trajectory.baselines import MinimumCrackle
from cosim.trajectory.multiaxis import (
    Concatenation,
    Hold,
    StraightLine,
    column_names,
    point_to_point,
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
