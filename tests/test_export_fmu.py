"""`cosim export-fmu`: the whole co-simulation as one FMI 2.0 co-simulation FMU.

The exported quad and crane run in FMPy's own master (``fmpy.simulate_fmu``: no code of this
project on the path of a call) and in fmusim (the Modelica Reference-FMUs' simulator, looked
for as ``$FMUSIM`` or on PATH; skipped with the reason when absent) and give the rows of
``cosim run --backend native`` bit for bit (fmusim prints 16 significant digits: compared at
that precision); the exported FMU as a component of another scenario equals the flat run.
Behaviour: steps of any whole number of the scenario's step, others refused in one line; the
FMI 2.0 state machine of tests/test_fmi_conformance.py; two instances in one process;
FMU states; parameters set from outside as `cosim run --set`; the children's messages with
their names; no thread and no file left behind.
"""

from __future__ import annotations

import csv
import ctypes
import os
import re
import shutil
import subprocess
import threading
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from fmi_raw import ERROR, OK, RawFmu
from fmpy import read_model_description, simulate_fmu
from test_fmi_conformance import ALLOWED, STATES

from cosim.api import simulate
from cosim.export_fmu import ExportError, _check_child, export_fmu
from cosim.fmi.cache import extracted
from cosim.run import RunSession
from cosim.spec import load_scenario

H = 1e-3  # the shipped scenarios' communication step, s


def _export(sc, out: Path, outputs=None) -> Path:
    with RunSession(sc) as session:
        return export_fmu(session.sc, session.fmu_paths, session.descriptions, out,
                          outputs=outputs)  # fmt: skip


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """quad_cube and crane_smooth exported once, with their native runs (every step)."""
    out = tmp_path_factory.mktemp("export_fmu")
    fmus, native = {}, {}
    for name in ("quad_cube", "crane_smooth"):
        fmus[name] = _export(load_scenario(name), out / f"{name}.fmu")
        native[name] = simulate(name, backend="native").record
    return SimpleNamespace(fmus=fmus, native=native, dir=out)


def _native_column(record, name: str) -> np.ndarray:
    return record.rows[:, 1 + list(record.columns).index(name)]


def _outputs(fmu: Path) -> list[str]:
    md = read_model_description(str(fmu))
    return [v.name for v in md.modelVariables if v.causality == "output"]


@pytest.mark.parametrize("name", ["quad_cube", "crane_smooth"])
def test_fmpy_runs_it_bitwise_equal_to_the_native_run(exported, name):
    fmu, record = exported.fmus[name], exported.native[name]
    rows = simulate_fmu(str(fmu), step_size=H, output_interval=H, validate=True)
    assert len(rows) == len(record.rows)
    assert np.array_equal(rows["time"], record.rows[:, 0])
    names = _outputs(fmu)
    assert len(names) >= 5
    for n in names:
        assert np.array_equal(rows[n], _native_column(record, n)), n


def _fmusim() -> str:
    found = os.environ.get("FMUSIM") or shutil.which("fmusim")
    if not found or not Path(found).is_file():
        pytest.skip("fmusim (Modelica Reference-FMUs) not found: set FMUSIM or put it on PATH")
    return found


@pytest.mark.parametrize("name", ["quad_cube", "crane_smooth"])
def test_fmusim_runs_it_equal_to_the_native_run(exported, name, tmp_path):
    fmu, record = exported.fmus[name], exported.native[name]
    out = tmp_path / "fmusim.csv"
    subprocess.run([_fmusim(), "--interface-type", "cs", "--output-interval", repr(H),
                    "--output-file", str(out), str(fmu)], check=True, timeout=120,
                   capture_output=True)  # fmt: skip
    with out.open() as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    assert len(body) == len(record.rows)
    for j, n in enumerate(header[1:], start=1):
        native = [f"{x:.16g}" for x in _native_column(record, n)]  # fmusim's %.16g
        assert [r[j] for r in body] == native, n


