"""`cosim export-fmu` with model-exchange children: the container integrates them in C
(fmus/master/container_me.c) with the fixed-step solvers and the event handling of
cosim/fmi/me.py, so the exported FMU gives the rows of `cosim run --backend native` (which
calls me.py back) bit for bit.

- the project's test models: a bouncing ball (state events, rk4 with bisection, and explicit
  Euler with the event at the step's end) and a stair (time events every second, between the
  communication points of a 0.03 s step), FMI 2.0 and 3.0 children under FMI 2.0 and 3.0
  outer interfaces;
- the quad's cube mission with the body and the four motors as model exchange (rk4; the
  motors' ESC ticks are time events inside every step, the body's inputs come from the
  motors), on 1 and 2 threads;
- FMU states rewound and stepped again, a model that terminates the simulation, no thread and
  no file left after fmi2FreeInstance, a C host under valgrind; cvode children refused in one
  line.
"""

from __future__ import annotations

import ctypes
import os
import shutil
import subprocess
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from conftest import shared_test_fmu
from fmi_raw import ERROR, OK
from fmpy import read_model_description, simulate_fmu
from test_export_fmu import Container

from cosim.api import SimulationError, simulate
from cosim.export_fmu import ExportError, _check_child, export_fmu
from cosim.run import RunSession
from cosim.spec import load_scenario
from cosim.spec.solver import SolverSpec

H = 0.03  # s: 1 s (the stair's events) is not a communication point
DISCARD = 2


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    return {(m, v): shared_test_fmu(tmp_path_factory, m, v) for m in ("bouncing_ball", "stair")
            for v in (2, 3)}  # fmt: skip


def _scenario(models, tmp_path: Path, ball: int, stair: int, stop: float = 3.0,
              max_counter: int = 10) -> Path:  # fmt: skip
    """A ball integrated by rk4 (3 sub-steps, events located), the same ball by Euler (events
    at the step's end) and a stair by Euler."""
    toml = tmp_path / f"me_{ball}{stair}.toml"
    toml.write_text(f"""
name = "me_{ball}{stair}"
step = {H!r}
stop_time = {stop!r}
record = ["b.h", "b.v", "e.h", "e.v", "s.y"]
[export]
outputs = ["b.h", "b.v", "e.h", "e.v", "s.y"]
[components.b]
fmu = "{models[("bouncing_ball", ball)]}"
interface = "me"
solver = {{ name = "rk4", substeps = 3 }}
[components.e]
fmu = "{models[("bouncing_ball", ball)]}"
interface = "me"
solver = {{ name = "euler", locate_events = false }}
[components.s]
fmu = "{models[("stair", stair)]}"
interface = "me"
solver = {{ name = "euler" }}
parameters = {{ max_counter = {max_counter} }}
""")  # fmt: skip
    return toml


def _export(sc, out: Path, **kw) -> Path:
    with RunSession(sc) as session:
        return export_fmu(session.sc, session.fmu_paths, session.descriptions, out, **kw)


def _column(record, name: str) -> np.ndarray:
    return record.rows[:, 1 + list(record.columns).index(name)]


def _outputs(fmu: Path) -> list[str]:
    return [v.name for v in read_model_description(str(fmu)).modelVariables
            if v.causality == "output"]  # fmt: skip


@pytest.mark.parametrize(("ball", "stair", "outer"), [(2, 3, 2), (3, 2, 3)])
def test_test_models_bitwise_equal_to_the_native_run(models, tmp_path, ball, stair, outer):
    sc = load_scenario(str(_scenario(models, tmp_path, ball, stair)))
    record = simulate(sc, backend="native").record
    fmu = _export(sc, tmp_path / "me.fmu", fmi=outer)
    assert read_model_description(str(fmu)).fmiVersion == f"{outer}.0"
    rows = simulate_fmu(str(fmu), step_size=H, output_interval=H)
    assert np.array_equal(rows["time"], record.rows[:, 0])
    for n in _outputs(fmu):
        assert np.array_equal(rows[n], _column(record, n)), n
    # the events happened inside communication steps: the ball's velocity jumps up (a
    # bounce) where no grid point is a bounce, the stair steps between 0.99 and 1.02 s
    v = rows["b.v"]
    assert np.count_nonzero(np.diff(v) > 0) >= 3
    k = int(np.searchsorted(rows["time"], 1.0))
    assert rows["time"][k] > 1.0 and rows["s.y"][k - 1] == 1.0 and rows["s.y"][k] == 2.0
    assert not np.array_equal(rows["b.h"], rows["e.h"])  # located against at the step's end


