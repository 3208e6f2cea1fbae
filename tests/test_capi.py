"""The planner's public C library (fmus/trajectory/include/cosim_trajectory.h, built by
cosim/_capi_build.py) and the Python API's one-call path (cosim/csrc/planfast.c).

The library is built once per session from the tree's sources into a temporary prefix; the
example examples/capi/figure2.c is compiled against it with the system's C compiler (through
its pkg-config file, and statically), run, and checked against Figure 2's numbers and the
Python API; under valgrind when it is installed; the CMake config package builds the C and C++
examples; hypothesis checks that the C library and the Python API agree bit for bit (plans,
evaluations, peaks, straight lines, errors), and that plan()'s one-call path equals its
step-by-step path bit for bit.
"""

from __future__ import annotations

import ctypes
import math
import os
import pickle
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from cosim import _capi_build
from cosim.trajectory import Limits, plan
from cosim.trajectory import smooth as smooth_module
from cosim.trajectory.multiaxis import point_to_point

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples" / "capi"
INF = math.inf


# ------------------------------------------------------------------ the library, via ctypes


class CLimits(ctypes.Structure):
    _fields_ = [(n, ctypes.c_double) for n in Limits.__dataclass_fields__]


class COptions(ctypes.Structure):
    _fields_ = [
        ("period", ctypes.c_double),
        ("settling_time", ctypes.c_double),
        ("duration", ctypes.c_double),
        ("sine_at", ctypes.c_int),
    ]


class CProfile(ctypes.Structure):
    _fields_ = [
        ("distance", ctypes.c_double),
        ("period", ctypes.c_double),
        ("gain", ctypes.c_double),
        ("widths", ctypes.c_double * 4),
        ("boxes", ctypes.c_int),
        ("duration", ctypes.c_double),
        ("internal", ctypes.c_double * 384),
    ]


class CFrom(ctypes.Structure):
    _fields_ = [
        ("period", ctypes.c_double),
        ("duration", ctypes.c_double),
        ("end", ctypes.c_double * 7),
        ("internal", ctypes.c_double * 2048),
    ]


class CLine(ctypes.Structure):
    _fields_ = [
        ("n_axes", ctypes.c_int),
        ("start", ctypes.c_double * 8),
        ("end", ctypes.c_double * 8),
        ("direction", ctypes.c_double * 8),
        ("profile", CProfile),
    ]


SINE_AT = {"pop": 4, "crackle": 3, "snap": 2}


@pytest.fixture(scope="session")
def prefix(tmp_path_factory) -> Path:
    """The library built from the tree's sources into a temporary install prefix."""
    if shutil.which("gcc") is None and shutil.which("cc") is None:
        pytest.skip("no C compiler (gcc or cc) to build the C library with")
    base = tmp_path_factory.mktemp("capi")
    return _capi_build.build(base / "prefix", base / "objects")


