"""The 1-D smooth planner: the paper's base case, inputs, period choice, duration, CLI."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from planner_helpers import gap_maxima

from cosim.trajectory import Limits, plan
from cosim.trajectory.batch import plan_batch
from cosim.trajectory.windows import optimal_windows


def test_paper_base_case_exact():
    p = plan(64.0, period=1.0)
    assert p.duration == 16.0
    assert p.gain == 1.0
    assert p.widths == (1.0, 2.0, 4.0, 8.0)
    peaks = p.peaks()
    expected = {
        "pop": 2 * math.pi,
        "crackle": 2,
        "snap": 1,
        "jerk": 1,
        "acceleration": 2,
        "velocity": 8,
        "displacement": 64,
    }
    for name, value in expected.items():
        assert peaks[name] == pytest.approx(value, rel=1e-15), name
    # the sampled profile has the same maxima (Figure 2)
    t = np.linspace(0, 16, 160001)
    d = p.derivatives(t)
    sampled = np.abs(d).max(axis=1)
    for k, name in enumerate(
        ["displacement", "velocity", "acceleration", "jerk", "snap", "crackle", "pop"]
    ):
        assert sampled[k] == pytest.approx(expected[name], rel=1e-8), name
    # ∫|jerk| dt = 8 (four lobes of area 2)
    jerk_abs = np.abs(d[3])
    assert np.sum((jerk_abs[1:] + jerk_abs[:-1]) / 2 * np.diff(t)) == pytest.approx(8.0, rel=1e-8)
    # crackle is G(1 - cos 2πt/P) on the first pulse, pop its derivative
    tt = np.linspace(0, 1, 101)
    dd = p.derivatives(tt)
    np.testing.assert_allclose(dd[5], 1 - np.cos(2 * np.pi * tt), atol=1e-12)
    np.testing.assert_allclose(dd[6], 2 * np.pi * np.sin(2 * np.pi * tt), atol=1e-12)


def test_at_rest_outside_and_exact_end():
    p = plan(-3.7, Limits(velocity=1.1, acceleration=0.8, jerk=2.0), period=0.2)
    d = p.derivatives(np.array([-5.0, -1e-9, p.duration, p.duration + 7.0]))
    np.testing.assert_array_equal(d[:, :2], 0.0)
    np.testing.assert_array_equal(d[0, 2:], -3.7)
    np.testing.assert_array_equal(d[1:, 2:], 0.0)
    just_before = p.derivatives(np.nextafter(p.duration, 0.0))
    assert abs(just_before[0] + 3.7) <= 1e-12 * 3.7
    # mirror image of the positive move
    q = plan(3.7, Limits(velocity=1.1, acceleration=0.8, jerk=2.0), period=0.2)
    t = np.linspace(0, q.duration, 999)
    np.testing.assert_allclose(p.derivatives(t), -q.derivatives(t), rtol=0, atol=1e-15)


def test_shapes_of_evaluation():
    p = plan(1.0, period=0.1)
    assert p.derivatives(0.3).shape == (7,)
    assert p.derivatives(np.zeros((3, 4))).shape == (7, 3, 4)
    assert p(np.array([0.0, p.duration]), order=0).tolist() == [0.0, 1.0]
    with pytest.raises(ValueError, match="order"):
        p(0.1, order=7)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"distance": float("nan"), "period": 1.0}, "distance"),
        ({"distance": 0.0, "period": 1.0}, "distance"),
        ({"distance": float("inf"), "period": 1.0}, "distance"),
        ({"distance": 1.0, "period": -1.0}, "period"),
        ({"distance": 1.0, "period": float("nan")}, "period"),
        ({"distance": 1.0, "settling_time": 0.0}, "settling_time"),
        ({"distance": 1.0, "period": 1.0, "settling_time": 0.1}, "period or settling_time"),
        ({"distance": 1.0}, "period"),
        ({"distance": 1.0, "period": 1.0, "duration": 15.0}, "minimum 16"),
        ({"distance": 1.0, "period": 1.0, "duration": -2.0}, "duration"),
        ({"distance": 1.0, "period": 1.0, "suppress": [-3.0]}, "suppress"),
        ({"distance": 1.0, "period": 1.0, "suppress": [float("inf")]}, "suppress"),
        ({"distance": 1.0, "period": 1.0, "duration": 16.0, "suppress": [0.3]}, "minimum"),
    ],
)
def test_bad_inputs_name_the_parameter(kwargs, match):
    with pytest.raises(ValueError, match=match):
        plan(**kwargs)


@pytest.mark.parametrize("field", ["velocity", "acceleration", "jerk", "snap", "crackle", "pop"])
@pytest.mark.parametrize("value", [0.0, -1.0, float("nan"), "fast"])
def test_bad_limits(field, value):
    with pytest.raises(ValueError, match=f"{field} must be a number > 0"):
        Limits(**{field: value})


def test_settling_time_gives_the_best_integer_multiple():
    limits = Limits(velocity=3.0, acceleration=2.0, jerk=4.0, snap=30.0, crackle=400.0)
    ts = 0.013
    p = plan(5.0, limits, settling_time=ts)
    n = p.period / ts
    assert abs(n - round(n)) < 1e-9 and round(n) >= 1
    brute = min(optimal_windows(5.0, limits, k * ts).duration for k in range(1, 400))
    assert p.duration == pytest.approx(brute, rel=1e-12)


def test_free_period_is_optimal_over_a_dense_scan():
    limits = Limits(velocity=2.0, acceleration=1.0, jerk=2.0, crackle=50.0)
    p = plan(10.0, limits)
    scan = np.geomspace(1e-3, 2.0, 4000)
    best = min(optimal_windows(10.0, limits, float(x)).duration for x in scan)
    assert p.duration <= best * (1 + 1e-9)
    pop_only = plan(1.0, Limits(pop=1e4, velocity=1.0))
    scan = np.geomspace(1e-3, 1.0, 3000)
    best = min(optimal_windows(1.0, Limits(pop=1e4, velocity=1.0), float(x)).duration for x in scan)
    assert pop_only.duration <= best * (1 + 1e-9)


@pytest.mark.parametrize("target_factor", [1.0, 1.01, 1.5, 4.0, 40.0])
def test_target_duration_is_met_within_limits(target_factor):
    limits = Limits(velocity=1.5, acceleration=1.2, jerk=3.0, snap=20.0)
    fastest = plan(4.0, limits, period=0.1)
    target = fastest.duration * target_factor
    p = plan(4.0, limits, period=0.1, duration=target)
    assert p.duration == pytest.approx(target, rel=1e-12)
    peaks = p.peaks()
    for name in ("velocity", "acceleration", "jerk", "snap"):
        assert peaks[name] <= getattr(limits, name) * (1 + 1e-9)
    assert p.derivatives(p.duration)[0] == 4.0
    t = np.linspace(0, p.duration, 20001)
    assert np.abs(p.derivatives(t)[1]).max() <= limits.velocity * (1 + 1e-9)


def test_short_move_does_not_saturate_every_limit():
    limits = Limits(velocity=10.0, acceleration=10.0, jerk=10.0, snap=100.0)
    p = plan(0.05, limits, period=0.05)
    peaks = p.peaks()
    assert peaks["velocity"] < 10.0 and peaks["acceleration"] < 10.0
    assert peaks["displacement"] == pytest.approx(0.05, rel=1e-14)


def test_batch_planner_matches_the_scalar_planner():
    rng = np.random.default_rng(7)
    n = 2000
    dist = 10 ** rng.uniform(-2, 3, n) * rng.choice([-1, 1], n)
    period = 10 ** rng.uniform(-2, 0.5, n)
    lim = {
        k: np.where(rng.random(n) < 0.7, 10 ** rng.uniform(-1, 3, n), np.inf)
        for k in ("velocity", "acceleration", "jerk", "snap", "crackle", "pop")
    }
    batch = plan_batch(dist, period, **lim)
    for i in range(0, n, 13):
        limits = Limits(**{k: float(v[i]) for k, v in lim.items()})  # inf = unbounded
        w = optimal_windows(float(dist[i]), limits, float(period[i]))
        assert tuple(batch.widths[i]) == w.widths and batch.gain[i] == w.gain  # one C function
        peaks = batch.profile(i).peaks()
        for k, v in lim.items():  # every finite limit respected, the distance covered
            assert peaks[k] <= v[i] * (1 + 1e-9), (i, k)
    t = np.linspace(0, batch.duration[5], 50)
    np.testing.assert_allclose(batch.profile(5).derivatives(t)[0][-1], dist[5], rtol=1e-12)
    with pytest.raises(ValueError, match="distance"):
        plan_batch([1.0, 0.0], 1.0)
    with pytest.raises(ValueError, match="velocity limits must be > 0 .* got -1.0 at index 0"):
        plan_batch([1.0], 1.0, velocity=[-1.0])
    with pytest.raises(ValueError, match=r"jerk limits must be > 0 \(inf = unbounded\), got nan"):
        plan_batch([1.0, 2.0], 1.0, jerk=[1.0, np.nan])
    with pytest.raises(ValueError, match=r"^plan 1: .*\(period 1e\+300 s\)$"):
        plan_batch([1.0, 2.0], [1.0, 1e300], jerk=1.0)


def cosim(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "cosim.cli", *args], capture_output=True, text=True, timeout=120
    )


def test_cli_json_base_case():
    r = cosim("plan", "--distance", "64", "--period", "1", "--json")
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    assert info["duration"] == 16.0 and info["period"] == 1.0 and info["gain"] == 1.0
    assert info["widths"] == [1.0, 2.0, 4.0, 8.0]
    assert set(info["peaks"]) == {
        "pop",
        "crackle",
        "snap",
        "jerk",
        "acceleration",
        "velocity",
        "displacement",
    }
    assert info["peaks"]["velocity"] == 8.0


def test_cli_csv_and_plot(tmp_path):
    csv, png = tmp_path / "p.csv", tmp_path / "p.png"
    r = cosim(
        "plan",
        "--distance",
        "2",
        "--velocity",
        "1",
        "--acceleration",
        "1",
        "--jerk",
        "3",
        "--period",
        "0.1",
        "--csv",
        str(csv),
        "--dt",
        "0.01",
        "--plot",
        str(png),
    )
    assert r.returncode == 0, r.stderr
    header = csv.read_text().splitlines()[0]
    assert header == "t,position,velocity,acceleration,jerk,snap,crackle,pop"
    data = np.loadtxt(csv, delimiter=",", skiprows=1)
    duration = plan(2, Limits(velocity=1, acceleration=1, jerk=3), period=0.1).duration
    assert data[0, 0] == 0.0 and data[-1, 0] == pytest.approx(duration, abs=1e-9)
    np.testing.assert_allclose(np.diff(data[:-1, 0]), 0.01, atol=1e-12)
    assert data[-1, 1] == pytest.approx(2.0, rel=1e-12)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["plan", "--distance", "1"], "period"),
        (["plan", "--distance", "1", "--period", "1", "--velocity", "-2"], "velocity"),
        (["plan", "--distance", "x", "--period", "1"], "--distance"),
        (["plan", "--distance", "1", "--period", "1", "--duration", "3"], "minimum"),
        (["plan", "--period", "1"], "--distance"),
        (["plan", "--distance", "1", "--period", "1", "--settling-time", "1"], "not allowed"),
        (["plan", "--distance", "1", "--period", "1", "--csv", "x.csv", "--dt", "0"], "--dt"),
    ],
)
def test_cli_bad_arguments_exit_2_with_one_line(args, fragment):
    r = cosim(*args)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert fragment in lines[0]


def test_cli_period_from_the_motor_settling_time():
    from cosim.commands.plan import motor_settling_time

    for kind in ("eq11", "mechanical"):
        r = cosim(
            "plan",
            "--distance",
            "3",
            "--velocity",
            "2",
            "--acceleration",
            "3",
            "--jerk",
            "20",
            "--motor-settling",
            kind,
            "--json",
        )
        assert r.returncode == 0, r.stderr
        info = json.loads(r.stdout)
        n = info["period"] / motor_settling_time(kind)
        assert abs(n - round(n)) < 1e-9 and round(n) >= 1
    assert motor_settling_time("eq11") < motor_settling_time("mechanical")


def test_cli_baseline_shaper_suppression_and_mission(tmp_path):
    from cosim.trajectory.baselines import BASELINES
    from cosim.trajectory.missions import cube_mission
    from cosim.trajectory.shaping import ShapedProfile, zvd

    r = cosim(
        "plan",
        "--profile",
        "min_jerk",
        "--distance",
        "2",
        "--duration",
        "3",
        "--shaper",
        "zvd",
        "--shaper-frequency",
        "4.43",
        "--shaper-damping",
        "0.05",
        "--json",
    )
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    expected = ShapedProfile(BASELINES["min_jerk"](2.0, 3.0), zvd(4.43, 0.05))
    assert info["duration"] == pytest.approx(expected.duration, rel=1e-12)
    assert info["shapers"][0]["times"] == pytest.approx(list(zvd(4.43, 0.05).times))
    r = cosim(
        "plan",
        "--distance",
        "2",
        "--velocity",
        "0.5",
        "--acceleration",
        "0.5",
        "--jerk",
        "2",
        "--period",
        "0.1",
        "--suppress-frequency",
        "3.132",
        "--json",
    )
    assert r.returncode == 0, r.stderr
    suppressed = plan(
        2.0, Limits(velocity=0.5, acceleration=0.5, jerk=2.0), period=0.1, suppress=[3.132]
    )
    assert json.loads(r.stdout)["widths"] == pytest.approx(list(suppressed.widths), rel=1e-12)
    csv = tmp_path / "cube.csv"
    r = cosim("plan", "--mission", "cube", "--csv", str(csv), "--dt", "0.01")
    assert r.returncode == 0, r.stderr
    header = csv.read_text().splitlines()[0].split(",")
    assert header[:8] == ["t", "x", "vx", "ax", "jx", "sx", "cx", "px"]
    assert header[-7:] == ["psi", "vpsi", "apsi", "jpsi", "spsi", "cpsi", "ppsi"]
    data = np.loadtxt(csv, delimiter=",", skiprows=1)
    assert data.shape == (3401, 29)
    mission = cube_mission()
    np.testing.assert_allclose(data[1700, 1:8], mission.derivatives(17.0)[:, 0], atol=1e-12)
    r = cosim("plan", "--profile", "zigzag", "--distance", "1", "--duration", "1")
    assert r.returncode == 2 and "unknown profile" in r.stderr
    r = cosim("plan", "--profile", "min_snap", "--distance", "1")
    assert r.returncode == 2 and "--duration" in r.stderr


# ---------------------------------------------------------------- thread safety, checked inputs


def _stress(fn, times_per_thread: list[list[float]]) -> int:
    """Calls of ``fn`` from one thread per list of times at once; how many returned other
    values than the same call alone (computed first, single-threaded)."""
    import threading

    expected = [[fn(t) for t in times] for times in times_per_thread]
    wrong = [0] * len(times_per_thread)
    start = threading.Barrier(len(times_per_thread))

    def worker(k: int) -> None:
        start.wait()
        wrong[k] = sum(fn(t) != e for t, e in zip(times_per_thread[k], expected[k], strict=True))

    threads = [threading.Thread(target=worker, args=(k,)) for k in range(len(times_per_thread))]
    switch = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)  # hand the GIL over as often as possible: provoke the race
    try:
        for th in threads:
            th.start()
        for th in threads:
            th.join()
    finally:
        sys.setswitchinterval(switch)
    return sum(wrong)


def test_evaluation_is_thread_safe():
    """SmoothProfile.evaluate and the multi-axis columns_at from four threads at once: every
    call returns its own time's values (they shared one output buffer while cffi released
    the GIL: thousands of wrong setpoints in 400 000 calls)."""
    from cosim.trajectory.multiaxis import Concatenation, Hold, point_to_point

    profile = plan(64.0, period=1.0)
    line = point_to_point([0, 0, 0, 0], [3, 2, 1, 0.5], limits=Limits(2, 3, 10), period=0.1)
    sequence = Concatenation([line, Hold(line.end, 1.0)])
    rng = np.random.default_rng(7)
    times = [rng.uniform(0, 16, 20000).tolist() for _ in range(4)]
    assert _stress(profile.evaluate, times) == 0
    short = [[t / 4 for t in ts[:8000]] for ts in times]
    assert _stress(line.columns_at, short) == 0
    assert _stress(sequence.columns_at, short) == 0


def test_constructors_check_nesting_and_distance():
    from cosim._native import ffi, lib
    from cosim.trajectory import SmoothProfile, Windows

    with pytest.raises(ValueError, match=r"widths\[0\] must be >= period .* got 0.5"):
        Windows(1.0, 1.0, (0.5, 2.0, 4.0, 8.0))  # jumped 32 m at T before
    with pytest.raises(ValueError, match=r"widths\[2\] must be >= period"):
        Windows(1.0, 1.0, (1.0, 2.0, 3.0, 8.0))
    with pytest.raises(ValueError, match="widths must hold 2, 3 or 4 values, got 1"):
        Windows(1.0, 1.0, (1.0,))
    with pytest.raises(ValueError, match="gain must be a finite number > 0"):
        Windows(1.0, math.inf, (1.0, 2.0, 4.0, 8.0))
    with pytest.raises(ValueError, match=r"distance must be \+-gain\*period\*prod\(widths\) = "):
        SmoothProfile(32.0, Windows(1.0, 1.0, (1.0, 2.0, 4.0, 8.0)))
    assert SmoothProfile(-64.0, Windows(1.0, 1.0, (1.0, 2.0, 4.0, 8.0))).duration == 16.0
    # the C profile (what a plan file's `line ... widths` builds) refuses them alike
    p, msg = ffi.new("traj_profile *"), ffi.new("char[256]")
    assert lib.traj_profile_init(p, 64.0, 1.0, 1.0, [0.5, 2.0, 4.0, 8.0], 4, msg, 256) == -1
    assert ffi.string(msg).decode().startswith("widths[0] must be >= period")
    assert lib.traj_profile_init(p, 30.0, 1.0, 1.0, [1.0, 2.0, 4.0, 8.0], 4, msg, 256) == -1
    assert "distance must be" in ffi.string(msg).decode()


@pytest.mark.parametrize(
    ("kwargs", "fragment"),
    [
        ({"period": 1e-200}, "period must be >= "),
        ({"period": 1e300}, "period must be <= "),
        ({"period": 1e-200, "sine_at": "snap"}, "period must be >= "),
        ({"settling_time": 1e300}, "settling_time must be <= "),
    ],
)
@pytest.mark.parametrize("limits", [None, Limits(velocity=1, acceleration=1, jerk=1)])
def test_every_plan_is_finite_or_one_line(kwargs, fragment, limits):
    """plan(1, period=1e-200) and plan(1, V/A/J, period=1e300) returned NaN durations."""
    with pytest.raises(ValueError, match=fragment) as info:
        plan(1.0, limits, **kwargs)
    assert "\n" not in str(info.value)
    if "period must be" in fragment:  # the edge it names is a finite plan
        edge = float(str(info.value).split()[4])
        p = plan(1.0, limits, period=edge * (1.001 if ">=" in fragment else 0.999),
                 sine_at=kwargs.get("sine_at", "pop"))  # fmt: skip
        assert math.isfinite(p.duration) and all(map(math.isfinite, p.peaks().values()))


@pytest.mark.parametrize(
    ("distance", "limits", "period"),
    [
        (3e14, Limits(velocity=1.4e7, acceleration=1, jerk=1), 1e-3),  # T/P 3.5e10
        (1e6, Limits(velocity=1, acceleration=1, jerk=1), 1e-6),  # T/P 1e12
        (2e12, Limits(velocity=1, acceleration=1e-3, jerk=1e-6), 1e-3),  # T/P 2e15
    ],
)
def test_gaps_are_at_exact_rest_at_any_t_over_p(distance, limits, period):
    """The derivatives that are constant in a gap carry no rounding residue (a snap of 1e-22
    over a 1e7 s acceleration plateau drove the acceleration to 24x its peak)."""
    p = plan(distance, limits, period=period)
    assert p.duration / period > 1e10
    worst = gap_maxima(p)
    assert all(v == 0.0 for v in worst.values()), worst
    t = np.linspace(0.0, p.duration, 20001)
    d = np.abs(p.derivatives(t))
    peaks = p.peaks()
    for order, name in ((1, "velocity"), (2, "acceleration"), (3, "jerk")):
        assert d[order].max() <= peaks[name] * (1 + 1e-9) and peaks[name] <= limits.bound(name)


def test_search_functions_check_their_inputs():
    from cosim.trajectory.windows import fast_best_multiple, fast_fit_duration, fast_free_period

    lim = Limits(crackle=100.0)
    cases = [
        (fast_free_period, (0.0, lim), "distance must be a finite non-zero number"),
        (fast_free_period, (1.0, lim, 5), "boxes must be 2, 3 or 4, got 5"),
        (fast_free_period, (1.0, None), "limits must be a Limits instance"),
        (fast_free_period, (1.0, Limits()), "period: no finite optimal period"),
        (fast_best_multiple, (1.0, lim, -1.0), r"settling_time must be a finite number > 0"),
        (fast_fit_duration, (1.0, lim, 0.1, math.nan), "duration must be a finite number > 0"),
        (fast_fit_duration, (1.0, lim, 0.0, 10.0), "period must be a finite number > 0"),
    ]
    for fn, args, fragment in cases:
        with pytest.raises(ValueError, match=fragment):
            fn(*args)


def test_plans_of_extreme_numbers_are_finite_or_one_line():
    """Random limits, distances and periods over hundreds of decades: every plan returned is
    finite and evaluates to finite values everywhere, everything else is one ValueError line
    (before: NaN durations, or finite members whose evaluation overflowed to NaN)."""
    rng = np.random.default_rng(5)
    names = ("velocity", "acceleration", "jerk", "snap", "crackle", "pop")
    planned = 0
    for _ in range(300):
        lim = Limits(**{n: float(10 ** rng.uniform(-150, 150)) if rng.random() < 0.5 else None
                        for n in names})  # fmt: skip
        d = float(10 ** rng.uniform(-200, 200)) * rng.choice([-1.0, 1.0])
        kwargs = [{"period": float(10 ** rng.uniform(-100, 100))},
                  {"settling_time": float(10 ** rng.uniform(-100, 100))}, {}][rng.integers(3)]
        sine_at = ("pop", "crackle", "snap")[rng.integers(3)]
        try:
            p = plan(d, lim, sine_at=sine_at, **kwargs)
        except ValueError as e:
            assert "\n" not in str(e)
            continue
        planned += 1
        values = p.derivatives(np.linspace(-1.0, p.duration * 1.01, 51))
        assert np.all(np.isfinite(values)) and all(map(math.isfinite, p.peaks().values()))
        assert all(map(math.isfinite, p.evaluate(p.duration / 2)))
    assert planned > 50
