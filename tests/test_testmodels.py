"""The project's own test FMUs (fmus/testmodels/) are correct FMUs, checked with FMPy only:
each model built for FMI 2.0 and 3.0 passes ``fmpy.validation.validate_fmu`` with no
problem; the bouncing ball's first bounce is at sqrt(2 h0 / g) (model exchange, CVODE) and
explicit Euler (model exchange) and the co-simulation step give similar trajectories; the stair
terminates at t = max_counter - 1 in model exchange and co-simulation; the feedthrough passes
every type; Dahlquist's equation matches exp(-t); the stiff Van der Pol oscillator needs an
implicit solver; the logger logs its warning and fails at fail_at; the builder's options
(ME-only / CS-only, canBeInstantiatedOnlyOncePerProcess, the array output) and its cache.

The FMUs of every model are built once per test run for every module that uses them
(conftest.shared_test_fmu); the builder's options and its cache are tested on a folder of this
module's own. Simulations that are expected to fail run on FMUs extracted into pytest temporary
folders (FMPy leaves its own extraction behind when a simulation raises).

FMPy's FMI 2 logger proxy keeps one process-wide pointer to the last custom logger callback
passed to it (fmpy.logging.addLoggerProxy), which every FMI 2 FMU logging later calls: the
instances made with a custom logger are kept alive here (``_ALIVE``), and at the end of the
module the proxy is pointed back to FMPy's own printing logger."""

from __future__ import annotations

import math
import os
import zipfile
from concurrent.futures import ThreadPoolExecutor
from ctypes import byref

import numpy as np
import pytest
from conftest import shared_test_fmu
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.simulation import instantiate_fmu
from fmpy.validation import validate_fmu

from cosim.fmus.testmodels.build import MODELS, SPECS, build_test_fmu

VERSIONS = (2, 3)
TYPES = ("ModelExchange", "CoSimulation")


@pytest.fixture(scope="module")
def fmu_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("testmodels")


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    """(model, version) -> the FMU (ME and CS) of every model (compiled in parallel, once per
    run: conftest.shared_test_fmu)."""
    keys = [(m, v) for m in MODELS for v in VERSIONS]
    with ThreadPoolExecutor(max_workers=min(8, os.cpu_count() or 1)) as pool:
        paths = pool.map(lambda key: shared_test_fmu(tmp_path_factory, *key), keys)
        return dict(zip(keys, paths, strict=True))


#: FMU instances (and so their ctypes logger callbacks) that must outlive their test
_ALIVE: list = []


def _fmpy_logger_proxy_to_its_own_logger() -> None:
    from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, printLogMessage
    from fmpy.logging import addLoggerProxy

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(printLogMessage)
    addLoggerProxy(byref(callbacks))
    _ALIVE.append(callbacks)


@pytest.fixture(scope="module", autouse=True)
def _restore_fmpy_logger_proxy():
    """Before (another module may have left the proxy on a logger since collected) and
    after this module."""
    _fmpy_logger_proxy_to_its_own_logger()
    yield
    _fmpy_logger_proxy_to_its_own_logger()


def _extracted(fmu, tmp_path):
    folder = tmp_path / f"{fmu.stem}-{len(list(tmp_path.iterdir()))}"
    extract(str(fmu), str(folder))
    return str(folder)


def _instance(fmu, tmp_path, fmi_type, logger=None):
    """(folder, model description, instance) of ``fmu`` extracted into ``tmp_path``."""
    folder = _extracted(fmu, tmp_path)
    md = read_model_description(folder)
    instance = instantiate_fmu(folder, md, fmi_type=fmi_type, logger=logger)
    _ALIVE.append(instance)
    return folder, md, instance


def _simulate(fmu, tmp_path, fmi_type, logger=None, **kw):
    """simulate_fmu on an instance this module keeps (see the module's docstring)."""
    folder, md, instance = _instance(fmu, tmp_path, fmi_type, logger)
    try:
        return simulate_fmu(folder, fmi_type=fmi_type, fmu_instance=instance, **kw)
    finally:
        instance.freeInstance()