@pytest.fixture(scope="session")
def clib(prefix):
    """The library, beside a cffi core built from the same sources (else the comparison would
    be between two versions of the C code)."""
    from cosim import _csources
    from cosim._native import ffi
    from cosim._native import lib as core

    if _csources.digest() != ffi.string(core.cosim_core_digest()).decode():
        pytest.skip("cosim._core is older than fmus/ (rebuild: python cosim/_core_build.py)")
    abi, _ = _capi_build.versions()
    lib = ctypes.CDLL(str(prefix / "lib" / _capi_build.shared_names(abi)[0]))
    lib.ctraj_plan.argtypes = [
        ctypes.POINTER(CProfile), ctypes.c_double, ctypes.POINTER(CLimits),
        ctypes.POINTER(COptions), ctypes.c_char_p, ctypes.c_size_t,
    ]  # fmt: skip
    lib.ctraj_evaluate.argtypes = [
        ctypes.POINTER(CProfile),
        ctypes.c_double,
        ctypes.POINTER(ctypes.c_double),
    ]
    lib.ctraj_evaluate_many.argtypes = [
        ctypes.POINTER(CProfile), ctypes.POINTER(ctypes.c_double), ctypes.c_size_t,
        ctypes.POINTER(ctypes.c_double),
    ]  # fmt: skip
    lib.ctraj_peaks.argtypes = [ctypes.POINTER(CProfile), ctypes.POINTER(ctypes.c_double)]
    lib.ctraj_plan_line.argtypes = [
        ctypes.POINTER(CLine), ctypes.c_int, ctypes.POINTER(ctypes.c_double),
        ctypes.POINTER(ctypes.c_double), ctypes.POINTER(CLimits), ctypes.POINTER(CLimits),
        ctypes.c_uint, ctypes.POINTER(COptions), ctypes.c_char_p, ctypes.c_size_t,
    ]  # fmt: skip
    lib.ctraj_line_evaluate.argtypes = [
        ctypes.POINTER(CLine),
        ctypes.c_double,
        ctypes.POINTER(ctypes.c_double),
    ]
    lib.ctraj_plan_from.argtypes = [
        ctypes.POINTER(CFrom), ctypes.POINTER(ctypes.c_double), ctypes.c_double, ctypes.c_double,
        ctypes.POINTER(CLimits), ctypes.POINTER(COptions), ctypes.c_char_p, ctypes.c_size_t,
    ]  # fmt: skip
    lib.ctraj_from_evaluate.argtypes = [
        ctypes.POINTER(CFrom),
        ctypes.c_double,
        ctypes.POINTER(ctypes.c_double),
    ]
    lib.ctraj_from_evaluate_many.argtypes = [
        ctypes.POINTER(CFrom), ctypes.POINTER(ctypes.c_double), ctypes.c_size_t,
        ctypes.POINTER(ctypes.c_double),
    ]  # fmt: skip
    lib.ctraj_from_peaks.argtypes = [ctypes.POINTER(CFrom), ctypes.POINTER(ctypes.c_double)]
    lib.ctraj_replan.argtypes = [
        ctypes.POINTER(CFrom), ctypes.POINTER(CProfile), ctypes.c_double, ctypes.c_double,
        ctypes.c_double, ctypes.POINTER(CLimits), ctypes.c_double, ctypes.c_char_p,
        ctypes.c_size_t,
    ]  # fmt: skip
    lib.ctraj_plan_from_axes.argtypes = [
        ctypes.POINTER(CFrom), ctypes.c_int, ctypes.POINTER(ctypes.c_double),
        ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_double),
        ctypes.POINTER(CLimits), ctypes.POINTER(COptions), ctypes.POINTER(ctypes.c_int),
        ctypes.c_char_p, ctypes.c_size_t,
    ]  # fmt: skip
    lib.ctraj_status_name.restype = ctypes.c_char_p
    lib.ctraj_version.restype = ctypes.c_char_p
    return lib


def c_limits(limits: Limits | None):
    if limits is None:
        return None
    return CLimits(*(getattr(limits, n) for n in Limits.__dataclass_fields__))


def c_plan(clib, distance, limits, **options):
    """(status, profile, message) of ctraj_plan."""
    opt = COptions(
        options.get("period") or 0.0,
        options.get("settling_time") or 0.0,
        options.get("duration") or 0.0,
        SINE_AT[options.get("sine_at", "pop")],
    )
    out, msg = CProfile(), ctypes.create_string_buffer(256)
    lim = c_limits(limits)
    status = clib.ctraj_plan(
        ctypes.byref(out), distance, None if lim is None else ctypes.byref(lim),
        ctypes.byref(opt), msg, 256,
    )  # fmt: skip
    return status, out, msg.value.decode()


def same(a: float, b: float) -> bool:
    """Bit for bit (NaN's and zeros' signs included)."""
    return float(a).hex() == float(b).hex()


def assert_same_plan(clib, distance, limits, **options):
    """ctraj_plan and plan() fail together, or give the same member, evaluations and peaks
    bit for bit."""
    status, c, msg = c_plan(clib, distance, limits, **options)
    try:
        py = plan(distance, limits, **options)
    except ValueError as exc:
        assert status != 0, f"Python refused ({exc}), C planned"
        assert msg, clib.ctraj_status_name(status)
        return None
    assert status == 0, f"C refused ({clib.ctraj_status_name(status)}: {msg}), Python planned"
    k = len(py.widths)
    assert c.boxes == k
    pairs = [(c.distance, py.distance), (c.period, py.period), (c.gain, py.gain),
             (c.duration, py.duration), *zip(c.widths[:k], py.widths, strict=True)]  # fmt: skip
    assert all(same(x, y) for x, y in pairs), pairs
    assert all(w == 0.0 for w in c.widths[k:])
    out = (ctypes.c_double * 7)()
    times = [-0.1, 0.0, 0.13 * py.duration, 0.5 * py.duration, 0.77 * py.duration, py.duration,
             1.2 * py.duration]  # fmt: skip
    for t in times:
        clib.ctraj_evaluate(ctypes.byref(c), t, out)
        assert all(same(x, y) for x, y in zip(out, py.evaluate(t), strict=True)), t
    ts = (ctypes.c_double * len(times))(*times)
    many = (ctypes.c_double * (7 * len(times)))()
    clib.ctraj_evaluate_many(ctypes.byref(c), ts, len(times), many)
    ref = py.derivatives(np.array(times)).ravel()
    assert all(same(x, y) for x, y in zip(many, ref, strict=True))
    clib.ctraj_peaks(ctypes.byref(c), out)
    peaks = py.windows.peaks()
    names = ("displacement", "velocity", "acceleration", "jerk", "snap", "crackle", "pop")
    assert all(same(out[r], peaks[n]) for r, n in enumerate(names)), (list(out), peaks)
    return py


