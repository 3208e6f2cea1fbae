"""Reading SSP: `cosim run FILE.ssp|FILE.ssd` against libcosim on the same archives, the round
trip of every shipped scenario, nested systems, and the errors (file:line of the element).

The archives here are written by hand, element by element as the SSP 1.0 standard and
libcosim's reader take them: pyssp-standard (0.9.1) writes components, nested systems and
parameter bindings but not a connection's ``ssc:LinearTransformation`` (its ``Connection``
writes the four endpoint attributes only), which these tests need.
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from conftest import session_fmu_dir

from cosim.fmi import FmuInstance, resolve_fmus, validate_with_fmus
from cosim.fmi.catalogue import build_fmus, kinds
from cosim.run import LocalBackend, Master, RunSession
from cosim.run.native import NativeBackend
from cosim.spec import ScenarioError, load_scenario, shipped_scenarios
from cosim.spec.build import event_table
from cosim.spec.ssp import DEFAULT_STEP, NEITHER, cache_dir
from cosim.ssp import export_ssp

OSP = "http://opensimulationplatform.com/SSP/OSPAnnotations"
NS = (
    f'xmlns:osp="{OSP}" '
    'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
    'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
    'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"'
)
CHAIN_KINDS = ("trajectory", "gain", "bldc_motor", "sensors")
#: the chain's gain parameters (the .ssv file) and its two linear transformations
K, OFFSET = 2.5, -0.5
LIN_U, LIN_OMEGA = (10.0, 0.0), (100.0, 300.0)
STOP = 0.5


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    """The FMUs of the archives are extracted under the test's own folder."""
    monkeypatch.setenv("COSIM_CACHE_DIR", str(tmp_path / "cache"))


@pytest.fixture(scope="module")
def fmus() -> dict[str, Path]:
    """Every FMU kind, in the session's FMU folder (conftest.session_fmu_dir)."""
    return build_fmus(session_fmu_dir(), list(kinds()))


# --------------------------------------------------------------------------- writing SSPs
def pset(name: str, params) -> str:
    rows = "\n".join(
        f'    <ssv:Parameter name="{n}"><ssv:{t} value="{v}"/></ssv:Parameter>'
        for n, t, v in params
    )
    return (
        f'<ssv:ParameterSet {NS} version="1.0" name="{name}">\n  <ssv:Parameters>\n'
        f"{rows}\n  </ssv:Parameters>\n</ssv:ParameterSet>"
    )


def inline(name: str, params) -> str:
    return (
        "<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>\n"
        f"{pset(name, params)}\n"
        "</ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>"
    )


def bound(source: str, prefix: str | None = None) -> str:
    pre = f' prefix="{prefix}"' if prefix else ""
    return (
        f'<ssd:ParameterBindings><ssd:ParameterBinding source="{source}"{pre}/>'
        "</ssd:ParameterBindings>"
    )


def component(name: str, kind: str, connectors, binding: str = "") -> str:
    cs = "\n".join(
        f'    <ssd:Connector name="{n}" kind="{k}"><ssc:Real/></ssd:Connector>'
        for n, k in connectors
    )
    return (
        f'<ssd:Component name="{name}" source="resources/{kind}.fmu" '
        f'type="application/x-fmu-sharedlibrary">\n  <ssd:Connectors>\n{cs}\n'
        f"  </ssd:Connectors>\n{binding}\n</ssd:Component>"
    )


def connection(a: str, b: str, lin=None) -> str:
    (ae, ac), (be, bc) = a.split("."), b.split(".")
    ends = (
        ("" if not ae else f'startElement="{ae}" ')
        + f'startConnector="{ac}" '
        + ("" if not be else f'endElement="{be}" ')
        + f'endConnector="{bc}"'
    )
    if lin is None:
        return f"<ssd:Connection {ends}/>"
    return (
        f'<ssd:Connection {ends}>\n  <ssc:LinearTransformation factor="{lin[0]!r}" '
        f'offset="{lin[1]!r}"/>\n</ssd:Connection>'
    )


def system(name: str, elements, connections, connectors="", bindings="") -> str:
    return (
        f'<ssd:System name="{name}">\n{connectors}{bindings}<ssd:Elements>\n'
        + "\n".join(elements)
        + "\n</ssd:Elements>\n<ssd:Connections>\n"
        + "\n".join(connections)
        + "\n</ssd:Connections>\n</ssd:System>"
    )


def document(body: str, stop: float = STOP, step: float | None = 0.001) -> str:
    algorithm = (
        ""
        if step is None
        else f'<ssd:Annotations><ssc:Annotation type="com.opensimulationplatform">'
        f'<osp:Algorithm><osp:FixedStepAlgorithm baseStepSize="{step!r}"/>'
        "</osp:Algorithm></ssc:Annotation></ssd:Annotations>"
    )
    return (
        f'<?xml version="1.0" encoding="UTF-8"?>\n<ssd:SystemStructureDescription {NS} '
        f'version="1.0" name="chain">\n{body}\n'
        f'<ssd:DefaultExperiment startTime="0.0" stopTime="{stop!r}">{algorithm}'
        "</ssd:DefaultExperiment>\n</ssd:SystemStructureDescription>\n"
    )