def test_every_model_is_in_the_table():
    assert set(MODELS) == {"bouncing_ball", "stair", "stiff", "feedthrough", "dahlquist", "logger"}
    assert set(SPECS) == set(MODELS)


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("model", MODELS)
def test_valid_fmu(fmus, model, version):
    fmu = fmus[model, version]
    assert validate_fmu(str(fmu)) == []
    md = read_model_description(str(fmu))
    assert md.fmiVersion.startswith(f"{version}.0")
    assert md.modelExchange is not None and md.coSimulation is not None
    platform = "linux64" if version == 2 else "x86_64-linux"
    with zipfile.ZipFile(fmu) as zf:
        assert f"binaries/{platform}/{model}.so" in zf.namelist()
    if version == 3:
        time = md.modelVariables[0]
        assert (time.name, time.valueReference, time.causality) == ("time", 0, "independent")


# ---- bouncing ball -------------------------------------------------------------------------


@pytest.mark.parametrize("version", VERSIONS)
def test_bouncing_ball_first_bounce_cvode(fmus, version):
    r = simulate_fmu(str(fmus["bouncing_ball", version]), fmi_type="ModelExchange", stop_time=3,
                     output_interval=0.01)  # fmt: skip
    first = r["time"][np.argmax(r["bounces"] > 0)]  # the event is recorded at its time
    assert first == pytest.approx(math.sqrt(2 * 1.0 / 9.81), abs=1e-4)
    assert r["bounces"][-1] >= 8
    assert r["h"][-1] == 0.0 and r["v"][-1] == 0.0  # stopped: v_min
    assert np.all(r["h"] > -1e-6)


@pytest.mark.parametrize("version", VERSIONS)
def test_bouncing_ball_euler_and_cs_follow_cvode(fmus, version):
    fmu = str(fmus["bouncing_ball", version])
    ref = simulate_fmu(fmu, fmi_type="ModelExchange", stop_time=3, output_interval=0.01)
    euler = simulate_fmu(fmu, fmi_type="ModelExchange", solver="Euler", step_size=1e-3,
                         output_interval=1e-3, stop_time=3)  # fmt: skip
    cs = simulate_fmu(fmu, fmi_type="CoSimulation", stop_time=3, output_interval=0.01)
    t = ref["time"]
    early = t < 1.5
    for r in (euler, cs):
        h = np.interp(t, r["time"], r["h"])
        assert np.max(np.abs(h - ref["h"])[early]) < 0.05
        assert abs(int(r["bounces"][-1]) - int(ref["bounces"][-1])) <= 2
        assert r["h"][-1] == 0.0 and r["v"][-1] == 0.0


@pytest.mark.parametrize("fmi_type", TYPES)
@pytest.mark.parametrize("version", VERSIONS)
def test_bouncing_ball_start_height_and_tunable_e(fmus, version, fmi_type):
    r = simulate_fmu(str(fmus["bouncing_ball", version]), fmi_type=fmi_type, stop_time=1.2,
                     output_interval=0.01, start_values={"h": 2.0, "e": 0.5})  # fmt: skip
    first = r["time"][np.argmax(r["bounces"] > 0)]
    assert first == pytest.approx(math.sqrt(2 * 2.0 / 9.81), abs=0.015)
    assert r["h"][0] == 2.0
    # after the first bounce the ball rises to e^2 h0 = 0.5 m
    assert np.max(r["h"][r["time"] > first + 0.02]) == pytest.approx(0.5, abs=0.02)


# ---- stair ---------------------------------------------------------------------------------