# ------------------------------------------------------------------ strategies

exponent = st.floats(-3.0, 3.0, allow_nan=False)
limit = st.one_of(st.just(INF), exponent.map(lambda e: 10.0**e))
limits_st = st.one_of(
    st.none(),
    st.builds(
        Limits, velocity=limit, acceleration=limit, jerk=limit, snap=limit, crackle=limit, pop=limit
    ),  # fmt: skip
)
distance_st = st.builds(
    lambda sign, e: sign * 10.0**e, st.sampled_from((1.0, -1.0)), st.floats(-3.0, 3.0)
)
options_st = st.one_of(
    st.fixed_dictionaries({"period": st.floats(-3.0, 0.5).map(lambda e: 10.0**e)}),
    st.fixed_dictionaries({"settling_time": st.floats(-3.0, -0.5).map(lambda e: 10.0**e)}),
    st.just({}),  # free P: planned when a limit on the pulse or above is given
)
sine_st = st.sampled_from(("pop", "crackle", "snap"))
stretch_st = st.one_of(st.none(), st.floats(1.0, 3.0))


def with_duration(distance, limits, options, sine_at, stretch):
    """The options, with a target duration ``stretch`` times the minimum (when planned)."""
    options = dict(options, sine_at=sine_at)
    if stretch is not None:
        try:
            options["duration"] = stretch * plan(distance, limits, **options).duration
        except ValueError:
            pass
    return options


