"""The paper's cube mission and waypoint files."""

import math

import numpy as np
import pytest

from cosim.trajectory import Limits
from cosim.trajectory.missions import MISSIONS, cube_mission, load_waypoints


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