TRAJ = component(
    "traj",
    "trajectory",
    [("x", "output"), ("vx", "output")],
    inline(
        "traj",
        [("mission", "String", ""), ("distance_x", "Real", "2.0"), ("period", "Real", "0.25")],
    ),
)
SENS = component(
    "sens",
    "sensors",
    [("z", "input"), ("vz", "input"), ("r", "input")],
    inline("sens", [("perfect", "Boolean", "true"), ("seed", "Integer", "7")]),
)
AMP_SSV = '<?xml version="1.0" encoding="UTF-8"?>\n' + pset(
    "amp", [("k", "Real", repr(K)), ("offset", "Real", repr(OFFSET))]
)


def amp(binding: str) -> str:
    return component("amp", "gain", [("u", "input"), ("y", "output")], binding)


MOTOR = component(
    "motor",
    "bldc_motor",
    [("omega_ref", "input"), ("omega", "output")],
    inline("motor", [("mode", "Integer", "1"), ("esc_feedforward", "Integer", "1")]),
)


def flat_ssd(**kw) -> str:
    """traj.vx -(x10)-> amp (k u + offset, from amp.ssv) -(x100 + 300)-> motor.omega_ref;
    traj.x, traj.vx and motor.omega into the sensors."""
    return document(
        system(
            "chain",
            [TRAJ, amp(bound("resources/amp.ssv")), MOTOR, SENS],
            [
                connection("traj.vx", "amp.u", LIN_U),
                connection("amp.y", "motor.omega_ref", LIN_OMEGA),
                connection("traj.x", "sens.z"),
                connection("traj.vx", "sens.vz"),
                connection("motor.omega", "sens.r"),
            ],
        ),
        **kw,
    )


def nested_ssd() -> str:
    """The same chain with the gain and the motor in a sub-system "drive" (connectors cmd
    and speed; the gain's parameters bound to the sub-system with prefix "amp.")."""
    drive = system(
        "drive",
        [amp(""), MOTOR],
        [
            connection(".cmd", "amp.u", LIN_U),
            connection("amp.y", "motor.omega_ref", LIN_OMEGA),
            connection("motor.omega", ".speed"),
        ],
        connectors=(
            '<ssd:Connectors><ssd:Connector name="cmd" kind="input"><ssc:Real/>'
            '</ssd:Connector><ssd:Connector name="speed" kind="output"><ssc:Real/>'
            "</ssd:Connector></ssd:Connectors>\n"
        ),
        bindings=bound("resources/amp.ssv", prefix="amp.") + "\n",
    )
    return document(
        system(
            "chain",
            [TRAJ, drive, SENS],
            [
                connection("traj.vx", "drive.cmd"),
                connection("traj.x", "sens.z"),
                connection("traj.vx", "sens.vz"),
                connection("drive.speed", "sens.r"),
            ],
        )
    )


def write_ssp(path: Path, ssd: str, fmus: dict[str, Path], files=None) -> Path:
    files = {"resources/amp.ssv": AMP_SSV, **(files or {})}
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", ssd)
        for name, text in files.items():
            z.writestr(name, text)
        for kind in CHAIN_KINDS:
            z.write(fmus[kind], f"resources/{kind}.fmu")
    return path


def run(sc, backend=LocalBackend, initial_inputs="outputs"):
    paths = resolve_fmus(sc)
    record = Master(sc, backend(sc, paths), initial_inputs=initial_inputs).run()
    assert record.ok, record.error
    return record