def test_the_quad_with_body_and_motors_as_model_exchange(tmp_path):
    """The first 0.1 s of quad_cube with the body and the motors integrated by rk4 (2
    sub-steps): the motors' ESC ticks (8 kHz) are time events inside each 1 ms step, the body's
    rotor speeds come from the motors; bitwise equal to the native run on 1 and 2 threads."""
    sc = load_scenario("quad_cube").with_overrides(stop_time=0.1)
    comps = tuple(replace(c, interface="me", solver=SolverSpec(name="rk4", substeps=2))
                  if c.name == "body" or c.name.startswith("motor_") else c
                  for c in sc.components)  # fmt: skip
    sc = replace(sc, components=comps)
    record = simulate(sc, backend="native").record
    for threads in (1, 2):
        fmu = _export(sc, tmp_path / f"q{threads}.fmu", threads=threads)
        rows = simulate_fmu(str(fmu), step_size=1e-3, output_interval=1e-3)
        names = _outputs(fmu)
        assert len(names) >= 20 and "motor_1.omega" in names
        for n in names:
            assert np.array_equal(rows[n], _column(record, n)), (threads, n)
    assert np.ptp(_column(record, "motor_1.current")) > 0.0  # the motors' states moved


def test_the_quad_with_its_body_integrated_by_cvode(tmp_path):
    """The first 0.1 s of quad_cube with the body as model exchange under CVODE (rtol 1e-6):
    its inputs (the rotor speeds) change at every communication point, so CVODE restarts
    there as cosim/fmi/me.py restarts it; bitwise equal to the native run."""
    sc = load_scenario("quad_cube").with_overrides(stop_time=0.1)
    comps = tuple(replace(c, interface="me", solver=SolverSpec(rtol=1e-6))
                  if c.name == "body" else c for c in sc.components)  # fmt: skip
    sc = replace(sc, components=comps)
    record = simulate(sc, backend="native").record
    fmu = _export(sc, tmp_path / "qc.fmu")
    rows = simulate_fmu(str(fmu), step_size=1e-3, output_interval=1e-3)
    for n in _outputs(fmu):
        assert np.array_equal(rows[n], _column(record, n)), n


def test_fmu_states_termination_and_nothing_left_behind(models, tmp_path):
    """Rewound with FMU states across a bounce and a time event and stepped again: the same
    bits, and those of the native run; the stair terminating at its second time event (t =
    2 s, max_counter 3) ends the run as the native run ends it; no thread and no file left
    after fmi2FreeInstance."""
    sc = load_scenario(str(_scenario(models, tmp_path, 2, 3, stop=2.4, max_counter=3)))
    native = simulate(sc, backend="native")
    fmu = _export(sc, tmp_path / "states.fmu")
    raw = Container(fmu)
    names = _outputs(fmu)
    before = sorted(Path(raw.dir).rglob("*"))
    threads = len(os.listdir("/proc/self/task"))
    c = raw.initialized()

    def run(k0: int, n: int) -> list[float]:
        for k in range(k0, k0 + n):
            assert raw.fmi2DoStep(c, k * H, H, 1) == OK, raw.last()
        return raw.get_real(c, names)[1]

    run(0, 10)
    state = ctypes.c_void_p()
    assert raw.fmi2GetFMUstate(c, ctypes.byref(state)) == OK, raw.last()
    later = run(10, 30)  # t = 0.3 .. 1.2 s: a bounce (0.45 s) and a time event (1 s)
    assert raw.fmi2SetFMUstate(c, state) == OK
    assert run(10, 30) == later
    assert later == [float(_column(native.record, n)[40]) for n in names]
    assert raw.fmi2FreeFMUstate(c, ctypes.byref(state)) == OK
    run(40, 26)  # to 1.98 s
    assert raw.fmi2DoStep(c, 66 * H, H, 1) == DISCARD  # the event at 2 s terminates
    done, last = ctypes.c_int(), ctypes.c_double()
    assert raw.fmi2GetBooleanStatus(c, 3, ctypes.byref(done)) == OK and done.value == 1
    assert raw.fmi2GetRealStatus(c, 2, ctypes.byref(last)) == OK
    assert last.value == pytest.approx(2.0, abs=1e-12)
    assert native.status == "fmu-terminated" and native.time[-1] == 66 * H, native.error
    assert "terminated by s at t = 2 s" in native.error
    raw.fmi2FreeInstance(c)
    assert sorted(Path(raw.dir).rglob("*")) == before
    assert len(os.listdir("/proc/self/task")) == threads