@pytest.mark.parametrize("fmi_type", TYPES)
@pytest.mark.parametrize("version", VERSIONS)
def test_stair_terminates_at_max_counter(fmus, version, fmi_type):
    fmu = str(fmus["stair", version])
    r = simulate_fmu(fmu, fmi_type=fmi_type, stop_time=20, output_interval=0.1)
    assert r["time"][-1] == pytest.approx(9.0, abs=1e-9)  # max_counter - 1: terminated
    t = r["time"]
    mid = (t > 3.05) & (t < 3.95)
    assert np.all(r["counter"][mid] == 4) and np.all(r["y"][mid] == 4.0)
    # ME records the event instant before the event (9), CS the step's end after it (10)
    assert r["counter"][-1] == (9 if fmi_type == "ModelExchange" else 10)
    r = simulate_fmu(fmu, fmi_type=fmi_type, stop_time=20, output_interval=0.5,
                     start_values={"max_counter": 4})  # fmt: skip
    assert r["time"][-1] == pytest.approx(3.0, abs=1e-9)


def test_stair_fmi2_cs_discard_and_terminated_status(fmus, tmp_path):
    from fmpy.fmi2 import fmi2Discard, fmi2LastSuccessfulTime, fmi2Terminated

    _, _, slave = _instance(fmus["stair", 2], tmp_path, "CoSimulation")
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    slave.doStep(0.0, 8.5)
    with pytest.raises(FMICallException) as raised:
        slave.doStep(8.5, 1.0)
    assert raised.value.status == fmi2Discard
    assert slave.getBooleanStatus(fmi2Terminated)
    assert slave.getRealStatus(fmi2LastSuccessfulTime) == 9.0
    assert slave.getInteger([1]) == [10]
    slave.terminate()
    slave.freeInstance()


def test_stair_fmi3_cs_terminate_simulation(fmus, tmp_path):
    _, _, slave = _instance(fmus["stair", 3], tmp_path, "CoSimulation")
    slave.enterInitializationMode(startTime=0.0)
    slave.exitInitializationMode()
    _, terminate, _, last = slave.doStep(0.0, 8.5)
    assert not terminate and last == 8.5
    _, terminate, early, last = slave.doStep(8.5, 1.0)
    assert terminate and not early and last == 9.0
    assert slave.getInt32([1]) == [10]
    slave.terminate()
    slave.freeInstance()


# ---- stiff, dahlquist ----------------------------------------------------------------------


def _slow_manifold_x0(t: float, mu: float) -> float:
    """x0 on the Van der Pol slow manifold from x0(0) = 2: ln x - x^2/2 = ln 2 - 2 + t/mu."""
    target = math.log(2.0) - 2.0 + t / mu
    x = 2.0
    for _ in range(50):
        x -= (math.log(x) - x * x / 2 - target) / (1 / x - x)
    return x


@pytest.mark.parametrize("version", VERSIONS)
def test_stiff_needs_an_implicit_solver(fmus, version, tmp_path):
    fmu = fmus["stiff", version]
    r = simulate_fmu(str(fmu), fmi_type="ModelExchange", stop_time=10, output_interval=0.1)
    assert r["x0"][-1] == pytest.approx(_slow_manifold_x0(10.0, 1000.0), abs=1e-4)
    # explicit Euler at 1e-3 s diverges: the model reports the non-finite states as an error
    logger, seen = _messages(version)
    with pytest.raises(FMICallException):
        _simulate(fmu, tmp_path, "ModelExchange", logger, solver="Euler", step_size=1e-3,
                  output_interval=1e-3, stop_time=1)  # fmt: skip
    assert any("not finite" in m for s, m in seen if s == 3)
    with pytest.raises(FMICallException):
        _simulate(fmu, tmp_path, "CoSimulation", logger, stop_time=1)
    assert any("explicit Euler" in m and "diverged" in m for s, m in seen if s == 3)
    folder = _extracted(fmu, tmp_path)
    # mu = 1: not stiff, the CS forward Euler follows CVODE
    me = simulate_fmu(folder, fmi_type="ModelExchange", stop_time=5, output_interval=0.1,
                      start_values={"mu": 1.0})  # fmt: skip
    cs = simulate_fmu(folder, fmi_type="CoSimulation", stop_time=5, output_interval=0.1,
                      start_values={"mu": 1.0})  # fmt: skip
    assert np.max(np.abs(me["x0"] - cs["x0"])) < 0.02