FAST = settings(max_examples=600, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@FAST
@given(distance_st, limits_st, options_st, sine_st, stretch_st)
def test_c_library_agrees_with_the_python_api_bitwise(clib, distance, limits, options, sine_at,
                                                      stretch):  # fmt: skip
    options = with_duration(distance, limits, options, sine_at, stretch)
    assert_same_plan(clib, distance, limits, **options)


def test_c_library_agrees_on_the_benchmark_cases(clib):
    """The cases of benchmarks/plan_speed.py (V/A/J at P = 0.01 s; and with snap, crackle)."""
    rng = np.random.default_rng(0)
    n = 2000
    dist = 10 ** rng.uniform(-1, 2, n)
    v, a, j = (10 ** rng.uniform(-0.5, 1, n) for _ in range(3))
    for i in range(n):
        lim = Limits(velocity=v[i], acceleration=a[i], jerk=j[i])
        assert assert_same_plan(clib, float(dist[i]), lim, period=0.01) is not None
        if i % 4 == 0:
            lim = Limits(velocity=v[i], acceleration=a[i], jerk=j[i], snap=50.0, crackle=5e3)
            assert assert_same_plan(clib, float(dist[i]), lim) is not None


def test_c_library_agrees_on_thousands_of_random_requests(clib):
    """Random limits (each absent or 10^[-3, 3]), distances, periods (fixed, a settling time's
    multiple, free), sine levels and target durations: C and Python alike, bit for bit (or
    both refuse)."""
    rng = np.random.default_rng(31)
    planned = 0
    for _ in range(3000):
        e = rng.uniform(-3, 3, 6)
        lim = Limits(*np.where(rng.random(6) < 0.4, INF, 10.0**e).tolist())
        distance = float(rng.choice((-1.0, 1.0)) * 10.0 ** rng.uniform(-3, 3))
        mode = rng.integers(3)
        options = {"sine_at": ("pop", "crackle", "snap")[rng.integers(3)]}
        if mode == 0:
            options["period"] = float(10.0 ** rng.uniform(-3, 0.5))
        elif mode == 1:
            options["settling_time"] = float(10.0 ** rng.uniform(-3, -0.5))
        stretch = float(rng.uniform(1, 3)) if rng.random() < 0.3 else None
        options = with_duration(distance, lim, options, options.pop("sine_at"), stretch)
        planned += assert_same_plan(clib, distance, lim, **options) is not None
    assert planned > 1500  # most requests are plans, the rest checked to fail alike


@pytest.mark.parametrize(
    "distance, limits, options, code",
    [
        (0.0, None, {"period": 1.0}, "CTRAJ_EDISTANCE"),
        (math.nan, None, {"period": 1.0}, "CTRAJ_EDISTANCE"),
        (1.0, None, {"period": -1.0}, "CTRAJ_EPERIOD"),
        (1.0, None, {"period": 1.0, "settling_time": 0.1}, "CTRAJ_EPERIOD"),
        (1.0, Limits(velocity=1.0), {}, "CTRAJ_ENOPERIOD"),
        (1.0, None, {"period": 1.0, "duration": 1.0}, "CTRAJ_EDURATION"),
        (1e300, None, {"period": 1e-300}, "CTRAJ_ERANGE"),
    ],
)
def test_c_library_errors_name_their_parameter(clib, distance, limits, options, code):
    status, _, msg = c_plan(clib, distance, limits, **options)
    assert clib.ctraj_status_name(status).decode() == code
    name = {"CTRAJ_EDISTANCE": "distance", "CTRAJ_EPERIOD": "period", "CTRAJ_ENOPERIOD": "period",
            "CTRAJ_EDURATION": "duration", "CTRAJ_ERANGE": ""}[code]  # fmt: skip
    assert name in msg and "\n" not in msg and len(msg) > 20
    with pytest.raises(ValueError):
        plan(distance, limits, **options)
    bad = CLimits(1.0, -1.0, INF, INF, INF, INF)
    out, buf = CProfile(), ctypes.create_string_buffer(256)
    opt = COptions(1.0, 0.0, 0.0, 4)
    assert clib.ctraj_plan(ctypes.byref(out), 1.0, ctypes.byref(bad), ctypes.byref(opt), buf,
                           256) == -2  # fmt: skip
    assert buf.value.decode().startswith("acceleration must be a number > 0")
    opt.sine_at = 5
    assert clib.ctraj_plan(ctypes.byref(out), 1.0, None, ctypes.byref(opt), buf, 256) == -7
    assert clib.ctraj_plan(None, 1.0, None, ctypes.byref(opt), buf, 256) == -10


axis_limit = st.builds(Limits, velocity=limit, acceleration=limit, jerk=limit)
point = st.lists(st.floats(-10.0, 10.0, allow_nan=False), min_size=4, max_size=4)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(point, point, st.lists(axis_limit, min_size=4, max_size=4),
       st.one_of(st.none(), st.builds(Limits, velocity=limit, acceleration=limit)),
       st.floats(-2.5, 0.0))  # fmt: skip
def test_c_lines_agree_with_point_to_point_bitwise(clib, start, end, axis_limits, path, log_p):
    period = 10.0**log_p
    axes = ("x", "y", "z", "psi")
    line, msg = CLine(), ctypes.create_string_buffer(256)
    arr = ctypes.c_double * 4
    lims = (CLimits * 4)(*(c_limits(lim) for lim in axis_limits))
    cpath = c_limits(path)
    opt = COptions(period, 0.0, 0.0, 4)
    status = clib.ctraj_plan_line(
        ctypes.byref(line), 4, arr(*start), arr(*end), lims,
        None if cpath is None else ctypes.byref(cpath), 7, ctypes.byref(opt), msg, 256,
    )  # fmt: skip
    try:
        py = point_to_point(start, end, axes=axes, limits=dict(zip(axes, axis_limits,
                            strict=True)), path_limits=path, period=period)  # fmt: skip
    except ValueError:
        assert status != 0
        return
    assert status == 0, msg.value
    pr = py.profile
    assert same(line.profile.distance, pr.distance) and same(line.profile.gain, pr.gain)
    assert all(same(x, y) for x, y in zip(line.direction[:4], py.direction, strict=True))
    out = (ctypes.c_double * 28)()
    for t in (-1.0, 0.0, 0.3 * pr.duration, 0.6 * pr.duration, pr.duration, 2 * pr.duration):
        clib.ctraj_line_evaluate(ctypes.byref(line), t, out)
        assert all(same(x, y) for x, y in zip(out, py.columns_at(t), strict=True)), t


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.floats(-1.0, 1.0), min_size=5, max_size=5), st.floats(-20.0, 20.0),
       st.floats(-1.0, 1.0), st.sampled_from(("period", "settling_time", "free")),
       st.one_of(st.none(), st.floats(1.0, 2.0)))  # fmt: skip