def cli(*args, timeout=300):
    return subprocess.run(
        [sys.executable, "-m", "cosim.cli", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=dict(os.environ),
    )


# --------------------------------------------------------------------------- reading
def test_chain_reads_as_a_typed_scenario(fmus, tmp_path):
    sc = load_scenario(write_ssp(tmp_path / "chain.ssp", flat_ssd(), fmus))
    assert (sc.name, sc.step, sc.stop_time, sc.coupling) == ("chain", 0.001, STOP, "jacobi")
    assert sc.component("traj").parameters == {"mission": "", "distance_x": 2.0, "period": 0.25}
    assert sc.component("amp").parameters == {"k": K, "offset": OFFSET}
    assert sc.component("motor").parameters == {"mode": 1, "esc_feedforward": 1}
    assert sc.component("sens").parameters == {"perfect": True, "seed": 7}
    lin = {f"{c.target}.{c.input}": (c.factor, c.offset) for c in sc.connections}
    assert lin == {
        "amp.u": LIN_U,
        "motor.omega_ref": LIN_OMEGA,
        "sens.z": (1.0, 0.0),
        "sens.vz": (1.0, 0.0),
        "sens.r": (1.0, 0.0),
    }
    # every connected output is recorded (the sensors' outputs feed nothing)
    assert {c.name: sc.exported_outputs(c.name) for c in sc.components} == {
        "traj": ["vx", "x"],
        "amp": ["y"],
        "motor": ["omega"],
        "sens": [],
    }
    # a parameter's place is its line in the .ssv file inside the archive
    line = _line_of(AMP_SSV, 'name="k"')
    assert sc.where(("components", "amp", "parameters", "k")) == (
        f"{tmp_path}/chain.ssp/resources/amp.ssv:{line}"
    )
    # the FMUs were extracted into the cache, once per content
    assert len(list(cache_dir().glob("*/*.fmu"))) == len(CHAIN_KINDS)


def test_linear_transformation_applies_factor_and_offset_python_and_native(fmus, tmp_path):
    sc = load_scenario(write_ssp(tmp_path / "chain.ssp", flat_ssd(), fmus))
    py = run(sc)
    native = run(sc, NativeBackend)
    assert py.columns == native.columns and np.array_equal(py.data, native.data)
    vx, y = py.column("traj.vx"), py.column("amp.y")
    # Jacobi: the gain's output after step k is k (10 vx(t_k) + 0) + offset
    assert np.array_equal(y[1:], K * (vx[:-1] * LIN_U[0] + LIN_U[1]) + OFFSET)
    assert np.max(np.abs(vx)) > 0.01  # the move happened
    # the motor follows 100 y + 300 rad/s (its ESC speed loop)
    target = LIN_OMEGA[0] * y[-2] + LIN_OMEGA[1]
    assert py.column("motor.omega")[-1] == pytest.approx(target, rel=0.05)


def test_chain_matches_libcosim(fmus, tmp_path):
    libcosim = pytest.importorskip("libcosimpy.CosimExecution", reason="libcosimpy not installed")
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    ssp = write_ssp(tmp_path / "chain.ssp", flat_ssd(), fmus)
    ours = run(load_scenario(ssp))
    log_output_level(CosimLogLevel.ERROR)
    ex = libcosim.CosimExecution.from_ssp_file(str(ssp))
    compare_with_libcosim(ex, ours, CosimObserver, CosimVariableType)


def compare_with_libcosim(ex, ours, CosimObserver, CosimVariableType) -> None:
    """libcosim's execution ``ex`` run to ``STOP``: every column of ``ours`` to 1e-9 of its
    scale (libcosim's sample k is the outputs at t_k, as our row k)."""
    index = {s.name.decode(): s.index for s in ex.slave_infos()}
    observer = CosimObserver.create_time_series()
    ex.add_observer(observer)
    refs = {}
    for col in ours.columns:
        comp, var = col.split(".", 1)
        ref = next(v.reference for v in ex.slave_variables(index[comp]) if v.name.decode() == var)
        observer.start_time_series(index[comp], ref, CosimVariableType.REAL)
        refs[col] = (index[comp], ref)
    assert ex.simulate_until(int(round(STOP * 1e9)))
    n = ours.data.shape[0]
    compared = 0
    for col, (i, ref) in refs.items():
        times, steps, values = observer.time_series_real_samples(i, ref, 0, n)
        assert list(steps[:3]) == [0, 1, 2]
        values = np.array(values)
        m = len(values)
        assert m >= n - 1
        scale = max(1.0, float(np.max(np.abs(ours.column(col)))))
        np.testing.assert_allclose(
            values, ours.column(col)[:m], rtol=0, atol=1e-9 * scale, err_msg=col
        )
        compared += m
    assert compared >= 4 * (n - 1)


def test_exported_quad_cube_runs_in_libcosim(tmp_path):
    """The export binds each component's values to it (libcosim reads no system bindings) and
    names the step in libcosim's annotation: libcosim flies the quad as this master does."""
    libcosim = pytest.importorskip("libcosimpy.CosimExecution", reason="libcosimpy not installed")
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    sc = load_scenario("quad_cube").with_overrides(stop_time=STOP)
    ssp = export_ssp(sc, resolve_fmus(sc), tmp_path / "quad.ssp")
    ours = run(sc)
    log_output_level(CosimLogLevel.ERROR)
    ex = libcosim.CosimExecution.from_ssp_file(str(ssp))
    compare_with_libcosim(ex, ours, CosimObserver, CosimVariableType)


def test_nested_system_flattens_to_the_same_run(fmus, tmp_path):
    flat = load_scenario(write_ssp(tmp_path / "flat.ssp", flat_ssd(), fmus))
    nested = load_scenario(write_ssp(tmp_path / "nested.ssp", nested_ssd(), fmus))
    assert [c.name for c in nested.components] == ["traj", "drive_amp", "drive_motor", "sens"]
    assert nested.component("drive_amp").parameters == {"k": K, "offset": OFFSET}
    a, b = run(flat), run(nested)
    rename = {"drive_amp.y": "amp.y", "drive_motor.omega": "motor.omega"}
    assert sorted(rename.get(c, c) for c in b.columns) == sorted(a.columns)
    for col in b.columns:
        assert np.array_equal(b.column(col), a.column(rename.get(col, col))), col


def test_libcosim_refuses_a_nested_system(fmus, tmp_path):
    """What docs/cosim.md says of libcosim: no nested systems (its reader takes every element
    of the top system as a component with a source)."""
    libcosim = pytest.importorskip("libcosimpy.CosimExecution", reason="libcosimpy not installed")
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    log_output_level(CosimLogLevel.ERROR)
    ssp = write_ssp(tmp_path / "nested.ssp", nested_ssd(), fmus)
    with pytest.raises(AssertionError, match="Unable to create execution"):
        libcosim.CosimExecution.from_ssp_file(str(ssp))


def test_ssd_beside_its_fmus_runs_as_the_archive(fmus, tmp_path):
    folder = tmp_path / "chain"
    (folder / "resources").mkdir(parents=True)
    (folder / "chain.ssd").write_text(flat_ssd())
    (folder / "resources" / "amp.ssv").write_text(AMP_SSV)
    for kind in CHAIN_KINDS:
        (folder / "resources" / f"{kind}.fmu").write_bytes(fmus[kind].read_bytes())
    ssp = write_ssp(tmp_path / "chain.ssp", flat_ssd(), fmus)
    out = tmp_path / "out"
    for name, source in (("ssd", folder / "chain.ssd"), ("ssp", ssp)):
        proc = cli("run", source, "--out", out / name, "--no-progress", "--no-plots")
        assert proc.returncode == 0, proc.stderr
    assert (out / "ssd" / "results.csv").read_bytes() == (out / "ssp" / "results.csv").read_bytes()
    assert json.loads((out / "ssd" / "run.json").read_text())["scenario"] == "chain"
    sc = load_scenario(folder / "chain.ssd")
    assert sc.component("amp").fmu == (folder / "resources" / "gain.fmu").resolve()


def test_enumeration_value_sets_a_choice(fmus, tmp_path):
    """An ssv:Enumeration value is its item name: the controller's layout choice (a String)."""
    ctrl = component("ctrl", "controller", [("omega_ref_1", "output"), ("qw", "input")],
                     inline("ctrl", [("layout", "Enumeration", "hexa_x")]))  # fmt: skip
    loop = connection("ctrl.omega_ref_1", "ctrl.qw", (0.0, 1.0))  # qw = 1: level
    ssd = document(system("chain", [ctrl], [loop]), stop=0.01)
    with zipfile.ZipFile(tmp_path / "ctrl.ssp", "w") as z:
        z.writestr("SystemStructure.ssd", ssd)
        z.write(fmus["controller"], "resources/controller.fmu")
    sc = load_scenario(tmp_path / "ctrl.ssp")
    assert sc.component("ctrl").parameters == {"layout": "hexa_x"}
    record = run(sc)
    with FmuInstance(fmus["controller"], "hexa", {"layout": "hexa_x"}) as hexa:
        with FmuInstance(fmus["controller"], "quad", {"layout": "quad_x"}) as quad:
            want, other = hexa.get(["omega_ref_1"])[0], quad.get(["omega_ref_1"])[0]
    assert record.column("ctrl.omega_ref_1")[0] == want != other


def test_step_from_the_command_line_the_annotation_or_the_default(fmus, tmp_path):
    sc = load_scenario(write_ssp(tmp_path / "a.ssp", flat_ssd(step=0.002), fmus))
    assert sc.step == 0.002 and sc.n_steps == 250
    sc = load_scenario(write_ssp(tmp_path / "b.ssp", flat_ssd(step=None), fmus))
    assert sc.step == DEFAULT_STEP
    out = tmp_path / "out"
    proc = cli(
        "run",
        tmp_path / "b.ssp",
        "--step",
        "0.005",
        "--stop-time",
        "0.1",
        "--set",
        "amp.k=4.0",
        "--out",
        out,
        "--no-progress",
        "--no-plots",
    )
    assert proc.returncode == 0, proc.stderr
    meta = json.loads((out / "run.json").read_text())
    assert (meta["step"], meta["stop_time"]) == (0.005, 0.1)
    lines = (out / "results.csv").read_text().splitlines()
    header, rows = (
        lines[0].split(","),
        np.array([[float(x) for x in r.split(",")] for r in lines[1:]]),
    )
    assert len(rows) == 21
    y, vx = rows[:, header.index("amp.y")], rows[:, header.index("traj.vx")]
    assert np.array_equal(y[1:], 4.0 * (vx[:-1] * LIN_U[0] + LIN_U[1]) + OFFSET)


# --------------------------------------------------------------------------- round trip
@pytest.mark.parametrize("name", sorted(shipped_scenarios()))
def test_export_then_read_is_the_same_scenario_and_run(name, tmp_path):
    sc = load_scenario(name).with_overrides(stop_time=0.2)
    if name == "px4_cube":  # no PX4 here: the bridge on a free port stays disarmed
        sc = sc.with_parameters({"px4": {"port": 0}})
    paths = resolve_fmus(sc)
    back = load_scenario(export_ssp(sc, paths, tmp_path / f"{name}.ssp"))
    same = (
        "name",
        "step",
        "stop_time",
        "coupling",
        "output",
        "record",
        "summary",
        "plots",
        "description",
        "bus",
    )
    assert {k: getattr(back, k) for k in same} == {k: getattr(sc, k) for k in same}
    # the events that can fire in the exported run (a timed one after its stop is not written)
    fires = [event_table(e) for e in sc.events if e.at is None or e.at <= sc.stop_time]
    assert [event_table(e) for e in back.events] == fires
    strip = [dataclasses.replace(c, line=None) for c in back.connections]
    assert strip == [dataclasses.replace(c, line=None) for c in sc.connections]
    for a, b in zip(sc.components, back.components, strict=True):
        md = validate_with_fmus(sc, paths)[a.name]
        start = {v.name: v.start for v in md.modelVariables if v.type == "String"}
        kept = {k: v for k, v in a.parameters.items() if not (k in start and v == start[k])}
        assert (b.name, b.parameters) == (a.name, kept)
        assert b.fmu.read_bytes() == Path(paths[a.name]).read_bytes()
    ours, theirs = run(sc), run(back, NativeBackend)
    assert ours.columns == theirs.columns
    # bit for bit, but the bridge's readings of the wall clock (they differ from run to run)
    wall = ("px4.wall_clock", "px4.lag")
    keep = [0] + [i + 1 for i, c in enumerate(ours.columns) if c not in wall]
    assert np.array_equal(ours.data[:, keep], theirs.data[:, keep])


#: every kind of event: timed and conditional, set (real, boolean), override for a while, stop
EVENTS_TOML = """
[[events]]
name = "payload taken on"
at = 0.1
set = { "crane.payload_mass" = 2.5 }

[[events]]
when = "crane.alpha < -2e-5"
override = { "crane.ax" = 0.0 }
duration = 0.05

[[events]]
at = 0.3
stop = true
"""


def test_events_travel_in_the_ssp_annotation_and_run_the_same(tmp_path):
    text = shipped_scenarios()["crane_smooth"].read_text()
    toml = tmp_path / "events.toml"
    toml.write_text(text.replace("[summary]", EVENTS_TOML + "\n[summary]", 1))
    sc = load_scenario(toml)
    assert len(sc.events) == 3
    back = load_scenario(export_ssp(sc, resolve_fmus(sc), tmp_path / "events.ssp"))
    assert [event_table(e) for e in back.events] == [event_table(e) for e in sc.events]
    assert back.record == sc.record  # the watched crane.alpha is recorded as from the TOML
    ours, theirs = (Master(s, b(s, resolve_fmus(s))).run()
                    for s, b in ((sc, LocalBackend), (back, NativeBackend)))  # fmt: skip
    assert ours.error == theirs.error == "stopped by event 3 at t = 0.3 s"
    assert [e["event"] for e in theirs.events] == [e["event"] for e in ours.events]
    fired = [(e["time"], e["event"]) for e in ours.events]
    assert fired == [(0.1, "payload taken on"), (0.228, "event 2"), (0.278, "override ended"),
                     (0.3, "event 3")], fired  # fmt: skip
    assert ours.data[-1, 0] == pytest.approx(0.3)
    assert ours.columns == theirs.columns and np.array_equal(ours.data, theirs.data)


@pytest.mark.parametrize(
    ("element", "message"),
    [
        ('<cosim:Set variable="crane.length0" type="Real" value="0.4"/>',
         "length0"),  # not tunable: refused before the run, at the element's line
        ('<cosim:Set variable="crane.payload_mass" type="Real" value="heavy"/>',
         "needs type"),
        ('<cosim:Override variable="crane.ax" type="String" value="x"/>', "needs type"),
        ('<cosim:Set variable="nobody.payload_mass" type="Real" value="1"/>',
         "unknown component 'nobody'"),
        ('<cosim:Nudge variable="crane.ax"/>', "unknown element cosim:Nudge"),
    ],
)  # fmt: skip
def test_a_bad_event_in_the_ssp_annotation_is_one_line_at_its_element(tmp_path, element,
                                                                      message):  # fmt: skip
    sc = load_scenario("crane_smooth")
    ssp = export_ssp(sc, resolve_fmus(sc), tmp_path / "crane.ssp")
    with zipfile.ZipFile(ssp) as z:
        members = {n: z.read(n) for n in z.namelist()}
    ssd = members["SystemStructure.ssd"].decode()
    anchor = "        </cosim:Scenario>"
    assert anchor in ssd
    ssd = ssd.replace(anchor, f'          <cosim:Event at="0.1">\n            {element}\n'
                      f"          </cosim:Event>\n{anchor}", 1)  # fmt: skip
    line = ssd.splitlines().index(f"            {element}") + 1
    members["SystemStructure.ssd"] = ssd.encode()
    bad = tmp_path / "bad.ssp"
    with zipfile.ZipFile(bad, "w") as z:
        for n, data in members.items():
            z.writestr(n, data)
    with pytest.raises(ScenarioError) as err:
        loaded = load_scenario(bad)
        with RunSession(loaded):  # the FMUs' variabilities: checked before the run
            pass
    text = str(err.value)
    assert message in text and "\n" not in text, text
    assert f"SystemStructure.ssd:{line}:" in text, text


def test_an_ssp_exported_again_keeps_its_transformations(fmus, tmp_path):
    sc = load_scenario(write_ssp(tmp_path / "chain.ssp", flat_ssd(), fmus))
    again = load_scenario(export_ssp(sc, resolve_fmus(sc), tmp_path / "again.ssp"))
    strip = [dataclasses.replace(c, line=None) for c in again.connections]
    assert strip == [dataclasses.replace(c, line=None) for c in sc.connections]
    assert any(c.transformed for c in again.connections)
    a, b = run(sc), run(again)
    assert a.columns == b.columns and np.array_equal(a.data, b.data)


def test_cli_round_trip_local_native_distributed(tmp_path):
    ssp, out = tmp_path / "quad.ssp", tmp_path / "out"
    assert cli("export-ssp", "quad_cube", ssp).returncode == 0
    common = ("--stop-time", "0.3", "--no-progress", "--no-plots")
    runs = {
        "toml": ("quad_cube",),
        "ssp": (ssp,),
        "native": (ssp, "--backend", "native"),
        "distributed": (ssp, "--distributed", "--node-groups", "auto"),
    }
    for key, args in runs.items():
        proc = cli("run", *args, "--out", out / key, *common)
        assert proc.returncode == 0, (key, proc.stderr)
    want = (out / "toml" / "results.csv").read_bytes()
    assert want.count(b"\n") == 302
    for key in runs:
        assert (out / key / "results.csv").read_bytes() == want, key
        assert json.loads((out / key / "run.json").read_text())["scenario"] == "quad_cube"


# --------------------------------------------------------------------------- other masters
@pytest.mark.parametrize("kind", list(kinds()))
def test_every_fmu_takes_all_zero_inputs_at_the_first_step(fmus, kind):
    path = fmus[kind]
    params = {"port": 0} if kind == "px4_bridge" else {}
    with FmuInstance(path, kind, params) as fmu:
        inputs = fmu.names("input")
        fmu.bind(inputs, [n for n in fmu.names("output") if fmu.variables[n].type == "Real"])
        for k in range(3):
            out = fmu.do_step(k * 1e-3, 1e-3, [0.0] * len(inputs))
            assert all(np.isfinite(out))
        warnings = [m for m in fmu.log if m[0] >= 1]
        if kind == "controller":
            assert len(warnings) == 1 and "holding a level attitude" in warnings[0][2]
        else:
            assert warnings == []


def test_controller_holds_a_level_attitude_until_a_valid_quaternion(fmus):
    path = fmus["controller"]
    with FmuInstance(path, "zero") as zero, FmuInstance(path, "level") as level:
        inputs = zero.names("input")
        outs = [n for n in zero.names("output") if zero.variables[n].type == "Real"]
        zero.bind(inputs, outs)
        level.bind(inputs, outs)
        z = [0.0] * len(inputs)
        q = [1.0 if n == "qw" else 0.0 for n in inputs]
        tilted = [0.9 if n == "qw" else 0.1 if n == "qx" else 0.0 for n in inputs]
        for k, (a, b) in enumerate([(z, q), (z, q), (tilted, tilted), (z, q)]):
            assert zero.do_step(k * 1e-3, 1e-3, a) == level.do_step(k * 1e-3, 1e-3, b)
        assert sum("holding a level attitude" in m[2] for m in zero.log) == 1


# --------------------------------------------------------------------------- errors
def _line_of(text: str, needle: str) -> int:
    return next(i for i, ln in enumerate(text.splitlines(), 1) if needle in ln)


def test_bad_connection_names_the_ssd_line_exit_2_nothing_runs(fmus, tmp_path):
    ssd = flat_ssd().replace('endConnector="omega_ref"', 'endConnector="omega_reff"')
    ssp = write_ssp(tmp_path / "bad.ssp", ssd, fmus)
    out = tmp_path / "out"
    proc = cli("run", ssp, "--out", out, "--no-progress")
    line = _line_of(ssd, 'endConnector="omega_reff"')
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        f"cosim run: error: {ssp}/SystemStructure.ssd:{line}: connection 'amp.y -> "
        "motor.omega_reff': component motor has no input 'omega_reff'"
    ]
    assert not out.exists()