def test_a_system_inside_a_system_equals_the_flat_run(exported, tmp_path):
    fmu = exported.fmus["crane_smooth"]
    names = _outputs(fmu)
    toml = tmp_path / "outer.toml"
    record = ", ".join(f'"crane_fmu.{n}"' for n in names)
    toml.write_text(f'name = "outer"\nstep = {H!r}\nstop_time = 8.0\nrecord = [{record}]\n'
                    f'connections = []\n\n[components.crane_fmu]\nfmu = "{fmu}"\n')  # fmt: skip
    inner = simulate(str(toml), backend="native").record
    flat = exported.native["crane_smooth"]
    for n in names:
        assert np.array_equal(_native_column(inner, f"crane_fmu.{n}"), _native_column(flat, n))


def test_a_step_of_several_steps_and_a_refused_one(exported):
    fmu, record = exported.fmus["crane_smooth"], exported.native["crane_smooth"]
    rows = simulate_fmu(str(fmu), step_size=10 * H, output_interval=10 * H, stop_time=1.0)
    for n in _outputs(fmu):
        assert np.array_equal(rows[n], _native_column(record, n)[:1001:10]), n
    raw = Container(fmu)
    c = raw.initialized()
    assert raw.fmi2DoStep(c, 0.0, 1.5 * H, 1) == ERROR
    assert "not a whole number of the co-simulation's step" in raw.last(), raw.log
    raw.fmi2FreeInstance(c)


class Container(RawFmu):
    """A RawFmu (tests/fmi_raw.py) given its resource location, which the container reads."""

    kind = "container"

    def instantiate(self, name: str = "raw", guid: str | None = None, kind=1):
        return self.lib.fmi2Instantiate(
            name.encode() if name is not None else None, kind,
            (guid if guid is not None else self.md.guid).encode(),
            (self.dir / "resources").as_uri().encode(), ctypes.byref(self.callbacks), 0, 1,
        )  # fmt: skip


def _call(fmu: Container, c, fn: str, held: list) -> int:
    out = next(v.name for v in fmu.md.modelVariables if v.causality == "output")
    real_in = [v.name for v in fmu.md.modelVariables if v.causality == "input"]
    if fn == "fmi2SetupExperiment":
        return fmu.fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0)
    if fn in ("fmi2EnterInitializationMode", "fmi2ExitInitializationMode", "fmi2Terminate",
              "fmi2Reset"):  # fmt: skip
        return getattr(fmu, fn)(c)
    if fn == "fmi2SetDebugLogging":
        return fmu.fmi2SetDebugLogging(c, 1, 0, None)
    if fn == "fmi2GetReal":
        return fmu.get_real(c, [out])[0]
    if fn == "fmi2SetReal":
        return fmu.set_real(c, real_in[:1], [0.0])
    if fn == "fmi2GetFMUstate":
        state = ctypes.c_void_p()
        status = fmu.fmi2GetFMUstate(c, ctypes.byref(state))
        held.append(state)
        return status
    if fn == "fmi2SetFMUstate":
        return fmu.fmi2SetFMUstate(c, held[0])
    if fn == "fmi2DoStep":
        return fmu.fmi2DoStep(c, 0.0, H, 1)
    if fn == "fmi2GetBooleanStatus":
        return fmu.fmi2GetBooleanStatus(c, 3, ctypes.byref(ctypes.c_int()))
    if fn == "fmi2SetRealInputDerivatives":
        return fmu.fmi2SetRealInputDerivatives(c, None, 0, None, None)
    raise AssertionError(fn)


def _in_state(fmu: Container, state: str):
    c = fmu.instantiate()
    assert c, fmu.log
    if state == "error":
        assert fmu.fmi2DoStep(c, 0.0, H, 1) == ERROR
    elif state != "instantiated":
        assert fmu.fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0) == OK
        assert fmu.fmi2EnterInitializationMode(c) == OK, fmu.last()
        if state != "initializationMode":
            assert fmu.fmi2ExitInitializationMode(c) == OK, fmu.last()
        if state == "terminated":
            assert fmu.fmi2Terminate(c) == OK
    return c