@pytest.mark.parametrize("version", VERSIONS)
def test_dahlquist_matches_exp(fmus, version):
    fmu = str(fmus["dahlquist", version])
    r = simulate_fmu(fmu, fmi_type="ModelExchange", stop_time=5, output_interval=0.05,
                     relative_tolerance=1e-8)  # fmt: skip
    assert np.max(np.abs(r["x"] - np.exp(-r["time"]))) < 1e-5
    cs = simulate_fmu(fmu, fmi_type="CoSimulation", stop_time=5, output_interval=0.05,
                      start_values={"k": 2.0})  # fmt: skip
    # forward Euler with h = 1e-3: (1 - k h)^(t/h), close to exp(-k t)
    assert np.max(np.abs(cs["x"] - np.exp(-2.0 * cs["time"]))) < 1e-3


# ---- feedthrough ---------------------------------------------------------------------------

VALUES = {
    "float64_continuous_in": -2.5, "float64_discrete_in": 1e300, "float32_continuous_in": 1.25,
    "int8_in": -128, "uint8_in": 255, "int16_in": -32768, "uint16_in": 65535,
    "int32_in": -(2**31), "uint32_in": 2**32 - 1, "int64_in": -(2**63), "uint64_in": 2**64 - 1,
    "boolean_in": True, "enum_in": 3,
    "p_real": 3.25, "p_integer": -4, "p_boolean": False,
}  # fmt: skip


@pytest.mark.parametrize("fmi_type", TYPES)
@pytest.mark.parametrize("version", VERSIONS)
def test_feedthrough_passes_every_type(fmus, version, fmi_type):
    fmu = str(fmus["feedthrough", version])
    md = read_model_description(fmu)
    names = {v.name for v in md.modelVariables}
    start = {k: v for k, v in VALUES.items() if k in names}
    if version == 2:
        assert {v.type for v in md.modelVariables} == {
            "Real", "Integer", "Boolean", "String", "Enumeration",
        }  # fmt: skip
    else:
        assert len(start) == len(VALUES)
    u = np.array([(0.0, 1.0), (0.5, 1.0), (0.5, 7.0), (1.0, 7.0)],
                 dtype=[("time", float), ("float64_continuous_in", float)])  # fmt: skip
    r = simulate_fmu(fmu, fmi_type=fmi_type, start_values=start, input=u, stop_time=1,
                     output_interval=0.25)  # fmt: skip
    for name, value in start.items():
        out = name.replace("_in", "_out") if name.endswith("_in") else name + "_out"
        if name == "float64_continuous_in":
            assert r[out][1] == 1.0 and r[out][-1] == 7.0
        else:
            assert np.all(r[out] == value), out
    enum = next(v for v in md.modelVariables if v.name == "enum_out")
    assert [i.name for i in enum.declaredType.items] == ["Option 1", "Option 2", "Option 3"]


@pytest.mark.parametrize("version", VERSIONS)
def test_feedthrough_strings_and_dependencies(fmus, version, tmp_path):
    fmu = fmus["feedthrough", version]
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    outputs = {u.variable.name: u.dependencies for u in md.outputs}
    assert [d.name for d in outputs["string_out"]] == ["string_in"]
    assert [d.name for d in outputs["float64_continuous_out"]] == ["float64_continuous_in"]
    assert outputs["p_real_out"] == []
    logger, seen = _messages(version)
    _, _, slave = _instance(fmu, tmp_path, "CoSimulation", logger)
    if version == 2:
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
    else:
        slave.enterInitializationMode(startTime=0.0)
    slave.setString([vr["string_in"], vr["p_string"]], ["grüße, 100%", "world"])
    slave.exitInitializationMode()
    got = slave.getString([vr["string_out"], vr["p_string_out"], vr["p_string"]])
    got = [g.decode() if isinstance(g, bytes) else g for g in got]
    assert got == ["grüße, 100%", "world", "world"]
    slave.setString([vr["string_in"]], ["next"])  # an input: settable in step mode
    with pytest.raises(FMICallException):  # a fixed parameter: not after initialization
        slave.setString([vr["p_string"]], ["late"])
    assert any("p_string cannot be set" in m for s, m in seen if s == 3)
    slave.terminate()
    slave.freeInstance()