@pytest.mark.parametrize(
    "change, needle, message",
    [
        (
            ("<ssc:LinearTransformation factor", "<ssc:BooleanMappingTransformation x"),
            "<ssc:BooleanMappingTransformation",
            "ssc:BooleanMappingTransformation is not supported",
        ),
        (('startTime="0.0"', 'startTime="1e9"'), "startTime=", "stopTime must be a finite "
         "number > startTime"),  # (a start time itself is taken: see the test below)
        (
            ('baseStepSize="0.001"', 'baseStepSize="0.003"'),
            "baseStepSize",
            "must be a whole number of steps",
        ),
        (
            ('name="amp"', 'name="traj"'),
            '<ssd:Component name="traj" source="resources/gain',
            "two elements named 'traj'",
        ),
        (
            ('source="resources/gain.fmu"', 'source="resources/nope.fmu"'),
            "resources/nope.fmu",
            "FMU 'resources/nope.fmu' not found",
        ),
        (
            ('startElement="motor"', 'startElement="rotor"'),
            'startElement="rotor"',
            "system 'chain' has no element 'rotor'",
        ),
        (("<ssd:Connections>", "<ssd:Connections><"), "<ssd:Connections><", "XML syntax"),
    ],
)
def test_structure_errors_name_the_element(fmus, tmp_path, change, needle, message):
    ssd = flat_ssd().replace(*change)
    assert ssd != flat_ssd()
    ssp = write_ssp(tmp_path / "bad.ssp", ssd, fmus)
    with pytest.raises(ScenarioError) as info:
        load_scenario(ssp)
    assert str(info.value).startswith(f"{ssp}/SystemStructure.ssd:{_line_of(ssd, needle)}: ")
    assert message in str(info.value)