def test_the_fmi2_state_machine(exported):
    """tests/test_fmi_conformance.py's table: refused with "not allowed in state S" exactly
    where FMI 2.0 (4.2.4) does not allow a call, every non-OK status logged."""
    raw = Container(exported.fmus["crane_smooth"])
    for fn in ALLOWED:
        for state in STATES:
            held: list = []
            c = _in_state(raw, state)
            if fn == "fmi2SetFMUstate":
                held.append(ctypes.c_void_p())
                assert raw.fmi2GetFMUstate(c, ctypes.byref(held[0])) == OK, raw.last()
            raw.log.clear()
            status = _call(raw, c, fn, held)
            if status != OK:
                assert raw.log and raw.log[-1][0] == status, (fn, state, raw.log)
            refusal = status == ERROR and "not allowed in state" in raw.last()
            if state in ALLOWED[fn]:
                assert not refusal, f"{fn} refused in {state}: {raw.last()}"
                if fn == "fmi2SetRealInputDerivatives":
                    assert status == ERROR and "not supported" in raw.last()
                else:
                    assert status == OK, f"{fn} in {state}: {raw.last()}"
            else:
                assert refusal and f"state {state}" in raw.last(), (fn, state, raw.log)
            for s in held:
                if s.value:
                    assert raw.fmi2FreeFMUstate(c, ctypes.byref(s)) == OK
            raw.fmi2FreeInstance(c)


def _run(raw: Container, c, n: int, t: float = 0.0) -> list[float]:
    for k in range(n):
        assert raw.fmi2DoStep(c, t + k * H, H, 1) == OK, raw.last()
    return raw.get_real(c, _outputs_of(raw))[1]


def _outputs_of(raw: Container) -> list[str]:
    return [v.name for v in raw.md.modelVariables if v.causality == "output"]


def test_two_instances_and_fmu_states(exported):
    raw = Container(exported.fmus["crane_smooth"])
    record = exported.native["crane_smooth"]
    a, b = raw.initialized("a"), raw.initialized("b")
    assert _run(raw, a, 300) == [_native_column(record, n)[300] for n in _outputs_of(raw)]
    state = ctypes.c_void_p()
    assert raw.fmi2GetFMUstate(a, ctypes.byref(state)) == OK
    later = _run(raw, a, 200, 300 * H)
    assert _run(raw, b, 500) == later  # b untouched by a's steps
    assert raw.fmi2SetFMUstate(a, state) == OK
    assert _run(raw, a, 200, 300 * H) == later  # rewound and stepped again: the same bits
    assert raw.fmi2FreeFMUstate(a, ctypes.byref(state)) == OK
    raw.fmi2FreeInstance(a)
    raw.fmi2FreeInstance(b)


def test_parameters_as_set_and_the_childrens_messages(exported):
    fmu = exported.fmus["crane_smooth"]
    md = read_model_description(str(fmu))
    length = next(v for v in md.modelVariables if v.name == "crane.length0")
    assert (length.causality, length.start, length.unit) == ("parameter", "0.5", "m")
    rows = simulate_fmu(str(fmu), step_size=H, output_interval=H, stop_time=2.0,
                        start_values={"crane.length0": 0.8})  # fmt: skip
    ref = simulate("crane_smooth", backend="native", stop_time=2.0,
                   set={"crane.length0": 0.8}).record  # fmt: skip
    for n in _outputs(fmu):
        assert np.array_equal(rows[n], _native_column(ref, n)), n
    raw = Container(fmu)
    c = raw.instantiate()
    assert raw.set_real(c, ["crane.length0"], [-1.0]) == OK  # kept for Initialization Mode
    assert raw.fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0) == OK
    assert raw.fmi2EnterInitializationMode(c) == ERROR
    assert any(m.startswith("[crane] ") for _, _, m in raw.log), raw.log  # the child's own
    raw.fmi2FreeInstance(c)


def test_no_thread_and_no_file_left_behind(exported):
    fmu = exported.fmus["quad_cube"]
    raw = Container(fmu)
    before = sorted(p for p in Path(raw.dir).rglob("*"))
    threads = len(os.listdir("/proc/self/task")) if Path("/proc/self/task").is_dir() else None
    c = raw.initialized()
    _run(raw, c, 10)
    raw.fmi2FreeInstance(c)
    assert sorted(p for p in Path(raw.dir).rglob("*")) == before
    if threads is not None:
        assert len(os.listdir("/proc/self/task")) == threads, threading.enumerate()