@example([0.0] * 5, 5e-324, 0.0, "settling_time", None)  # a member too small: P only resolved
def test_c_plans_from_a_state_agree_with_plan_from_bitwise(clib, state, target, v1, mode,
                                                           stretch):  # fmt: skip
    """ctraj_plan_from and cosim.trajectory.plan_from: the same plan and evaluations bit for
    bit, or both refuse (a start beyond the limits, a brake beyond them, ...)."""
    x0, v0, a0, j0, s0 = state
    options = {"period": {"period": 0.05}, "settling_time": {"settling_time": 0.0125}}
    assert_same_from(clib, (0.0, 1.5 * v0, 1.5 * a0, 4 * j0, 20 * s0), (target, 1.5 * v1),
                     options.get(mode, {}), stretch)  # fmt: skip


def test_c_plans_from_random_states_agree_with_plan_from(clib):
    rng = np.random.default_rng(34)
    planned = 0
    for _ in range(60):
        state = (0.0, *(rng.uniform(-1, 1, 4) * (1.0, 1.0, 2.0, 5.0)).tolist())
        stretch = 1.5 if rng.random() < 0.3 else None
        goal = (float(rng.uniform(-20, 20)), float(rng.uniform(-1, 1)))
        planned += assert_same_from(clib, state, goal, {"period": 0.05}, stretch)
    assert planned > 30


def test_c_replans_of_a_motion_in_progress_agree_with_plan_from_motion(clib):
    """ctraj_replan and cosim.trajectory.plan_from_motion: the same plan bit for bit (or both
    refuse), at random times of random moves towards random targets."""
    from cosim.trajectory import State, plan_from_motion

    rng = np.random.default_rng(342)
    lim, planned = FROM_LIMITS, 0
    for _ in range(60):
        distance = float(rng.choice((-1.0, 1.0)) * 10 ** rng.uniform(-1, 1.3))
        motion = plan(distance, lim, period=0.05)
        status, cmotion, _ = c_plan(clib, distance, lim, period=0.05)
        assert status == 0
        t = float(rng.uniform(-0.2, 1.2) * motion.duration)
        goal = State(float(rng.uniform(-20, 20)), float(rng.uniform(-1, 1)))
        duration = 0.0
        if rng.random() < 0.3:
            try:
                duration = 1.5 * plan_from_motion(motion, t, goal, lim).duration
            except ValueError:
                pass
        c, msg, lim_c = CFrom(), ctypes.create_string_buffer(256), c_limits(lim)
        status = clib.ctraj_replan(
            ctypes.byref(c), ctypes.byref(cmotion), t, goal.position, goal.velocity,
            ctypes.byref(lim_c), duration, msg, 256,
        )  # fmt: skip
        try:
            py = plan_from_motion(motion, t, goal, lim, duration=duration or None)
        except ValueError as exc:
            assert status != 0, f"Python refused ({exc}), C planned"
            continue
        assert status == 0, msg.value
        planned += 1
        assert same(c.period, py.period) and same(c.duration, py.duration)
        out = (ctypes.c_double * 7)()
        for tt in (-0.1, 0.0, 0.4 * py.duration, py.duration, py.duration + 1.0):
            clib.ctraj_from_evaluate(ctypes.byref(c), tt, out)
            assert all(same(x, y) for x, y in zip(out, py.evaluate(tt), strict=True)), tt
    assert planned > 40