def test_a_start_time_is_taken_from_the_default_experiment(fmus, tmp_path):
    """startTime="1.0": the run's time column starts at 1 s and ends at stopTime, a whole
    number of steps later (FMI 2.0 and SSP: the experiment's start is the FMUs' start)."""
    ssd = flat_ssd(stop=1.05).replace('startTime="0.0"', 'startTime="1.0"')
    ssp = write_ssp(tmp_path / "start.ssp", ssd, fmus, {"resources/amp.ssv": AMP_SSV})
    sc = load_scenario(ssp)
    assert (sc.start_time, sc.stop_time, sc.n_steps) == (1.0, 1.05, 50)
    with RunSession(sc) as s:
        r = s.run(publish_every=0)
    assert r.ok, r.error
    assert r.rows[0, 0] == 1.0 and r.rows[-1, 0] == 1.05 and len(r.rows) == 51


def test_bad_parameter_in_the_ssv_names_its_line(fmus, tmp_path):
    files = {"resources/amp.ssv": AMP_SSV.replace('name="offset"', 'name="ofset"')}
    ssp = write_ssp(tmp_path / "bad.ssp", flat_ssd(), fmus, files)
    sc = load_scenario(ssp)
    with pytest.raises(ScenarioError) as info:
        validate_with_fmus(sc, resolve_fmus(sc))
    line = _line_of(files["resources/amp.ssv"], 'name="ofset"')
    assert str(info.value).startswith(
        f"{ssp}/resources/amp.ssv:{line}: unknown parameter amp.ofset"
    )


