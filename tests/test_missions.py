"""The paper's cube mission and waypoint files."""

import json
import math

import numpy as np
import pytest

from cosim.trajectory import Limits
from cosim.trajectory.missions import (
    FRAMES,
    MISSIONS,
    cube_mission,
    load_waypoints,
    read_waypoints,
    shortest_yaw,
)
from cosim.trajectory.waypoints import plan_legs, reached_limits


def test_cube_mission_is_the_papers_34_seconds():
    m = MISSIONS["cube"]()
    assert m.axes == ("x", "y", "z", "psi")
    assert m.duration == pytest.approx(34.0)
    key = np.array([0.0, 8.0, 16.0, 16.5, 17.0, 25.0, 33.0, 34.0, 40.0])
    d = m.derivatives(key)
    expect_x = [0, 32, 64, 64, 64, 32, 0, 0, 0]
    for i in range(3):
        assert np.allclose(d[0, i], expect_x, atol=1e-9)
    assert np.allclose(d[0, 3], np.array(expect_x) * 2 * math.pi / 64, atol=1e-9)
    # at rest during the dwell and at the end
    assert np.allclose(d[1:, :, [2, 3, 4, 6, 7, 8]], 0.0, atol=1e-9)
    # the base parametrisation on each translational axis (the paper's Figure 2 numbers)
    peaks = m.peaks(40001)
    expect = {"velocity": 8, "acceleration": 2, "jerk": 1, "snap": 1, "crackle": 2}
    for axis in ("x", "y", "z"):
        for name, value in expect.items():
            assert peaks[axis][name] == pytest.approx(value, rel=1e-4)
        assert peaks[axis]["pop"] == pytest.approx(2 * math.pi, rel=1e-4)
    assert peaks["psi"]["velocity"] == pytest.approx(8 * 2 * math.pi / 64, rel=1e-4)


def test_cube_scale_keeps_duration_and_scales_peaks():
    m = cube_mission(0.1)
    assert m.duration == pytest.approx(34.0)
    assert m.peaks()["x"]["velocity"] == pytest.approx(0.8, rel=1e-4)
    assert m.peaks()["psi"]["velocity"] == pytest.approx(cube_mission().peaks()["psi"]["velocity"])
    with pytest.raises(ValueError, match="scale"):
        cube_mission(0.0)
    with pytest.raises(ValueError, match="dwell"):
        cube_mission(dwell=-1.0)


def test_cube_csv(tmp_path):
    m = cube_mission()
    path = tmp_path / "cube.csv"
    m.write_csv(path, 0.01)
    header = path.read_text().splitlines()[0].split(",")
    assert header[:3] == ["t", "x", "vx"] and header[-1] == "ppsi" and len(header) == 29
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    assert data.shape == (3401, 29)
    assert data[-1, 0] == pytest.approx(34.0) and np.allclose(data[[0, -1], 1], 0.0)


def test_load_csv_legs(tmp_path):
    f = tmp_path / "w.csv"
    f.write_text("# a square\nx,y,z,psi,pause\n0,0,0,0,0\n4,0,0,0,1\n4,4,0,1.5,0\n")
    m = load_waypoints(f)
    assert m.derivatives(np.array([m.duration]))[0, :, 0] == pytest.approx([4, 4, 0, 1.5])
    assert m.duration == pytest.approx(16 + 1 + 16)  # P = 1 s by default: 16 s per leg


def test_load_toml_path_with_limits(tmp_path):
    f = tmp_path / "w.toml"
    f.write_text(
        'mode = "path"\naxes = ["x", "y"]\nperiod = 0.5\n'
        "waypoints = [[0, 0], [4, 0], [4, 4]]\n"
        "[limits.x]\nvelocity = 1.0\nacceleration = 0.5\n"
        "[limits.y]\nvelocity = 1.0\nacceleration = 0.5\n"
    )
    m = load_waypoints(f)
    assert m.axes == ("x", "y")
    peaks = m.peaks()
    assert max(peaks["x"]["velocity"], peaks["y"]["velocity"]) <= 1.0 * (1 + 1e-12)
    assert max(peaks["x"]["acceleration"], peaks["y"]["acceleration"]) <= 0.5 * (1 + 1e-12)
    legs = load_waypoints(f, mode="legs", limits={"x": Limits(velocity=1.0)})
    # two rest-to-rest legs: 4 m along x (velocity ≤ 1), then 4 m along y (unbounded)
    from cosim.trajectory import plan

    expected = plan(4.0, Limits(velocity=1.0), period=0.5).duration + plan(4.0, period=0.5).duration
    assert legs.duration == pytest.approx(expected, rel=1e-12)
    assert legs.peaks()["x"]["velocity"] <= 1.0 * (1 + 1e-9)