def test_chattering_fails_in_one_line_naming_the_component(models, tmp_path):
    """v_min = 0: the ball bounces ever faster (Zeno); more than max_events events in one
    communication step fail the doStep with one line naming the component and the time, as
    `cosim run` fails."""
    toml = tmp_path / "zeno.toml"
    toml.write_text(f"""
name = "zeno"
step = 0.1
stop_time = 5.0
record = ["b.h"]
[export]
outputs = ["b.h"]
[components.b]
fmu = "{models[("bouncing_ball", 2)]}"
interface = "me"
solver = {{ name = "cvode", max_events = 20 }}
parameters = {{ v_min = 0.0 }}
""")  # fmt: skip
    sc = load_scenario(str(toml))
    with pytest.raises(SimulationError, match="chattering: more than 20 events") as failed:
        simulate(sc, backend="native")
    native = failed.value.result
    raw = Container(_export(sc, tmp_path / "zeno.fmu"))
    c = raw.initialized()
    k = 0
    while k < 50 and raw.fmi2DoStep(c, k * 0.1, 0.1, 1) == OK:  # 50 steps: the stop time
        k += 1
    assert k + 1 == len(native.time), (k, native.time[-1])  # failed in the same step
    lines = [m for _, _, m in raw.log if "chattering" in m]
    assert lines and lines[0].startswith(f"[b] chattering: more than 20 events in the "
                                         f"communication step from t = {k * 0.1:.6g} s"), \
        raw.log  # fmt: skip
    raw.fmi2FreeInstance(c)


def test_cvode_children_bitwise_equal_to_the_native_run(models, tmp_path):
    """cvode children, integrated by the SUNDIALS libraries the FMU carries (those `cosim run`
    integrates with): the ball (FMI 3.0; atol and max_step given) and the stair (FMI 2.0; no
    continuous state: CVODE's dummy state) beside the Euler ball; bitwise equal to the native
    run; such a container cannot get and set its state (one line)."""
    toml = _scenario(models, tmp_path, 3, 2)
    text = toml.read_text().replace(
        '{ name = "rk4", substeps = 3 }', '{ name = "cvode", atol = 1e-9, max_step = 0.01 }'
    )
    text = text.replace('solver = { name = "euler" }', 'solver = { name = "cvode" }')
    toml.write_text(text)
    sc = load_scenario(str(toml))
    record = simulate(sc, backend="native").record
    fmu = _export(sc, tmp_path / "cvode.fmu")
    rows = simulate_fmu(str(fmu), step_size=H, output_interval=H)
    for n in _outputs(fmu):
        assert np.array_equal(rows[n], _column(record, n)), n
    assert np.count_nonzero(np.diff(rows["b.v"]) > 0) >= 3 and {1.0, 2.0, 3.0} <= set(rows["s.y"])
    md = read_model_description(str(fmu))
    assert not md.coSimulation.canGetAndSetFMUstate
    raw = Container(fmu)
    assert (raw.dir / "resources" / "sundials" / "sundials_cvode.so").is_file()
    assert "SUNDIALS" in (raw.dir / "resources" / "sundials" / "LICENSE.txt").read_text()
    c = raw.initialized()
    state = ctypes.c_void_p()
    assert raw.fmi2GetFMUstate(c, ctypes.byref(state)) == ERROR
    assert "not every child can get and set its state" in raw.last(), raw.log
    raw.fmi2FreeInstance(c)


def test_cvode_children_refused_in_one_line_without_sundials(models, tmp_path, monkeypatch):
    """Where FMPy's SUNDIALS libraries are not there to be carried, a cvode child is refused
    in one line naming the component and the alternative."""
    import cosim.export_fmu as ex

    md = read_model_description(str(models[("bouncing_ball", 2)]))
    assert _check_child("b", md, "me", SolverSpec(name="euler")) == "me"
    assert _check_child("b", md, "me", None) == "me"  # cvode, the default
    monkeypatch.setattr(ex, "sundials_files", dict)
    refusal = (
        r"^component b: an FMI 2.0 model-exchange FMU integrated by cvode cannot be "
        r"a child of an exported FMU here .*rk4"
    )
    with pytest.raises(ExportError, match=refusal):
        _check_child("b", md, "me", None)
    with pytest.raises(ExportError, match="integrated by cvode"):
        _check_child("b", md, "me", SolverSpec(name="cvode"))
    assert _check_child("b", md, "me", SolverSpec(name="rk4")) == "me"