def test_c_synchronised_axes_agree_with_plan_from_axes(clib):
    """ctraj_plan_from_axes and cosim.trajectory.plan_from_axes (one C synchronisation,
    traj_plan_from_axes): the same plans bit for bit, or both refuse naming the same axis."""
    from cosim.trajectory import State, plan_from_axes

    rng = np.random.default_rng(343)
    per_axis = [FROM_LIMITS, FROM_LIMITS, Limits(1.0, 2.0, 4.0, 20.0, 50.0, 1000.0)]
    planned = refused = 0
    for k in range(40):
        starts = [State(float(rng.uniform(-3, 3)), *(rng.uniform(-1, 1, 3) * (1.0, 1.0, 2.0)))
                  for _ in range(3)]  # fmt: skip
        goals = [State(float(rng.uniform(-3, 3)), float(rng.uniform(-0.5, 0.5)))
                 for _ in range(3)]  # fmt: skip
        duration = 0.0 if k % 4 else 12.0
        c = (CFrom * 3)()
        flat = (ctypes.c_double * 21)(*(x for st_ in starts for x in st_.as_tuple()))
        pos = (ctypes.c_double * 3)(*(g.position for g in goals))
        vel = (ctypes.c_double * 3)(*(g.velocity for g in goals))
        lims = (CLimits * 3)(*(c_limits(lim) for lim in per_axis))
        opt, bad = COptions(0.2, 0.0, duration, 0), ctypes.c_int(7)
        msg = ctypes.create_string_buffer(256)
        status = clib.ctraj_plan_from_axes(c, 3, flat, pos, vel, lims, ctypes.byref(opt),
                                           ctypes.byref(bad), msg, 256)  # fmt: skip
        try:
            py = plan_from_axes(starts, goals, per_axis, period=0.2, duration=duration or None,
                                names=("a0", "a1", "a2"))  # fmt: skip
        except ValueError as exc:
            assert status != 0, f"Python refused ({exc}), C planned"
            named = f"a{bad.value}: " if bad.value >= 0 else "duration must be >= the slowest"
            assert str(exc).startswith(named), (str(exc), bad.value)
            refused += 1
            continue
        assert status == 0, msg.value
        planned += 1
        out = (ctypes.c_double * 7)()
        for i, ax in enumerate(py.axes):
            assert same(c[i].duration, ax.duration) and same(c[i].period, ax.period)
            for tt in (0.0, 0.3 * ax.duration, ax.duration):
                clib.ctraj_from_evaluate(ctypes.byref(c[i]), tt, out)
                assert all(same(x, y) for x, y in zip(out, ax.evaluate(tt), strict=True))
    assert planned > 20 and refused > 0, (planned, refused)


FROM_LIMITS = Limits(velocity=2.0, acceleration=2.0, jerk=5.0, snap=30.0, crackle=300.0)


def assert_same_from(clib, state, goal, options, stretch) -> bool:
    """True when both planned (and agree bit for bit), False when both refused."""
    from cosim.trajectory import State, plan_from

    lim = FROM_LIMITS
    start, goal = State(*state), State(*goal)
    options = dict(options)
    if stretch is not None:
        try:
            shortest = plan_from(start, goal, lim, **options).duration
            if shortest > 0.0:  # (no motion: no duration to stretch; Python refuses 0)
                options["duration"] = stretch * shortest
        except ValueError:
            pass
    c, msg = CFrom(), ctypes.create_string_buffer(256)
    opt = COptions(options.get("period", 0.0), options.get("settling_time", 0.0),
                   options.get("duration", 0.0), 4)  # fmt: skip
    arr = (ctypes.c_double * 7)(*start.as_tuple())
    lim_c = c_limits(lim)
    status = clib.ctraj_plan_from(
        ctypes.byref(c), arr, goal.position, goal.velocity, ctypes.byref(lim_c),
        ctypes.byref(opt), msg, 256,
    )  # fmt: skip
    try:
        py = plan_from(start, goal, lim, **options)
    except ValueError as exc:
        assert status != 0, f"Python refused ({exc}), C planned"
        return False
    assert status == 0, msg.value
    assert same(c.period, py.period) and same(c.duration, py.duration)
    out = (ctypes.c_double * 7)()
    for t in (-0.5, 0.0, 0.21 * py.duration, 0.5 * py.duration, py.duration, py.duration + 1):
        clib.ctraj_from_evaluate(ctypes.byref(c), t, out)
        assert all(same(x, y) for x, y in zip(out, py.evaluate(t), strict=True)), t
    clib.ctraj_from_peaks(ctypes.byref(c), out)
    names = ("velocity", "acceleration", "jerk", "snap", "crackle", "pop")
    peaks = py.peaks()
    assert all(same(out[i], peaks[n]) for i, n in enumerate(names)), (list(out), peaks)
    return True


# ------------------------------------------------------------------ the Python one-call path


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(distance_st, limits_st, options_st, sine_st, stretch_st, st.booleans())
def test_one_call_path_equals_the_step_by_step_path(distance, limits, options, sine_at,
                                                    stretch, integral):  # fmt: skip
    """plan() through cosim/csrc/planfast.c (when built) and through smooth._plan: the same
    profile, field for field, bit for bit, or the same error message."""
    options = with_duration(distance, limits, options, sine_at, stretch)
    if integral and float(distance).is_integer():
        distance = int(distance)
    args = (options.get("period"), options.get("settling_time"), options.get("duration"), (),
            sine_at)  # fmt: skip
    try:
        slow = smooth_module._plan(distance, limits, *args)
    except ValueError as exc:
        with pytest.raises(ValueError) as fast_exc:
            plan(distance, limits, **options)
        assert str(fast_exc.value) == str(exc)
        return
    fast = plan(distance, limits, **options)
    assert type(fast) is type(slow)
    for name in ("distance", "period", "gain", "duration", "direction"):
        assert same(getattr(fast, name), getattr(slow, name)), name
    assert type(fast.widths) is tuple and len(fast.widths) == len(slow.widths)
    assert all(same(a, b) for a, b in zip(fast.widths, slow.widths, strict=True))
    assert fast.windows == slow.windows and fast.peaks() == slow.peaks()
    t = np.linspace(-0.1, 1.1 * fast.duration, 9)
    assert np.array_equal(fast.derivatives(t), slow.derivatives(t))