def test_valid_description_and_stable_guid(exported, tmp_path):
    from fmpy.validation import validate_fmu

    fmu = exported.fmus["crane_smooth"]
    assert validate_fmu(str(fmu)) == []
    again = _export(load_scenario("crane_smooth"), tmp_path / "again.fmu")
    assert read_model_description(str(again)).guid == read_model_description(str(fmu)).guid
    assert extracted(again) is not None


def test_chosen_outputs_and_refusals(exported, tmp_path):
    out = _export(load_scenario("crane_smooth"), tmp_path / "one.fmu", outputs=["crane.x_rail"])
    assert _outputs(out) == ["crane.x_rail"]
    toml = tmp_path / "crane.toml"  # [export] outputs in the scenario file
    shipped = Path(load_scenario("crane_smooth").path).read_text()
    toml.write_text(shipped + '\n[export]\noutputs = ["crane.theta", "trajectory.x"]\n')
    out = _export(load_scenario(str(toml)), tmp_path / "two.fmu")
    assert _outputs(out) == ["crane.theta", "trajectory.x"]
    with pytest.raises(ExportError, match="crane has no variable 'nope'"):
        _export(load_scenario("crane_smooth"), tmp_path / "x.fmu", outputs=["crane.nope"])
    fmi1 = SimpleNamespace(fmiVersion="1.0", coSimulation=object(), modelExchange=None)
    with pytest.raises(ExportError, match="an FMI 1.0 co-simulation FMU cannot be a child"):
        _check_child("motor", fmi1)
    fmi3 = SimpleNamespace(fmiVersion="3.0", coSimulation=None, modelExchange=object())
    assert _check_child("motor", fmi3) == "me"  # tests/test_export_fmu_me.py: ME children
    me = SimpleNamespace(fmiVersion="2.0", coSimulation=None, modelExchange=object())
    with pytest.raises(ExportError, match="component motor: the FMU has no co-simulation"):
        _check_child("motor", me, "cs")


def test_fmi3_outer_equals_fmi2_outer(exported, tmp_path):
    fmu2 = exported.fmus["crane_smooth"]
    with RunSession(load_scenario("crane_smooth")) as session:
        fmu3 = export_fmu(session.sc, session.fmu_paths, session.descriptions,
                          tmp_path / "crane3.fmu", fmi=3)  # fmt: skip
    md = read_model_description(str(fmu3))
    assert md.fmiVersion == "3.0" and md.coSimulation.canGetAndSetFMUstate
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(fmu3)) == []
    a = simulate_fmu(str(fmu2), step_size=H, output_interval=H)
    b = simulate_fmu(str(fmu3), step_size=H, output_interval=H)
    assert a.dtype.names == b.dtype.names
    for n in a.dtype.names:
        assert np.array_equal(a[n], b[n]), n
    if os.environ.get("FMUSIM") or shutil.which("fmusim"):
        outs = []
        for f in (fmu2, fmu3):
            out = tmp_path / f"{f.stem}.csv"
            subprocess.run([_fmusim(), "--interface-type", "cs", "--output-interval", repr(H),
                            "--output-file", str(out), str(f)], check=True, timeout=60,
                           capture_output=True)  # fmt: skip
            outs.append(out.read_text())
        assert outs[0] == outs[1]


LIBCOSIM = """
import json, sys
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimObserver import CosimObserver
from libcosimpy.CosimSlave import CosimLocalSlave
fmu, step, n, out = sys.argv[1], float(sys.argv[2]), int(sys.argv[3]), sys.argv[5]
vrs = json.loads(sys.argv[4])
ex = CosimExecution.from_step_size(int(round(step * 1e9)))
i = ex.add_local_slave(CosimLocalSlave(fmu_path=fmu, instance_name="system"))
observer = CosimObserver.create_last_value()
ex.add_observer(observer)
rows = []
for k in range(n):
    assert ex.step(1), "libcosim step failed"
    rows.append([v.hex() for v in observer.last_real_values(i, vrs)])
json.dump(rows, open(out, "w"))
"""