@pytest.mark.parametrize(
    "name, text, match",
    [
        ("a.txt", "x\n0\n1\n", "csv or .toml"),
        ("a.csv", "x,y\n0,0\n", "at least 2"),
        ("a.csv", "x,y\n0,0\n1,a\n", "number"),
        ("a.toml", "waypoints = [[0, 0], [1, 1]]\nfoo = 1\n", "unknown key"),
        ("a.toml", 'axes = ["x"]\nmode = "fly"\nwaypoints = [[0], [1]]\n', "mode"),
        ("a.toml", 'axes=["x"]\nwaypoints=[[0],[1]]\n[limits.x]\nspeed=1\n', "unknown limit"),
    ],
)
def test_bad_files(tmp_path, name, text, match):
    f = tmp_path / name
    f.write_text(text)
    with pytest.raises(ValueError, match=match):
        load_waypoints(f)
    with pytest.raises(ValueError, match="path"):
        load_waypoints(tmp_path / "missing.csv")


# -- waypoint files that mean what they say ---------------------------------------------------
def _toml(tmp_path, text: str, name: str = "w.toml"):
    f = tmp_path / name
    f.write_text(text)
    return f


FAST = """\
axes = ["x", "y"]
waypoints = [[0, 0], [10, 0], [10, 10]]
[limits]
velocity = 2.0
acceleration = 1.0
jerk = inf
"""


def test_the_default_period_makes_the_file_limits_reached(tmp_path):
    """A 2 m/s file with P = 1 s never got near 2 m/s (every leg lasts >= 16 s); without a
    period in the file, P is chosen so that every limit a leg can reach is reached."""
    plan = read_waypoints(_toml(tmp_path, FAST))
    assert plan.period_source == "limits" and all(p < 1.0 for p in plan.periods)
    peaks = plan.trajectory.peaks()
    assert peaks["x"]["velocity"] == pytest.approx(2.0, rel=1e-9)
    assert peaks["y"]["acceleration"] == pytest.approx(1.0, rel=1e-9)
    assert plan.limit_lines() == [
        "x velocity limit 2 m/s: reached",
        "x acceleration limit 1 m/s^2: reached",
        "y velocity limit 2 m/s: reached",
        "y acceleration limit 1 m/s^2: reached",
    ]
    assert "chosen from the file's limits" in plan.period_line()
    # the largest such P: at a 1 % longer period every leg loses one of its limits
    longer = plan_legs(plan.waypoints, axes=plan.axes, limits=plan.limits,
                       period=[1.01 * p for p in plan.periods])  # fmt: skip
    for leg in longer:
        assert reached_limits(leg, plan.limits, None) < {"velocity", "acceleration"}
    # with the file's P = 1 s the velocity is never reached, and --check-only says why
    slow = read_waypoints(_toml(tmp_path, "period = 1.0\n" + FAST, "slow.toml"))
    assert slow.period_source == "file"
    assert slow.trajectory.peaks()["x"]["velocity"] < 1.5
    lines = [line for line in slow.limit_lines() if "never reached" in line]
    assert lines and all("with the file's period P = 1 s" in line for line in lines)
    p_max = float(lines[0].split("P <= ")[1].split(" s")[0])  # the period it names reaches it
    legs = plan_legs(slow.waypoints, axes=slow.axes, limits=slow.limits, period=p_max)
    assert max(leg.peaks()["x"]["velocity"] for leg in legs) == pytest.approx(2.0, rel=1e-6)
    # a limit no leg can reach at any period (a 0.3 m hop at 2 m/s with 1 m/s²) says so
    hop = read_waypoints(_toml(tmp_path, FAST.replace("[10, 10]", "[10, 0.3]"), "hop.toml"))
    (line,) = [line for line in hop.limit_lines() if line.startswith("y velocity")]
    assert "never reached" in line and "at any period" in line
    # no limits at all: the paper's 1 s
    bare = read_waypoints(_toml(tmp_path, 'axes = ["x"]\nwaypoints = [[0], [3]]\n', "b.toml"))
    assert bare.periods == (1.0,) and bare.period_source == "default"


def test_shortest_yaw_and_the_stated_yaw_mode(tmp_path):
    text = 'axes = ["x", "psi"]\nperiod = 0.5\nwaypoints = [[0, 3.0], [1, -3.0]]\n'
    short = read_waypoints(_toml(tmp_path, text))
    turn = short.trajectory.derivatives(short.trajectory.duration)[0, 1] - 3.0
    assert turn == pytest.approx(2 * math.pi - 6.0)  # 0.28 rad through ±π, not 6 rad back
    assert math.cos(3.0 + turn) == pytest.approx(math.cos(-3.0))
    assert any("short way" in w for w in short.warnings)
    given = read_waypoints(_toml(tmp_path, 'yaw = "as_given"\n' + text, "g.toml"))
    assert given.trajectory.derivatives(given.trajectory.duration)[0, 1] == pytest.approx(-3.0)
    assert not given.warnings
    rate = {p.yaw: p.trajectory.peaks()["psi"]["velocity"] for p in (short, given)}
    assert rate["shortest"] < 0.05 * rate["as_given"]
    unwrapped = shortest_yaw([0.0, 3 * math.pi, -0.1])
    assert unwrapped == pytest.approx([0.0, -math.pi, -0.1])  # a half turn goes to -pi