def test_the_one_call_module_is_used_and_built_from_these_sources():
    """cosim._planfast is built by pip install and by cosim/_core_build.py; the planner uses it
    (a stale build would be refused by its digest)."""
    from cosim import _planfast
    from cosim._planfast_build import digest

    if _planfast.digest() != digest():
        pytest.skip("cosim._planfast is older than fmus/ (rebuild: python cosim/_core_build.py)")
    assert smooth_module._FAST is _planfast.plan
    p = plan(64.0, period=1.0)
    assert "windows" not in vars(p) and p.widths == (1.0, 2.0, 4.0, 8.0)
    assert _planfast.plan(64.0, None, 1.0, None, None, (1.0,), "pop") is None  # suppression
    assert _planfast.plan(True, None, 1.0, None, None, (), "pop") is None  # a bool: Python
    assert _planfast.plan(64.0, None, 0.0, None, None, (), "pop") is None  # period 0: refused
    back = pickle.loads(pickle.dumps(p))  # to other processes (the sweep's workers)
    assert vars(back) == vars(p) and back.windows == p.windows
    assert back.evaluate(3.0) == p.evaluate(3.0)


# ------------------------------------------------------------------ the installed layout


def pkg_config(prefix: Path, *args: str) -> list[str]:
    env = dict(os.environ, PKG_CONFIG_PATH=str(prefix / "lib" / "pkgconfig"))
    out = subprocess.run(["pkg-config", *args, "cosim-trajectory"], env=env, check=True,
                         capture_output=True, text=True).stdout  # fmt: skip
    return out.split()


def check_figure2(output: str) -> None:
    """The example's numbers: Figure 2's peaks exactly, and the Python API's bit for bit."""
    values = dict(re.findall(r"^peak (\w+) (\S+)$", output, re.M))
    assert {k: float(v) for k, v in values.items()} == {
        "pop": 2 * math.pi, "crackle": 2.0, "snap": 1.0, "jerk": 1.0, "acceleration": 2.0,
        "velocity": 8.0, "displacement": 64.0,
    }  # fmt: skip
    assert {k: float(v) for k, v in values.items()} == plan(64.0, period=1.0).peaks()
    assert "widths 1 2 4 8 duration 16" in output
    assert (
        "at 16 s: position 64 velocity 0" in output and "at 8 s: position 32 velocity 8" in output
    )


def test_c_example_plans_figure2_through_pkg_config_shared_and_static(prefix, tmp_path):
    cc = shutil.which("gcc") or shutil.which("cc")
    if shutil.which("pkg-config") is None:
        pytest.skip("pkg-config is not installed (the .pc file is what this test reads)")
    src = str(EXAMPLES / "figure2.c")
    strict = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic"]
    shared = tmp_path / "figure2"
    subprocess.run([cc, *strict, src, *pkg_config(prefix, "--cflags", "--libs"), "-o",
                    str(shared)], check=True)  # fmt: skip
    static = tmp_path / "figure2_static"
    include = pkg_config(prefix, "--cflags")
    subprocess.run([cc, *strict, src, *include, str(prefix / "lib" / "libcosim_trajectory.a"),
                    "-lm", "-o", str(static)], check=True)  # fmt: skip
    for exe in (shared, static):
        run = subprocess.run([str(exe)], capture_output=True, text=True, check=True, timeout=60)
        check_figure2(run.stdout)
    # the shared one really is the library (its soname carries the ABI version)
    abi, version = _capi_build.versions()
    assert f"cosim-trajectory {version} (ABI {abi})" in run.stdout
    if shutil.which("readelf"):
        dyn = subprocess.run(["readelf", "-d", str(shared)], capture_output=True, text=True)
        assert f"libcosim_trajectory.so.{abi}" in dyn.stdout
        dyn = subprocess.run(["readelf", "-d", str(static)], capture_output=True, text=True)
        assert "libcosim_trajectory" not in dyn.stdout