def test_libcosim_runs_it_bitwise_equal_to_the_native_run(exported, tmp_path):
    """libcosim (libcosimpy's bundled libcosimc), its fixed-step algorithm at the scenario's
    step, in a process of its own: the outputs after every step."""
    pytest.importorskip("libcosimpy", reason="libcosimpy is not installed")
    import json
    import sys

    fmu, record = exported.fmus["crane_smooth"], exported.native["crane_smooth"]
    md = read_model_description(str(fmu))
    outs = [v for v in md.modelVariables if v.causality == "output"]
    script = tmp_path / "libcosim_run.py"
    script.write_text(LIBCOSIM)
    n = len(record.rows) - 1
    subprocess.run([sys.executable, str(script), str(fmu), repr(H), str(n),
                    json.dumps([v.valueReference for v in outs]), str(tmp_path / "out.json")],
                   check=True, timeout=120, capture_output=True, cwd=tmp_path)  # fmt: skip
    rows = json.loads((tmp_path / "out.json").read_text())
    for j, v in enumerate(outs):
        got = np.array([float.fromhex(r[j]) for r in rows])
        assert np.array_equal(got, _native_column(record, v.name)[1:]), v.name


def test_threads_give_the_same_bits_and_are_joined(exported, tmp_path):
    sc = load_scenario("crane_smooth")  # Jacobi
    record = exported.native["crane_smooth"]
    with RunSession(sc) as session:
        fmu = export_fmu(session.sc, session.fmu_paths, session.descriptions,
                         tmp_path / "threads.fmu", threads=2)  # fmt: skip
    raw = Container(fmu)

    def workers() -> int:  # the container's own threads (named so), whatever else runs here
        n = 0
        for tid in os.listdir("/proc/self/task"):
            try:
                n += Path(f"/proc/self/task/{tid}/comm").read_text().strip() == "cosim-share"
            except OSError:  # a thread of someone else that ended meanwhile
                pass
        return n

    assert workers() == 0
    c = raw.initialized()
    assert workers() == 1  # one more: the calling one steps too
    names = _outputs_of(raw)
    for k in range(0, 2000, 250):  # steps of 250 communication steps
        assert raw.fmi2DoStep(c, k * H, 250 * H, 1) == OK, raw.last()
        got = raw.get_real(c, names)[1]
        assert got == [_native_column(record, n)[k + 250] for n in names], k
    raw.fmi2FreeInstance(c)
    assert workers() == 0
    with pytest.raises(ExportError, match="step the components of one Jacobi level"):
        gs = load_scenario("crane_smooth").with_overrides(coupling="gauss-seidel")
        with RunSession(gs) as session:
            export_fmu(session.sc, session.fmu_paths, session.descriptions, tmp_path / "x.fmu",
                       threads=2)  # fmt: skip


def test_the_command_from_an_ssp_archive(exported, tmp_path, capsys):
    from cosim.api import export_ssp
    from cosim.cli import main

    ssp = export_ssp("crane_smooth", tmp_path / "crane.ssp")
    out = tmp_path / "from_ssp.fmu"
    assert main(["export-fmu", str(ssp), str(out), "--output", "crane.theta"]) == 0
    assert "from_ssp.fmu (2 components, FMI 2.0 co-simulation)" in capsys.readouterr().out
    rows = simulate_fmu(str(out), step_size=H, output_interval=H)
    native = _native_column(exported.native["crane_smooth"], "crane.theta")
    assert np.array_equal(rows["crane.theta"], native)
    assert main(["export-fmu", "crane_smooth", str(tmp_path / "x.zip")]) == 2
    assert "must end in .fmu" in capsys.readouterr().err


