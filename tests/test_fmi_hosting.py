"""The master hosts every FMU kind the field exports: FMI 2.0 and 3.0, co-simulation and model
exchange (CVODE, Euler, RK4 with events), every scalar type, termination, start values and
times, initialisation of connected inputs, the FMUs' own log, the call sequence at the edges;
checked on the project's own test FMUs (``fmus/testmodels``: built here, no fetched code)
against analytic solutions.

Analytic anchors: the bouncing ball falls from h0 as h = h0 - g t^2 / 2, bounces first at
t_b = sqrt(2 h0 / g) with v+ = e g t_b; Dahlquist's x' = -k x is x0 exp(-k (t - t0)); the
stair counts whole seconds and ends the simulation at t = max_counter - 1.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
from conftest import shared_test_fmu

from cosim.fmi import FmuInstance, FmuLoadError, FmuStepError
from cosim.run import RunSession
from cosim.spec import parse_scenario
from cosim.spec.solver import SolverSpec

G, H0, E = 9.81, 1.0, 0.7
T_BOUNCE = math.sqrt(2 * H0 / G)


@pytest.fixture(scope="module")
def tfmus(tmp_path_factory):
    """(model, version[, variant]) -> FMU path of the test models used here (built once per
    run: conftest.shared_test_fmu)."""

    def build(model, version, **kw):
        return shared_test_fmu(tmp_path_factory, model, version, **kw)

    keys = [(m, v) for m in ("bouncing_ball", "stair", "stiff", "feedthrough", "dahlquist",
                             "logger") for v in (2, 3)]  # fmt: skip
    with ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
        paths = dict(zip(keys, pool.map(lambda k: build(k[0], k[1]), keys), strict=True))
        paths[("logger", 2, "once")] = build("logger", 2, once_per_process=True)
        paths[("feedthrough", 3, "array")] = build("feedthrough", 3, array_out=True)
        paths[("dahlquist", 2, "me")] = build("dahlquist", 2, interfaces=("me",))
    return paths


def _run(text: str, tmp_path: Path, **kw):
    path = tmp_path / "s.toml"
    path.write_text(text)
    sc = parse_scenario(text, path)
    with RunSession(sc) as s:
        return s.run(publish_every=0, **kw)


def _ball(h, v, t_b, t):
    """(h, v) of the ball at t after its first bounce at t_b (e, g as above)."""
    dt = t - t_b
    v_plus = E * G * t_b
    return v_plus * dt - G / 2 * dt * dt, v_plus - G * dt


# --------------------------------------------------------------------------- model exchange
@pytest.mark.parametrize("version", (2, 3))
def test_me_rk4_locates_the_bounce_and_follows_the_analytic_flight(tfmus, version):
    """RK4 is exact on h'' = -g, so with the bounce located by bisection (1e-12 s) every
    sample before and after it is the analytic one to 1e-9 m."""
    spec = SolverSpec(name="rk4", event_tolerance=1e-12)
    with FmuInstance(tfmus[("bouncing_ball", version)], "b", interface="me", solver=spec,
                     stop_time=1.0) as f:  # fmt: skip
        f.bind([], ["h", "v", "bounces"])
        h = 0.01
        rows = [(k * h + h, *f.do_step(k * h, h, [])) for k in range(80)]
    for t, hh, vv, n in rows:
        if t < T_BOUNCE:
            assert n == 0 and abs(hh - (H0 - G * t * t / 2)) < 1e-9 and abs(vv + G * t) < 1e-9
        else:
            assert n == 1
            eh, ev = _ball(hh, vv, T_BOUNCE, t)
            assert abs(hh - eh) < 1e-9 and abs(vv - ev) < 1e-9, (t, hh, eh)


@pytest.mark.parametrize("version", (2, 3))
def test_me_cvode_follows_the_analytic_flight(tfmus, version):
    spec = SolverSpec(name="cvode", rtol=1e-10, atol=1e-12)
    with FmuInstance(tfmus[("bouncing_ball", version)], "b", interface="me", solver=spec,
                     stop_time=1.0) as f:  # fmt: skip
        f.bind([], ["h", "v"])
        for k in range(80):
            t = k * 0.01 + 0.01
            hh, vv = f.do_step(k * 0.01, 0.01, [])
            exp = (H0 - G * t * t / 2, -G * t) if t < T_BOUNCE else _ball(hh, vv, T_BOUNCE, t)
            assert abs(hh - exp[0]) < 1e-7 and abs(vv - exp[1]) < 1e-6, (t, hh, exp)


def test_me_euler_at_the_steps_end_is_fmusims_scheme(tfmus):
    """One explicit Euler step per communication step from t_k = k h to t_k+1 = (k + 1) h
    (a step of t_k+1 - t_k, as fmusim's Euler), the state event taken at the end of the step
    it happened in (no location): h_{k+1} = h_k + dt v_k, v_{k+1} = v_k + dt (-g)."""
    spec = SolverSpec(name="euler", locate_events=False)
    with FmuInstance(tfmus[("bouncing_ball", 2)], "b", interface="me", solver=spec) as f:
        f.bind([], ["h", "v"])
        hh, vv, step = H0, 0.0, 0.01
        for k in range(40):  # before the first bounce
            got = f.do_step(k * step, step, [])
            dt = (k + 1) * step - k * step
            hh, vv = hh + dt * vv, vv + dt * -G
            assert got == [hh, vv]


def test_dahlquist_from_a_start_time_to_the_exact_stop_time(tfmus, tmp_path):
    """start_time = 1 s, stop 1.3 s in 3 steps of 0.1 s: the time column runs 1.0 .. 1.3
    exactly (the last step is clamped to the stop time) and x = exp(-(t - 1))."""
    r = _run(f"""
name = "d"
step = 0.1
start_time = 1.0
stop_time = 1.3
record = ["d.x"]
[components.d]
fmu = "{tfmus[("dahlquist", 3)]}"
interface = "me"
solver = {{ name = "cvode", rtol = 1e-10, atol = 1e-12 }}
""", tmp_path)  # fmt: skip
    assert r.ok, r.error
    assert r.rows[0, 0] == 1.0 and r.rows[-1, 0] == 1.3 and len(r.rows) == 4
    np.testing.assert_allclose(r.column("d.x"), np.exp(-(r.rows[:, 0] - 1.0)), rtol=1e-8)


def test_an_fmu_with_one_interface_is_run_through_it(tfmus):
    with FmuInstance(tfmus[("dahlquist", 2, "me")], "d") as f:
        assert f.interface == "me"
    with pytest.raises(FmuLoadError, match="no co-simulation interface"):
        FmuInstance(tfmus[("dahlquist", 2, "me")], "d", interface="cs")


def test_stiff_model_with_cvode_and_non_finite_euler(tfmus):
    """mu = 1000: CVODE (BDF) integrates it; explicit Euler at 1e-3 s diverges, and the run
    fails naming the state and the time (a non-finite state)."""
    with FmuInstance(tfmus[("stiff", 2)], "s", interface="me", solver=SolverSpec()) as f:
        f.bind([], ["x0"])
        for k in range(100):
            (x0,) = f.do_step(k * 0.01, 0.01, [])
        assert 1.9 < x0 < 2.0  # on the slow manifold, near its start
    with FmuInstance(tfmus[("stiff", 2)], "s", interface="me",
                     solver=SolverSpec(name="euler", substeps=10)) as f:  # fmt: skip
        f.bind([], ["x0"])
        with pytest.raises(FmuStepError, match=r"state x[01] is (-?inf|nan) at t = |non-finite"):
            for k in range(1000):
                f.do_step(k * 0.01, 0.01, [])


def test_a_chattering_model_fails_in_one_line(tfmus, tmp_path):
    """v_min = 0: the ball bounces ever faster (Zeno); more than max_events events in one
    communication step fail, naming the component and the time."""
    r = _run(f"""
name = "zeno"
step = 0.1
stop_time = 5.0
record = ["b.h"]
[components.b]
fmu = "{tfmus[("bouncing_ball", 2)]}"
interface = "me"
solver = {{ name = "cvode", max_events = 20 }}
parameters = {{ v_min = 0.0 }}
""", tmp_path)  # fmt: skip
    assert r.status == "failed" and r.failed_component == "b", r.error
    assert "chattering: more than 20 events" in r.error and "solver.max_events" in r.error
    assert 1 < r.steps_done < 50


@pytest.mark.parametrize("backend", ("python", "native"))
@pytest.mark.parametrize(("interface", "version"), [("cs", 2), ("cs", 3), ("me", 2), ("me", 3)])
def test_a_terminating_model_ends_the_run_normally(tfmus, tmp_path, interface, version,
                                                   backend):  # fmt: skip
    """The stair ends the simulation at t = 9 s (FMI 2.0 CS: Discard + fmi2Terminated; FMI
    3.0 and ME: terminateSimulation): status fmu-terminated (exit 0), rows up to 9 s kept."""
    r = _run(f"""
name = "stair"
step = 0.2
stop_time = 12.0
record = ["s.counter", "s.y"]
[components.s]
fmu = "{tfmus[("stair", version)]}"
interface = "{interface}"
""", tmp_path, backend=backend)  # fmt: skip
    assert r.status == "fmu-terminated", r.error
    assert r.error == "terminated by s at t = 9 s"
    assert r.rows[-1, 0] == pytest.approx(9.0) and r.steps_done == 45
    counter = r.column("s.counter")
    assert counter[0] == 1 and counter[-2] == 9 and counter[-1] in (9, 10)
    assert np.array_equal(counter[:-1], np.floor(r.rows[:-1, 0] + 1e-9) + 1)


def test_cosim_run_of_one_fmu_alone(tfmus, tmp_path):
    """`cosim run model.fmu`: its default experiment, --set of a start value, every output
    recorded; a terminating model exits 0."""
    out = tmp_path / "ball"
    p = subprocess.run(
        [sys.executable, "-m", "cosim.cli", "run", str(tfmus[("bouncing_ball", 3)]),
         "--interface", "me", "--solver", "rk4,event_tolerance=1e-12", "--set", "h=2",
         "--stop-time", "0.5", "--step", "0.01", "--no-progress", "--out", str(out)],
        capture_output=True, text=True, timeout=120)  # fmt: skip
    assert p.returncode == 0, p.stderr
    header = (out / "results.csv").read_text().splitlines()[0].split(",")
    assert header == ["time", "bouncing_ball.h", "bouncing_ball.v", "bouncing_ball.bounces"]
    rows = np.loadtxt(out / "results.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(rows[:, 1], 2.0 - G * rows[:, 0] ** 2 / 2, atol=1e-9)  # from 2 m
    stair = subprocess.run(
        [sys.executable, "-m", "cosim.cli", "run", str(tfmus[("stair", 2)]), "--stop-time",
         "12", "--step", "0.5", "--no-progress", "--out", str(tmp_path / "stair")],
        capture_output=True, text=True, timeout=120)  # fmt: skip
    assert stair.returncode == 0, stair.stderr
    assert "terminated by stair at t = 9 s" in stair.stderr


def test_bad_solver_settings_name_the_key_and_line(tfmus, tmp_path):
    text = f"""
name = "bad"
step = 0.1
stop_time = 1.0
[components.b]
fmu = "{tfmus[("bouncing_ball", 2)]}"
interface = "me"
solver = {{ name = "cvode", substeps = 4 }}
"""
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ValueError, match=r"bad.toml:8: .*solver key 'substeps' is not a "
                       r"setting of cvode"):  # fmt: skip
        parse_scenario(text, path)
    p = subprocess.run([sys.executable, "-m", "cosim.cli", "run", str(path), "--no-progress"],
                       capture_output=True, text=True, timeout=60, cwd=tmp_path)  # fmt: skip
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1, p.stderr


# --------------------------------------------------------------------------- types, initialisation
FT_TYPES = {
    2: {"float64_continuous": 0.25, "int32": -123456, "boolean": True, "enum": 2},
    3: {"float64_continuous": 0.25, "float32_continuous": 0.5, "int8": -100, "uint8": 200,
        "int16": -30000, "uint16": 60000, "int32": -123456, "uint32": 4000000000,
        "int64": -(2**40), "uint64": 2**40, "boolean": True, "enum": 3},
}  # fmt: skip


@pytest.mark.parametrize("version", (2, 3))
@pytest.mark.parametrize("backend", ("python", "native"))
def test_every_scalar_type_is_connected_recorded_and_initialised(tfmus, tmp_path, version,
                                                                 backend):  # fmt: skip
    """a's inputs are start values; a.X_out -> b.X_in for every type; b's outputs equal them
    from row 0 on: connected inputs are set in Initialization Mode from their sources' initial
    outputs, in the dependency order (b after a)."""
    types = FT_TYPES[version]
    params = ", ".join(f"{k}_in = {str(v).lower()}" for k, v in types.items())
    conns = ", ".join(f'"a.{k}_out -> b.{k}_in"' for k in types)
    record = ", ".join(f'"b.{k}_out"' for k in types)
    text = f"""
name = "types"
step = 0.1
stop_time = 0.5
connections = [{conns}]
record = [{record}]
[components.b]
fmu = "{tfmus[("feedthrough", version)]}"
[components.a]
fmu = "{tfmus[("feedthrough", version)]}"
parameters = {{ {params} }}
"""
    r = _run(text, tmp_path, backend=backend)  # native: the C loop calls back into the host
    assert r.ok, r.error
    for k, v in types.items():
        col = r.column(f"b.{k}_out")
        assert np.all(col == float(v)), (k, col)


def test_start_values_and_enumerations_by_name(tfmus, tmp_path):
    r = _run(f"""
name = "sv"
step = 0.1
stop_time = 0.2
record = ["b.h", "f.enum_out"]
[components.b]
fmu = "{tfmus[("bouncing_ball", 2)]}"
interface = "me"
parameters = {{ h = 2.0 }}
[components.f]
fmu = "{tfmus[("feedthrough", 2)]}"
parameters = {{ enum_in = "Option 3" }}
""", tmp_path)  # fmt: skip
    assert r.ok, r.error
    assert r.column("b.h")[0] == 2.0 and np.all(r.column("f.enum_out") == 3)


def test_a_calculated_variable_is_not_a_start_value(tfmus, tmp_path):
    text = f"""
name = "bad"
step = 0.1
stop_time = 0.2
[components.s]
fmu = "{tfmus[("stair", 2)]}"
parameters = {{ y = 3.0 }}
"""
    path = tmp_path / "bad.toml"
    path.write_text(text)
    p = subprocess.run([sys.executable, "-m", "cosim.cli", "run", str(path), "--no-progress",
                        "--out", str(tmp_path / "o")], capture_output=True, text=True,
                       timeout=60)  # fmt: skip
    assert p.returncode == 2, p.stderr
    assert f"{path}:7: unknown parameter s.y (s.y is output" in p.stderr
    assert "not settable" in p.stderr and len(p.stderr.strip().splitlines()) == 1


def test_arrays_and_strings_into_numbers_are_refused_in_one_line(tfmus, tmp_path):
    """(A String into a String is connected: tests/test_string_signals.py.)"""
    for conn, why in (("a.y_array -> b.float64_continuous_in", "is an array"),
                      ("a.string_out -> b.float64_continuous_in",
                       "a String connects to a String only")):  # fmt: skip
        text = f"""
name = "bad"
step = 0.1
stop_time = 0.2
connections = ["{conn}"]
[components.a]
fmu = "{tfmus[("feedthrough", 3, "array")]}"
[components.b]
fmu = "{tfmus[("feedthrough", 3)]}"
"""
        path = tmp_path / "bad.toml"
        path.write_text(text)
        p = subprocess.run([sys.executable, "-m", "cosim.cli", "run", str(path),
                            "--no-progress", "--out", str(tmp_path / "o")],
                           capture_output=True, text=True, timeout=60)  # fmt: skip
        assert p.returncode == 2 and why in p.stderr and f"{path}:5" in p.stderr, p.stderr


# --------------------------------------------------------------------------- logs, call sequence
def test_fmu_warnings_reach_run_json_and_one_stderr_line(tfmus, tmp_path):
    """The logger warns at every step with u < 0: run.json keeps the messages, stderr says it
    once per component and kind."""
    text = f"""
name = "warn"
step = 0.1
stop_time = 0.5
record = ["l.y"]
[components.l]
fmu = "{tfmus[("logger", 2)]}"
parameters = {{ u = -1.0 }}
"""
    path = tmp_path / "w.toml"
    path.write_text(text)
    out = tmp_path / "out"
    p = subprocess.run([sys.executable, "-m", "cosim.cli", "run", str(path), "--no-progress",
                        "--no-plots", "--out", str(out)], capture_output=True, text=True,
                       timeout=60)  # fmt: skip
    assert p.returncode == 0, p.stderr
    lines = [ln for ln in p.stderr.splitlines() if "logged" in ln]
    assert len(lines) == 1 and "component 'l' logged" in lines[0] and "u is negative" in lines[0]
    meta = json.loads((out / "run.json").read_text())
    log = meta["stats"]["fmu_log"]["l"]
    assert log and all(status == "warning" and "u is negative" in text for status, _, text in log)
    quiet = subprocess.run([sys.executable, "-m", "cosim.cli", "run", str(path), "--no-progress",
                            "--no-plots", "--fmu-log", "error", "--out", str(tmp_path / "q")],
                           capture_output=True, text=True, timeout=60)  # fmt: skip
    assert quiet.returncode == 0 and "logged" not in quiet.stderr, quiet.stderr
    assert "fmu_log" not in json.loads((tmp_path / "q" / "run.json").read_text())["stats"]


def test_after_an_error_only_free_instance_is_called(tfmus):
    """FMI 2.0 section 2.1.5: after fmi2Error the instance may only be freed (the test FMU
    logs any call made in the wrong state, so a Terminate would show up in its log)."""
    f = FmuInstance(tfmus[("logger", 2)], "l", {"fail_at": 0.2})
    f.bind(["u"], ["y"])
    with pytest.raises(FmuStepError, match="fail_at"):
        for k in range(10):
            f.do_step(k * 0.1, 0.1, [1.0])
    assert f.state == "error"
    n = len(f.log)
    f.close()
    assert not [text for _, _, text in f.log[n:]], f.log[n:]  # e.g. "must not be called"
    g = FmuInstance(tfmus[("logger", 2)], "l2", {"fail_at": 0.2})  # the check can fail:
    with pytest.raises(FmuStepError):
        g.do_step(0.0, 0.3, [])
    assert g.fmu._functions["fmi2Terminate"](g.fmu.component) == 3  # refused, and logged
    assert any("must not be called in state Error" in text for _, _, text in g.log)
    g.close()


def test_once_per_process_is_refused_locally_naming_distributed(tfmus):
    a = FmuInstance(tfmus[("logger", 2, "once")], "a")
    try:
        with pytest.raises(FmuLoadError, match=r"only once per process.*--distributed"):
            FmuInstance(tfmus[("logger", 2, "once")], "b")
    finally:
        a.close()
    FmuInstance(tfmus[("logger", 2, "once")], "c").close()  # free again once a is closed


def test_native_backend_runs_every_kind_with_the_local_results(tfmus, tmp_path):
    """A mixed scenario (FMI 2.0 CS feedthroughs with Real signals stepped in C, an FMI 3.0
    ME ball and an FMI 2.0 ME Dahlquist called back into their adapters) gives the local
    results bit for bit."""
    text = f"""
name = "mixed"
step = 0.01
stop_time = 1.0
connections = ["ball.h -> g.float64_continuous_in", "d.x -> f.float64_continuous_in",
               "g.float64_continuous_out -> f.float64_discrete_in"]
record = ["ball.v", "d.x", "f.float64_discrete_out"]
[components.ball]
fmu = "{tfmus[("bouncing_ball", 3)]}"
interface = "me"
[components.d]
fmu = "{tfmus[("dahlquist", 2)]}"
interface = "me"
solver = {{ name = "rk4", substeps = 3 }}
[components.g]
fmu = "{tfmus[("feedthrough", 2)]}"
[components.f]
fmu = "{tfmus[("feedthrough", 2)]}"
"""
    local = _run(text, tmp_path)
    native = _run(text, tmp_path, backend="native")
    assert local.ok and native.ok, (local.error, native.error)
    assert native.data.tobytes() == local.data.tobytes()
    assert native.column("g.float64_continuous_out").min() < 0.1  # the ball fell
    assert np.array_equal(
        native.column("f.float64_discrete_out")[2:], native.column("g.float64_continuous_out")[1:-1]
    )  # one step later


def test_a_sweep_takes_model_exchange_fmus(tfmus, tmp_path):
    """cosim sweep steps its cases natively (the C loop calling back into the ME adapter): an
    ME ball (CVODE) varied in e, every case done and ok, each with its value of e."""
    from cosim.sweep.driver import run_sweep
    from cosim.sweep.spec import spec_from_flags
    from cosim.sweep.store import read_cases

    path = tmp_path / "ball.toml"
    path.write_text(f"""
name = "ball"
step = 0.01
stop_time = 1.5
record = ["b.h"]
[components.b]
fmu = "{tfmus[("bouncing_ball", 2)]}"
interface = "me"
""")  # fmt: skip
    spec = spec_from_flags(str(path), ["b.e=0.5,0.8"], stop_time=1.5)
    res = run_sweep(spec, out=tmp_path / "sweep", workers=1, progress=False, plots=False)
    assert res.status == "ok" and res.ok == 2, res
    cases = read_cases(res.folder)
    assert set(cases.column("status").to_pylist()) == {"ok"}
    assert sorted(cases.column("b.e").to_pylist()) == [0.5, 0.8]


def test_needs_execution_tool_is_said_in_the_log(tfmus, tmp_path):
    """An FMU declaring needsExecutionTool runs, and its warnings (run.json) say that it needs
    its exporting tool on this machine."""
    import zipfile

    src = tfmus[("dahlquist", 2)]
    dst = tmp_path / "tool.fmu"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item)
            if item.filename == "modelDescription.xml":
                data = data.replace(b'needsExecutionTool="false"', b'needsExecutionTool="true"')
            zout.writestr(item, data)
    with FmuInstance(dst, "d") as f:
        assert any("needsExecutionTool" in text for _, _, text in f.warnings())
    with FmuInstance(src, "d") as f:
        assert not f.warnings()


def test_output_interval_writes_every_nth_row_and_the_last(tfmus, tmp_path):
    """--output-interval 0.1 on 0.01 s steps to 1.05 s: the file holds t = 0, 0.1, ..., 1.0
    and the stop time 1.05; the summary's record keeps every step."""
    out = tmp_path / "d"
    p = subprocess.run(
        [sys.executable, "-m", "cosim.cli", "run", str(tfmus[("dahlquist", 2)]), "--interface",
         "me", "--stop-time", "1.05", "--step", "0.01", "--output-interval", "0.1",
         "--no-progress", "--no-plots", "--out", str(out)],
        capture_output=True, text=True, timeout=120)  # fmt: skip
    assert p.returncode == 0, p.stderr
    rows = np.loadtxt(out / "results.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(rows[:, 0], [*np.arange(11) * 0.1, 1.05], atol=1e-12)
    np.testing.assert_allclose(rows[:, 1], np.exp(-rows[:, 0]), rtol=1e-4)  # CVODE, rtol 1e-6
    bad = subprocess.run(
        [sys.executable, "-m", "cosim.cli", "run", str(tfmus[("dahlquist", 2)]), "--step",
         "0.01", "--output-interval", "0.015", "--no-progress", "--out", str(tmp_path / "x")],
        capture_output=True, text=True, timeout=120)  # fmt: skip
    assert bad.returncode == 2 and "--output-interval must be a whole number" in bad.stderr


def test_an_ssp_with_model_exchange_fmus_runs_as_its_toml(tfmus, tmp_path):
    """A system of a model-exchange-only Dahlquist and an FMI 2.0 CS feedthrough, exported as
    SSP (which has no word for the interface: an ME-only FMU is integrated with the default
    CVODE) and run from the archive: the rows of the TOML run, bit for bit."""
    from cosim.fmi import resolve_fmus
    from cosim.spec import load_scenario
    from cosim.ssp import export_ssp

    path = tmp_path / "me.toml"
    path.write_text(f"""
name = "me_ssp"
step = 0.05
stop_time = 1.0
connections = ["d.x -> f.float64_continuous_in"]
record = ["f.float64_continuous_out"]
[components.d]
fmu = "{tfmus[("dahlquist", 2, "me")]}"
[components.f]
fmu = "{tfmus[("feedthrough", 2)]}"
""")  # fmt: skip
    sc = parse_scenario(path.read_text(), path)
    archive = export_ssp(sc, resolve_fmus(sc), tmp_path / "me.ssp")
    from_toml = _run(path.read_text(), tmp_path)
    with RunSession(load_scenario(archive)) as s:
        from_ssp = s.run(publish_every=0)
    assert from_toml.ok and from_ssp.ok, (from_toml.error, from_ssp.error)
    a, b = from_toml.column("f.float64_continuous_out"), from_ssp.column("f.float64_continuous_out")
    assert a.tobytes() == b.tobytes()
    np.testing.assert_allclose(a[1:], np.exp(-from_toml.rows[:-1, 0]), rtol=1e-4)  # one step late


def test_distributed_nodes_run_every_kind_from_a_start_time(tfmus, tmp_path, monkeypatch):
    """One node process per component (an ME Dahlquist, an FMI 3.0 CS feedthrough), a start
    time of 1 s and a record added after the file was read: the local rows bit for bit,
    row 0 initialised through the bus (f's output at t0 is d's initial x)."""
    from dataclasses import replace

    from cosim.bus import free_port

    monkeypatch.setenv("COSIM_ZENOH_LISTEN", f"tcp/127.0.0.1:{free_port()}")
    monkeypatch.setenv("COSIM_ZENOH_CONNECT", "")
    path = tmp_path / "dist.toml"
    path.write_text(f"""
name = "dist"
step = 0.05
start_time = 1.0
stop_time = 1.5
connections = ["d.x -> f.float64_continuous_in"]
[components.d]
fmu = "{tfmus[("dahlquist", 2, "me")]}"
[components.f]
fmu = "{tfmus[("feedthrough", 3)]}"
""")  # fmt: skip
    sc = parse_scenario(path.read_text(), path)
    sc = replace(sc, record=(("f", "float64_continuous_out"),))
    with RunSession(sc) as s:
        local = s.run(publish_every=0)
        dist = s.run(publish_every=0, distributed=True, log_dir=tmp_path / "nodes")
    assert local.ok and dist.ok, (local.error, dist.error)
    assert dist.data.tobytes() == local.data.tobytes()
    assert local.rows[0, 0] == 1.0 and local.column("f.float64_continuous_out")[0] == 1.0


def test_once_per_process_fmus_cannot_share_a_node_group(tfmus, tmp_path):
    """Distributed, each instance of a once-per-process FMU needs a process of its own: a
    node group holding two is refused in one line, before any node starts."""
    path = tmp_path / "once.toml"
    path.write_text(f"""
name = "once"
step = 0.1
stop_time = 0.2
[components.a]
fmu = "{tfmus[("logger", 2, "once")]}"
[components.b]
fmu = "{tfmus[("logger", 2, "once")]}"
""")  # fmt: skip
    sc = parse_scenario(path.read_text(), path)
    with RunSession(sc) as s, pytest.raises(ValueError, match=r"a and b use .*only once per "
                                            r"process.*different node groups"):  # fmt: skip
        s.run(distributed=True, groups=[["a", "b"]], publish_every=0)