def test_c_library_exports_only_its_interface(prefix):
    if shutil.which("nm") is None:
        pytest.skip("nm is not installed (it lists the exported symbols)")
    abi, _ = _capi_build.versions()
    out = subprocess.run(["nm", "-D", "--defined-only", str(prefix / "lib" /
                          _capi_build.shared_names(abi)[0])], capture_output=True, text=True,
                         check=True).stdout  # fmt: skip
    symbols = {line.split()[-1] for line in out.splitlines() if " T " in line}
    header = (prefix / "include" / "cosim_trajectory.h").read_text()
    declared = set(re.findall(r"CTRAJ_API [^;]*?\b(ctraj_\w+)\(", header))
    assert symbols == declared, symbols ^ declared


def test_c_example_is_clean_under_valgrind(prefix, tmp_path):
    if shutil.which("valgrind") is None:
        pytest.skip("valgrind is not installed (the memcheck run of the example)")
    cc = shutil.which("gcc") or shutil.which("cc")
    exe = tmp_path / "figure2"
    lib = prefix / "lib"
    subprocess.run([cc, "-std=c99", "-g", str(EXAMPLES / "figure2.c"), f"-I{prefix / 'include'}",
                    f"-L{lib}", f"-Wl,-rpath,{lib}", "-lcosim_trajectory", "-o", str(exe)],
                   check=True)  # fmt: skip
    run = subprocess.run(["valgrind", "-q", "--error-exitcode=99", "--leak-check=full",
                          "--errors-for-leak-kinds=all", str(exe)], capture_output=True,
                         text=True, timeout=120)  # fmt: skip
    assert run.returncode == 0, run.stderr
    check_figure2(run.stdout)


def test_cmake_config_package_builds_the_c_and_cpp_examples(prefix, tmp_path):
    for tool in ("cmake", "c++"):
        if shutil.which(tool) is None:
            pytest.skip(f"{tool} is not installed (the CMake config package's build)")
    build = tmp_path / "build"
    cmake_dir = prefix / "lib" / "cmake" / "CosimTrajectory"
    subprocess.run(["cmake", "-S", str(EXAMPLES), "-B", str(build), "-DCMAKE_BUILD_TYPE=Release",
                    f"-DCosimTrajectory_DIR={cmake_dir}"], check=True, capture_output=True,
                   timeout=120)  # fmt: skip
    subprocess.run(["cmake", "--build", str(build)], check=True, capture_output=True,
                   timeout=120)  # fmt: skip
    for name in ("figure2", "figure2_static"):
        run = subprocess.run([str(build / name)], capture_output=True, text=True, check=True)
        check_figure2(run.stdout)
    run = subprocess.run([str(build / "line")], capture_output=True, text=True, check=True)
    rows = [line.split() for line in run.stdout.splitlines()[1:]]
    last = [float(v) for v in rows[-1][2:10:2]]
    duration = float(run.stdout.split()[1])
    assert duration > 0 and len(rows) == int(duration / 0.1 + 1e-9) + 1
    final = point_to_point([0, 0, 0, 0], [3.0, -2.0, 1.0, math.pi / 2], limits=Limits(
        velocity=2.0, acceleration=3.0, jerk=10.0), path_limits=Limits(velocity=1.5),
        period=0.05)  # fmt: skip
    assert abs(final.duration - duration) < 1e-6
    t_last = float(rows[-1][0])
    expect = final.columns_at(t_last)
    assert np.allclose(last, [expect[0], expect[7], expect[14], expect[21]], atol=1e-5)


def test_capi_locator_names_the_install_prefix(tmp_path, monkeypatch, capsys):
    from cosim import capi

    monkeypatch.setattr(capi, "prefix", lambda: tmp_path)
    assert capi.main(["--cmake"]) == 1  # not built there: one line, exit 1
    assert "not built" in capsys.readouterr().err
    (tmp_path / "include").mkdir()
    (tmp_path / "include" / "cosim_trajectory.h").write_text("")
    assert capi.main(["--pkgconfig"]) == 0
    assert capsys.readouterr().out.strip() == str(tmp_path / "lib" / "pkgconfig")
    assert capi.main(["--libs"]) == 0
    assert "-lcosim_trajectory" in capsys.readouterr().out


if sys.platform.startswith("win"):  # the library is built for ELF platforms and macOS
    pytestmark = pytest.mark.skip(reason="the C library is not built on Windows")