def test_frames_and_the_z_that_is_not_flown(tmp_path):
    text = "period = 0.5\nwaypoints = [[0, 0, 3, 0], [2, 0, 4, 0]]\n"
    anchor = read_waypoints(_toml(tmp_path, text))
    assert anchor.frame == "anchor"
    (warning,) = anchor.warnings
    assert warning.startswith("z of the first waypoint (3 m) is not flown")
    ned = read_waypoints(_toml(tmp_path, 'frame = "ned"\n' + text, "n.toml"))
    assert ned.frame == "ned" and not ned.warnings
    at_zero = read_waypoints(_toml(tmp_path, text.replace("0, 3, 0]", "0, 0, 0]"), "z.toml"))
    assert not at_zero.warnings
    assert FRAMES == ("anchor", "ned", "enu", "lla")


def test_path_mode_keeps_the_files_corridor_and_the_spline_is_refused(tmp_path):
    body = (
        'axes = ["x", "y"]\nperiod = 0.25\ncorridor = 0.3\n'
        "waypoints = [[0, 0], [50, 0], [50, 2], [0, 2], [0, 4], [50, 4]]\n"
        "[limits]\nvelocity = 2\nacceleration = 1\njerk = 2\n"
    )
    path = read_waypoints(_toml(tmp_path, 'mode = "path"\n' + body))
    legs = read_waypoints(_toml(tmp_path, 'mode = "legs"\n' + body, "l.toml"))
    assert path.corridor == 0.3 and path.max_deviation() <= 0.3
    assert legs.max_deviation() == pytest.approx(0.0, abs=1e-9)
    assert path.trajectory.duration < legs.trajectory.duration
    f = _toml(tmp_path, 'mode = "spline"\n' + body, "s.toml")
    with pytest.raises(ValueError, match=r"s\.toml:4: corridor: the spline .* 0\.3 m"):
        read_waypoints(f)


@pytest.mark.parametrize(
    "text, match",
    [
        ('frame = "xyz"\nwaypoints = [[0, 0, 0, 0], [1, 0, 0, 0]]\n', r"w\.toml:1: frame must"),
        ('yaw = "long"\nwaypoints = [[0, 0, 0, 0], [1, 0, 0, 0]]\n', r"w\.toml:1: yaw must"),
        ('waypoints = [[0, 0, 0, 0], [1, 0, 0, 0]]\ncorridor = -1\n', r"w\.toml:2: corridor \(m\)"),
        ('axes = ["x"]\nwaypoints = [[0], [1]]\n[limits]\nvelocity = 0\n',
         r"w\.toml:4: limits\.velocity must be a number > 0 or inf"),
        ('axes = ["x"]\nwaypoints = [[0], [1]]\n[limits.q]\nvelocity = 1\n',
         r"w\.toml:3: limits\.q: not an axis"),
        ('axes = ["x"]\nwaypoints = [[0], [1]]\nperiod = 0\n', r"w\.toml:3: period \(s\)"),
        ('axes = ["x", "psi"]\nwaypoints = [[0, 0], [0, 6.283185307179586]]\n',
         r"w\.toml:2: once yaw turns the short way .* waypoints 0 and 1 coincide"),
    ],
)  # fmt: skip
def test_bad_keys_are_placed_at_their_line(tmp_path, text, match):
    with pytest.raises(ValueError, match=match):
        read_waypoints(_toml(tmp_path, text))


def test_cli_plans_a_waypoint_file_as_the_flight_stack_and_says_what_it_wrote(tmp_path, capsys):
    from cosim.cli import main

    f = _toml(tmp_path, 'mode = "path"\n' + FAST)
    csv = tmp_path / "w.csv"
    assert main(["plan", "--mission", str(f), "--json", "--csv", str(csv), "--dt", "0.01"]) == 0
    out, err = capsys.readouterr()
    # stdout holds only the JSON, the line saying what was written goes to stderr
    assert any(line.startswith(f"wrote {csv}: mission {f}") for line in err.splitlines())
    info = json.loads(out)
    flown = read_waypoints(f)
    assert info["duration"] == pytest.approx(flown.trajectory.duration, rel=1e-12)
    assert info["max_deviation"] == pytest.approx(flown.max_deviation(), rel=1e-12)
    assert info["max_deviation"] <= info["corridor"] == 0.5
    assert info["stop_duration"] > info["duration"] and info["frame"] == "anchor"
    rows = len(flown.trajectory.sample(0.01)[0])
    assert np.loadtxt(csv, delimiter=",", skiprows=1).shape == (rows, 1 + 7 * 2)
    csv = tmp_path / "cube.csv"
    assert main(["plan", "--mission", "cube", "--csv", str(csv), "--dt", "0.01"]) == 0
    assert capsys.readouterr().out.startswith(f"wrote {csv}: mission cube, 3401 rows")