def test_stop_time_as_the_conformance_tests_ask(exported):
    """FMI 2.0, 2.1.6: with stopTimeDefined no step ends beyond stopTime (allowing for the
    rounding of k steps of h); fmi2Reset forgets it; a step from a point the container is not
    at is refused."""
    raw = Container(exported.fmus["crane_smooth"])
    c = raw.instantiate()
    assert raw.fmi2SetupExperiment(c, 0, 0.0, 0.0, 1, 0.01) == OK
    assert raw.fmi2EnterInitializationMode(c) == OK and raw.fmi2ExitInitializationMode(c) == OK
    t = 0.0
    for _ in range(10):
        assert raw.fmi2DoStep(c, t, H, 1) == OK, raw.last()
        t += H
    assert t > 0.01  # the rounding the check allows for
    assert raw.fmi2DoStep(c, t, H, 1) == ERROR and "stopTime" in raw.last(), raw.log
    assert raw.fmi2Reset(c) == OK
    assert raw.fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0) == OK
    assert raw.fmi2EnterInitializationMode(c) == OK and raw.fmi2ExitInitializationMode(c) == OK
    assert raw.fmi2DoStep(c, 0.0, 0.5, 1) == OK, raw.last()
    assert raw.fmi2DoStep(c, 0.2, H, 1) == ERROR and "the container is at t = 0.5" in raw.last()
    raw.fmi2FreeInstance(c)


def test_instantiate_refusals_in_one_line(exported):
    raw = Container(exported.fmus["crane_smooth"])
    assert not raw.instantiate(guid="{00000000-0000-0000-0000-000000000000}")
    assert "is not this FMU's" in raw.last(), raw.log
    assert not raw.instantiate(kind=0)  # fmi2ModelExchange
    assert "only the co-simulation interface" in raw.last(), raw.log
    raw.log.clear()
    c = raw.lib.fmi2Instantiate(b"x", 1, raw.md.guid.encode(), b"file:///nonexistent/resources",
                                ctypes.byref(raw.callbacks), 0, 1)  # fmt: skip
    assert not c and "cannot read the configuration" in raw.last(), raw.log


def test_signals_other_than_real_are_refused(tmp_path):
    from dataclasses import replace

    sc = load_scenario("crane_smooth")
    with pytest.raises(ExportError, match="output 'trajectory.plan_format' is of type Integer"):
        _export(sc, tmp_path / "a.fmu", outputs=["trajectory.plan_format"])
    recorded = replace(sc, record=(*sc.record, ("trajectory", "plan_format")))
    with pytest.raises(ExportError, match="signal plan_format is of type Integer"):
        _export(recorded, tmp_path / "b.fmu")


def test_fmi3_outer_calls(exported, tmp_path):
    """The FMI 3.0 interface in FMPy's own classes: a refused call, time at value reference 0,
    states, the steps equal to the FMI 2.0 outer's rows."""
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi3 import FMU3Slave

    with RunSession(load_scenario("crane_smooth")) as session:
        fmu3 = export_fmu(session.sc, session.fmu_paths, session.descriptions,
                          tmp_path / "crane3.fmu", fmi=3)  # fmt: skip
    md = read_model_description(str(fmu3))
    record = exported.native["crane_smooth"]
    vr = {v.name: v.valueReference for v in md.modelVariables}
    names = [v.name for v in md.modelVariables if v.causality == "output"]

    def slave_of() -> FMU3Slave:  # (FMPy's freeInstance unloads the binary: one per instance)
        return FMU3Slave(
            guid=md.guid,
            unzipDirectory=str(extracted(fmu3)),
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName="c3",
        )

    messages = []
    slave = slave_of()
    slave.instantiate(logMessage=lambda env, status, category, text: messages.append(text))
    with pytest.raises(FMICallException):
        slave.doStep(0.0, H)  # before Initialization Mode
    assert b"fmi3DoStep is not allowed in state instantiated" in messages, messages
    slave.freeInstance()
    slave = slave_of()
    slave.instantiate()
    slave.enterInitializationMode(startTime=0.0)
    slave.exitInitializationMode()
    slave.doStep(0.0, 100 * H)
    state = slave.getFMUState()
    slave.doStep(100 * H, 100 * H)
    first = slave.getFloat64([vr[n] for n in names])
    assert slave.getFloat64([0]) == [pytest.approx(0.2, abs=1e-12)]  # time
    slave.setFMUState(state)
    slave.doStep(100 * H, 100 * H)
    assert slave.getFloat64([vr[n] for n in names]) == first
    assert first == [_native_column(record, n)[200] for n in names]
    slave.freeFMUState(state)
    slave.terminate()
    slave.freeInstance()