def test_a_file_neither_toml_nor_ssp_says_so(tmp_path):
    junk = tmp_path / "quad.toml"
    junk.write_bytes(b"\x00\xe0\x81 not text")
    proc = cli("run", junk)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [f"cosim run: error: {junk}: {NEITHER}"]
    empty_zip = tmp_path / "x.ssp"
    with zipfile.ZipFile(empty_zip, "w") as z:
        z.writestr("readme.txt", "no system here")
    with pytest.raises(ScenarioError, match="system structure 'SystemStructure.ssd' not found"):
        load_scenario(empty_zip)


# --------------------------------------------------------------------------- pyssp-standard
ESC_KP = 0.03  # V.s/rad, the motor's speed-loop gain in the pyssp-written .ssv file


def write_with_pyssp(folder: Path, fmus: dict[str, Path], nested: bool) -> Path:
    """A chain written by pyssp-standard (no linear transformation: it writes none) as
    ``folder/SystemStructure.ssd`` beside ``resources/`` (the FMUs, motor.ssv):
    traj.vpsi -> motor.omega_ref (rad/s), motor.omega, traj.x and traj.vx into the sensors;
    ``nested``: the motor inside a sub-system "drive" (connectors cmd, speed)."""
    ssd_mod = pytest.importorskip("pyssp_standard.ssd", reason="pyssp-standard not installed")
    from pyssp_standard.common_content_ssc import TypeReal
    from pyssp_standard.parameter_types import ParameterType
    from pyssp_standard.ssv import SSV, Parameter, SSVElem

    units = {"distance_x": "m", "distance_psi": "rad", "period": "s"}  # (its Real needs one)
    (folder / "resources").mkdir(parents=True)
    for kind in CHAIN_KINDS:
        (folder / "resources" / f"{kind}.fmu").write_bytes(fmus[kind].read_bytes())
    with SSV(folder / "resources" / "motor.ssv", mode="w") as ssv:
        ssv.add_parameter("mode", "Integer", value=1)
        ssv.add_parameter("esc_kp", "Real", value=ESC_KP, unit="V.s/rad")

    def values(name, params):
        def typed(n, t, v):
            return ParameterType(t, {"value": v, **({"unit": units[n]} if t == "Real" else {})})

        pset = SSVElem(
            name=name,
            parameters=[
                Parameter(name=n, type_name=t, type_value=typed(n, t, v)) for n, t, v in params
            ],
        )
        return ssd_mod.ParameterBinding(ssv=pset)

    def comp(name, kind, connectors, bindings):
        c = ssd_mod.Component()
        c.name, c.source = name, f"resources/{kind}.fmu"
        c.component_type = "application/x-fmu-sharedlibrary"
        c.connectors = [
            ssd_mod.Connector(name=n, kind=k, type_=TypeReal(None)) for n, k in connectors
        ]
        c.parameter_bindings = bindings
        return c

    def conn(a, b):
        (ae, ac), (be, bc) = a.split("."), b.split(".")
        return ssd_mod.Connection(
            start_element=ae or None, start_connector=ac, end_element=be or None, end_connector=bc
        )

    traj_values = [
        ("mission", "String", ""),
        ("distance_x", "Real", "2.0"),
        ("distance_psi", "Real", "300.0"),
        ("period", "Real", "0.25"),
    ]
    traj = comp(
        "traj",
        "trajectory",
        [("x", "output"), ("vx", "output"), ("vpsi", "output")],
        [values("traj", traj_values)],
    )
    # one binding per component: libcosim applies only a component's first parameter set
    motor = comp(
        "motor",
        "bldc_motor",
        [("omega_ref", "input"), ("omega", "output")],
        [ssd_mod.ParameterBinding(source="resources/motor.ssv")],
    )
    sens = comp(
        "sens",
        "sensors",
        [("z", "input"), ("vz", "input"), ("r", "input")],
        [values("sens", [("perfect", "Boolean", "true"), ("seed", "Integer", "7")])],
    )
    top = ssd_mod.System(name="chain")
    if nested:
        drive = ssd_mod.System(name="drive")
        drive.connectors = [
            ssd_mod.Connector(name="cmd", kind="input", type_=TypeReal(None)),
            ssd_mod.Connector(name="speed", kind="output", type_=TypeReal(None)),
        ]
        drive.elements = [motor]
        drive.connections = [conn(".cmd", "motor.omega_ref"), conn("motor.omega", ".speed")]
        top.elements = [traj, drive, sens]
        top.connections = [conn("traj.vpsi", "drive.cmd"), conn("drive.speed", "sens.r")]
    else:
        top.elements = [traj, motor, sens]
        top.connections = [conn("traj.vpsi", "motor.omega_ref"), conn("motor.omega", "sens.r")]
    top.connections += [conn("traj.x", "sens.z"), conn("traj.vx", "sens.vz")]
    path = folder / "SystemStructure.ssd"
    with ssd_mod.SSD(path, mode="w") as ssd:
        ssd.name, ssd.version, ssd.system = "chain", "1.0", top
        ssd.default_experiment = ssd_mod.DefaultExperiment()
        ssd.default_experiment.start_time, ssd.default_experiment.stop_time = 0.0, STOP
    return path