def test_feedthrough_array_output(fmu_dir):
    fmu = build_test_fmu("feedthrough", 3, fmu_dir, array_out=True)
    assert validate_fmu(str(fmu)) == []
    md = read_model_description(str(fmu))
    y = next(v for v in md.modelVariables if v.name == "y_array")
    assert [d.start for d in y.dimensions] == ["3"] or y.shape == (3,)
    r = simulate_fmu(str(fmu), fmi_type="CoSimulation", stop_time=0.2, output_interval=0.1,
                     start_values={"float64_continuous_in": 2.0})  # fmt: skip
    assert np.array_equal(r["y_array"][-1], [2.0, 4.0, 6.0])
    with pytest.raises(ValueError):
        build_test_fmu("feedthrough", 2, fmu_dir, array_out=True)


# ---- logger --------------------------------------------------------------------------------


def _messages(version):
    """A logger for simulate_fmu and the list of (status, message) it collects."""
    seen = []

    def fmi2(env, name, status, category, message):
        seen.append((status, message.decode()))

    def fmi3(env, status, category, message):
        seen.append((status, message.decode()))

    return (fmi2 if version == 2 else fmi3), seen


@pytest.mark.parametrize("fmi_type", TYPES)
@pytest.mark.parametrize("version", VERSIONS)
def test_logger_warns_when_u_is_negative(fmus, version, fmi_type, tmp_path):
    logger, seen = _messages(version)
    u = np.array([(0.0, 1.0), (0.5, 1.0), (0.5, -1.0), (1.0, -1.0)],
                 dtype=[("time", float), ("u", float)])  # fmt: skip
    r = _simulate(fmus["logger", version], tmp_path, fmi_type, logger, input=u, stop_time=1,
                  output_interval=0.1)  # fmt: skip
    assert r["y"][-1] == -1.0 and r["y"][2] == 1.0
    warnings = [m for s, m in seen if s == 1]
    assert warnings and set(warnings) == {"u is negative"}
    assert len(warnings) <= 2 * 6  # about one per step/sample with u < 0


@pytest.mark.parametrize("fmi_type", TYPES)
@pytest.mark.parametrize("version", VERSIONS)
def test_logger_fails_at_fail_at(fmus, version, fmi_type, tmp_path):
    logger, seen = _messages(version)
    with pytest.raises(FMICallException) as raised:
        _simulate(fmus["logger", version], tmp_path, fmi_type, logger, stop_time=1,
                  output_interval=0.1, start_values={"fail_at": 0.45})  # fmt: skip
    assert raised.value.status == 3
    errors = [m for s, m in seen if s == 3]
    assert any("reached fail_at = 0.45" in m and m.startswith("t = 0.5") for m in errors), errors


def test_logger_once_per_process(fmu_dir, fmus, tmp_path):
    for version in VERSIONS:
        md = read_model_description(str(fmus["logger", version]))
        assert not md.coSimulation.canBeInstantiatedOnlyOncePerProcess
        fmu = build_test_fmu("logger", version, fmu_dir, once_per_process=True)
        assert validate_fmu(str(fmu)) == []
        md = read_model_description(str(fmu))
        assert md.coSimulation.canBeInstantiatedOnlyOncePerProcess
        assert md.modelExchange.canBeInstantiatedOnlyOncePerProcess
        logger, seen = _messages(version)
        folder, md, first = _instance(fmu, tmp_path, "CoSimulation", logger)
        with pytest.raises(Exception):  # noqa: B017 - fmpy raises a plain Exception
            _ALIVE.append(instantiate_fmu(folder, md, fmi_type="CoSimulation", logger=logger))
        assert any("an instance exists already" in m for s, m in seen if s == 3)
        first.freeInstance()
        again = instantiate_fmu(folder, md, fmi_type="CoSimulation", logger=logger)
        _ALIVE.append(again)
        again.freeInstance()