def test_clean_under_valgrind_in_fmusim(exported, tmp_path):
    """memcheck on fmusim running the exported crane stepped on 2 threads for 10 ms: no invalid
    access, no use of uninitialised values; no block lost at exit was allocated by the
    container or a child (their symbols kept after they are unloaded)."""
    valgrind = shutil.which("valgrind")
    if valgrind is None:
        pytest.skip("valgrind not found")
    with RunSession(load_scenario("crane_smooth")) as session:
        fmu = export_fmu(session.sc, session.fmu_paths, session.descriptions,
                         tmp_path / "threads.fmu", threads=2)  # fmt: skip
    r = subprocess.run([valgrind, "--error-exitcode=9", "--leak-check=full",
                        "--errors-for-leak-kinds=none", "--keep-debuginfo=yes", _fmusim(),
                        "--interface-type", "cs", "--stop-time", "0.01", "--output-interval",
                        repr(H), "--output-file", str(tmp_path / "out.csv"), str(fmu)],
                       capture_output=True, text=True, timeout=300)  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    # a frame of the container or of a child: a source line (they are built with -g, fmusim
    # and the system's libraries are not here) or a binary inside the FMU
    ours = re.compile(r"\(\w+\.c:\d+\)|/binaries/")
    lost = r.stderr.split("lost in loss record")[1:]
    assert lost and not [s for s in lost if ours.search(s)], lost


def test_fmi3_children(exported, tmp_path):
    """The crane with its two FMUs built as FMI 3.0 co-simulation FMUs (called through the
    container's fmi2-shaped trampolines): bitwise equal to the native run of the same
    scenario (which hosts them through cosim/fmi/cs3.py), on 1 and 2 threads."""
    from cosim.cachedir import fmu_build_dir
    from cosim.fmus.build import ensure_built

    built = ensure_built(fmu_build_dir(), kinds=["trajectory", "crane"], fmi_version=3)
    text = Path(load_scenario("crane_smooth").path).read_text()
    for kind in ("trajectory", "crane"):
        text = text.replace(f'kind = "{kind}"', f'fmu = "{built[kind]}"')
    toml = tmp_path / "crane3.toml"
    toml.write_text(text)
    sc = load_scenario(str(toml))
    record = simulate(sc, backend="native").record
    for threads in (1, 2):
        with RunSession(sc) as session:
            fmu = export_fmu(session.sc, session.fmu_paths, session.descriptions,
                             tmp_path / f"c{threads}.fmu", threads=threads)  # fmt: skip
        rows = simulate_fmu(str(fmu), step_size=H, output_interval=H)
        for n in _outputs(fmu):
            assert np.array_equal(rows[n], _native_column(record, n)), (threads, n)


@pytest.mark.parametrize("interface", ["cs", "me"])
def test_gauss_seidel_beside_outer_inputs_equals_the_native_run(tmp_path, interface):
    """crane_smooth coupled Gauss-Seidel (the crane reads the trajectory's outputs of the same
    step) while the crane's unconnected force inputs are the container's inputs (their
    columns follow the children's in the loop): bitwise equal to the native run, with the
    crane as co-simulation and as model exchange (rk4). (A direct source once pointed at an
    outer input's column.)"""
    from dataclasses import replace

    from cosim.spec.solver import SolverSpec

    sc = load_scenario("crane_smooth").with_overrides(stop_time=1.0, coupling="gauss-seidel")
    if interface == "me":
        sc = replace(sc, components=tuple(
            replace(c, interface="me", solver=SolverSpec(name="rk4")) if c.name == "crane"
            else c for c in sc.components))  # fmt: skip
    record = simulate(sc, backend="native").record
    fmu = _export(sc, tmp_path / "gs.fmu")
    md = read_model_description(str(fmu))
    assert any(v.causality == "input" for v in md.modelVariables)  # outer inputs exist
    rows = simulate_fmu(str(fmu), step_size=H, output_interval=H)
    for n in _outputs(fmu):
        assert np.array_equal(rows[n], _native_column(record, n)), n