def test_pyssp_written_chain_runs_here_as_in_libcosim(fmus, tmp_path):
    flat = load_scenario(write_with_pyssp(tmp_path / "flat", fmus, nested=False))
    nested = load_scenario(write_with_pyssp(tmp_path / "nested", fmus, nested=True))
    assert flat.step == DEFAULT_STEP  # no step in the file: the stated default
    assert flat.component("sens").parameters == {"perfect": True, "seed": 7}
    assert flat.component("motor").parameters == {"mode": 1, "esc_kp": ESC_KP}
    assert nested.component("drive_motor").parameters == {"mode": 1, "esc_kp": ESC_KP}
    a, b = run(flat), run(nested)
    rename = {"drive_motor.omega": "motor.omega"}
    assert sorted(rename.get(c, c) for c in b.columns) == sorted(a.columns)
    for col in b.columns:
        assert np.array_equal(b.column(col), a.column(rename.get(col, col))), col
    assert np.max(a.column("traj.vpsi")) > 1.0  # the motor had something to follow

    libcosim = pytest.importorskip("libcosimpy.CosimExecution", reason="libcosimpy not installed")
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    ex = libcosim.CosimExecution.from_ssp_file(str(flat.path), step_size=int(DEFAULT_STEP * 1e9))
    compare_with_libcosim(ex, a, CosimObserver, CosimVariableType)