VALGRIND_HOST = r"""
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
typedef void *C;
typedef struct { void *log, *alloc, *free, *step; void *env; } Callbacks;
static void logger(void *env, const char *n, int s, const char *cat, const char *msg, ...)
{ (void)env; (void)n; (void)cat; if (s > 1) fprintf(stderr, "%s\n", msg); }
#define F(type, name) ((type)dlsym(h, name))
int main(int argc, char **argv)
{
    void *h = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    Callbacks cb = {(void *)logger, (void *)calloc, (void *)free, NULL, NULL};
    double t = 0.0, hh = atof(argv[4]), y;
    int n = atoi(argv[5]), k, s = 0, states = argc > 6 && argv[6][0] == '1';
    unsigned vr = 1;
    void *state = NULL;
    C c;
    if (h == NULL) { fprintf(stderr, "%s\n", dlerror()); return 1; }
    c = F(C (*)(const char *, int, const char *, const char *, const void *, int, int),
          "fmi2Instantiate")("v", 1, argv[2], argv[3], &cb, 0, 1);
    if (c == NULL) return 2;
    s |= F(int (*)(C, int, double, double, int, double), "fmi2SetupExperiment")(c, 0, 0, 0, 0, 0);
    s |= F(int (*)(C), "fmi2EnterInitializationMode")(c);
    s |= F(int (*)(C), "fmi2ExitInitializationMode")(c);
    for (k = 0; k < n && s == 0; k++, t += hh) {
        if (states && k == n / 2) {
            s |= F(int (*)(C, void **), "fmi2GetFMUstate")(c, &state);
        }
        s |= F(int (*)(C, double, double, int), "fmi2DoStep")(c, t, hh, 1);
    }
    if (states) {
        s |= F(int (*)(C, void *), "fmi2SetFMUstate")(c, state);
        s |= F(int (*)(C, void **), "fmi2FreeFMUstate")(c, &state);
    }
    s |= F(int (*)(C, const unsigned *, size_t, double *), "fmi2GetReal")(c, &vr, 1, &y);
    s |= F(int (*)(C), "fmi2Terminate")(c);
    F(void (*)(C), "fmi2FreeInstance")(c);
    dlclose(h);
    printf("status %d y %.17g\n", s, y);
    return s;
}
"""


def test_a_c_host_under_valgrind(models, tmp_path):
    """memcheck on a C host stepping the exported test models (FMI 2.0 ball, FMI 3.0 stair:
    bounces, time events, an FMU state taken and restored; then the ball by CVODE): no
    invalid access, no use of uninitialised values, nothing definitely or indirectly lost."""
    valgrind, gcc = shutil.which("valgrind"), shutil.which("gcc")
    if not (valgrind and gcc):
        pytest.skip("valgrind and gcc run the C host")
    exe = tmp_path / "host"
    (tmp_path / "host.c").write_text(VALGRIND_HOST)
    subprocess.run([gcc, "-std=c99", "-g", "-o", str(exe), str(tmp_path / "host.c"), "-ldl"],
                   check=True)  # fmt: skip
    toml = _scenario(models, tmp_path, 2, 3, stop=1.5)
    cvode = tmp_path / "vg_cvode.toml"  # the rk4 ball by CVODE: no FMU states then
    cvode.write_text(toml.read_text().replace('{ name = "rk4", substeps = 3 }',
                                              '{ name = "cvode" }'))  # fmt: skip
    for path, states in ((toml, "1"), (cvode, "0")):
        fmu = _export(load_scenario(str(path)), tmp_path / f"{path.stem}.fmu")
        raw = Container(fmu)  # its extracted folder
        so = raw.dir / "binaries" / "linux64" / f"{raw.md.coSimulation.modelIdentifier}.so"
        run = subprocess.run([valgrind, "-q", "--error-exitcode=99", "--leak-check=full",
                              "--errors-for-leak-kinds=definite,indirect", str(exe), str(so),
                              raw.md.guid, (raw.dir / "resources").as_uri(), repr(H), "50",
                              states], capture_output=True, text=True, timeout=300)  # fmt: skip
        assert run.returncode == 0, f"{run.stdout}\n{run.stderr[-3000:]}"
        assert run.stderr.strip() == "", run.stderr[-3000:]
        assert run.stdout.startswith("status 0 "), run.stdout