# ---- the layer: state machine, FMU state, interfaces, cache ------------------------------


@pytest.mark.parametrize("version", VERSIONS)
def test_wrong_state_is_an_error_and_fmu_state_round_trips(fmus, version, tmp_path):
    fmu = fmus["bouncing_ball", version]
    logger, seen = _messages(version)
    _, _, slave = _instance(fmu, tmp_path, "CoSimulation", logger)
    with pytest.raises(FMICallException):
        slave.doStep(0.0, 0.1)  # before initialization
    assert any("must not be called in state Instantiated" in m for _, m in seen)
    if version == 2:
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
    else:
        slave.enterInitializationMode(startTime=0.0)
    slave.exitInitializationMode()
    with pytest.raises(FMICallException):  # g is a fixed parameter
        slave.setReal([5], [-1.0]) if version == 2 else slave.setFloat64([5], [-1.0])
    get = slave.getReal if version == 2 else slave.getFloat64
    t = 0.0
    for _ in range(3):
        slave.doStep(t, 0.1)
        t += 0.1
    state = slave.getFMUstate() if version == 2 else slave.getFMUState()
    saved = get([1, 3])
    for _ in range(5):
        slave.doStep(t, 0.1)
        t += 0.1
    after = get([1, 3])
    if version == 2:
        slave.setFMUstate(state)
        blob = slave.serializeFMUstate(state)
        copy = slave.deSerializeFMUstate(blob)
        slave.setFMUstate(copy)
        slave.freeFMUstate(copy)
        slave.freeFMUstate(state)
    else:
        slave.setFMUState(state)
        blob = slave.serializeFMUState(state)
        copy = slave.deserializeFMUState(blob)
        slave.setFMUState(copy)
        slave.freeFMUState(copy)
        slave.freeFMUState(state)
    assert get([1, 3]) == saved
    t = 0.30000000000000004
    for _ in range(5):
        slave.doStep(t, 0.1)
        t += 0.1
    assert get([1, 3]) == after
    slave.terminate()
    slave.freeInstance()


@pytest.mark.parametrize("version", VERSIONS)
def test_me_only_and_cs_only_fmus(fmu_dir, version):
    me = build_test_fmu("bouncing_ball", version, fmu_dir, interfaces=("me",))
    cs = build_test_fmu("bouncing_ball", version, fmu_dir, interfaces=("cs",))
    for fmu in (me, cs):
        assert validate_fmu(str(fmu)) == []
    md_me, md_cs = read_model_description(str(me)), read_model_description(str(cs))
    assert md_me.modelExchange is not None and md_me.coSimulation is None
    assert md_cs.coSimulation is not None and md_cs.modelExchange is None
    assert simulate_fmu(str(me), stop_time=0.5)["time"][-1] == pytest.approx(0.5)
    assert simulate_fmu(str(cs), stop_time=0.5)["time"][-1] == pytest.approx(0.5)


def test_build_cache(fmu_dir):
    fmu = build_test_fmu("dahlquist", 2, fmu_dir)
    mtime = fmu.stat().st_mtime_ns
    assert build_test_fmu("dahlquist", 2, fmu_dir) == fmu
    assert fmu.stat().st_mtime_ns == mtime  # reused
    stamp = fmu.with_name(fmu.name + ".sha256")
    stamp.write_text("stale\n")
    assert build_test_fmu("dahlquist", 2, fmu_dir) == fmu
    assert stamp.read_text().strip() != "stale"
    assert sorted(p.name for p in fmu_dir.iterdir() if p.name.startswith(".build-")) == []
    with pytest.raises(ValueError):
        build_test_fmu("no_such_model", 2, fmu_dir)
