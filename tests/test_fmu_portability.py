"""The native FMUs outside this project: (a) FMPy in a fresh virtual environment that has only
fmpy (not this project, not pythonfmu), also with each binary rebuilt from its sources/; (b)
the quad mission under libcosim (libcosimpy from PyPI), an independent master, against the project's
master; (d) a C master (fmus/tests/fmu_driver.c) stepping the quad through the five binaries
under valgrind memcheck (or ASan + UBSan), against the project's master, plus misuse calls.

The fresh environments come from PyPI (pip); they are made once per test run under the
pytest temporary folder (one for both xdist workers: conftest.shared_dir). Without network
access to PyPI these tests skip and say so.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import subprocess
import venv
from pathlib import Path

import numpy as np
import pytest
from conftest import file_lock, require, session_fmus, shared_dir, unavailable
from fmpy import extract, read_model_description, simulate_fmu

from cosim.fmus.build import KINDS
from cosim.spec import load_scenario


@pytest.fixture(scope="module")
def fmus():
    return session_fmus()


def _fresh_venv(root: Path, requirement: str) -> Path:
    """A virtual environment with only ``requirement`` (and its dependencies) from PyPI, made
    once in ``root`` for every worker of the run (under a lock; ``<name>.done`` once pip is
    through, so a worker never takes one that is still being made)."""
    folder = root / requirement.split("=")[0]
    python = folder / "bin" / "python"
    done = root / f"{folder.name}.done"
    with file_lock(root / f".{folder.name}.lock"):
        if not done.is_file():
            _make_venv(folder, python, requirement)
            done.write_text(requirement + "\n")
    return python


def _make_venv(folder: Path, python: Path, requirement: str) -> None:
    """``folder`` made afresh with pip, then ``pip install requirement`` in it."""
    venv.create(folder, with_pip=True, clear=True)
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}
    proc = subprocess.run(
        [str(python), "-m", "pip", "install", "-q", "--disable-pip-version-check",
         requirement],
        capture_output=True, text=True, timeout=900, env=env,
    )  # fmt: skip
    if proc.returncode != 0:
        shutil.rmtree(folder, ignore_errors=True)
        unavailable(f"pip install {requirement} failed (PyPI reachable?): {proc.stderr[-400:]}")


def _run(python: Path, script: str, *args, cwd=None, timeout=600) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}
    proc = subprocess.run([str(python), "-c", script, *map(str, args)], capture_output=True,
                          text=True, timeout=timeout, cwd=cwd, env=env)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc


@pytest.fixture(scope="session")
def fmpy_python(tmp_path_factory):
    import fmpy

    return _fresh_venv(shared_dir(tmp_path_factory, "venvs"), f"fmpy=={fmpy.__version__}")


@pytest.fixture(scope="session")
def libcosim_python(tmp_path_factory):
    return _fresh_venv(shared_dir(tmp_path_factory, "venvs"), "libcosimpy")


# --------------------------------------------------------------------------- (a) bare FMPy

#: start values, stop time and step of each FMU's stand-alone run
RUNS = {
    "trajectory": ({"mission": "cube", "mission_scale": 0.1}, 34.0, 0.05),
    "bldc_motor": ({"mode": 0, "voltage": 8.0, "L_e": 4e-5}, 0.5, 1e-3),
    "multirotor_body": ({"layout": "hexa_x", "omega_1": 700.0, "omega_2": 690.0}, 0.5, 1e-3),
    "controller": ({"z_ref": 1.0, "vx": 0.2, "qz": 0.01}, 0.2, 1e-3),
    "crane": ({"length0": 1.0, "alpha0": 0.1, "ax": 0.3}, 2.0, 1e-3),
    "gain": ({"k": -1.5, "offset": 0.25, "u": 2.0}, 0.1, 1e-3),
    # the CSV text itself (a file parameter with a newline): a ramp, a step at 0.05 s
    "table": ({"file": "time,a,b\n0,0,1\n0.05,1,1\n0.05,2,-1\n0.1,0,0\n"}, 0.1, 1e-3),
    "sensors": ({"sfz": 9.81, "vx": 0.5, "r": 0.1, "seed": 7}, 0.5, 1e-3),
    # no PX4 connects: the bridge listens (on a free port) and holds its disarmed outputs; its
    # lockstep is tested against a fake PX4 in tests/test_px4_bridge.py
    "px4_bridge": ({"port": 0}, 0.05, 1e-3),
    # a mean wind, a gust and moderate turbulence (seeded)
    "wind": ({"mean_speed": 3.0, "mean_heading": 45.0, "turbulence": "moderate", "seed": 3,
              "gust_amplitude": 2.0, "gust_start": 0.1, "gust_length": 0.2}, 0.5, 1e-3),
}
#: outputs that depend on the machine (wall clock, the port the system gave), not on the FMU's
#: inputs: left out of bit-for-bit comparisons
MACHINE_OUTPUTS = {"px4_bridge": ("wall_clock", "lag", "listen_port")}


def same_outputs(kind: str, a, b) -> list[str]:
    """The outputs of two runs of ``kind`` that differ (machine-dependent ones left out)."""
    skip = MACHINE_OUTPUTS.get(kind, ())
    return [n for n in b.dtype.names if n not in skip and not np.array_equal(a[n], b[n])]


FMPY_SCRIPT = """
import json, sys
import numpy as np
for name in ("cosim", "fmus", "pythonfmu"):
    try:
        __import__(name)
    except ImportError:
        pass
    else:
        raise SystemExit(f"{name} is importable here: not a bare FMPy")
from fmpy import simulate_fmu
fmu, start, stop, step, out = sys.argv[1:6]
r = simulate_fmu(fmu, start_values=json.loads(start), stop_time=float(stop),
                 step_size=float(step), output_interval=float(step))
np.save(out, r)
"""


def _project_run(path, kind):
    start, stop, step = RUNS[kind]
    return simulate_fmu(str(path), start_values=start, stop_time=stop, step_size=step,
                        output_interval=step)  # fmt: skip


@pytest.mark.parametrize("kind", list(KINDS))
def test_bare_fmpy_simulates_each_fmu_as_the_project_does(fmus, fmpy_python, kind, tmp_path):
    """simulate_fmu in a venv with only fmpy gives the project's own result, bit for bit."""
    start, stop, step = RUNS[kind]
    out = tmp_path / "bare.npy"
    _run(fmpy_python, FMPY_SCRIPT, fmus[kind], json.dumps(start), stop, step, out, cwd=tmp_path)
    bare, ours = np.load(out), _project_run(fmus[kind], kind)
    assert bare.dtype.names == ours.dtype.names and len(bare) == len(ours) > 10
    assert same_outputs(kind, bare, ours) == []
    moved = [n for n in ours.dtype.names if n != "time" and np.ptp(ours[n]) > 0
             and n not in MACHINE_OUTPUTS.get(kind, ())]  # fmt: skip
    if kind == "gain":  # a static block under a constant input: its output is k u + offset
        assert np.all(ours["y"] == -1.5 * 2.0 + 0.25)
    else:
        assert moved or kind == "px4_bridge", "the run should move something"


@pytest.mark.parametrize("kind", list(KINDS))
def test_fmu_compiles_from_its_sources_elsewhere(fmus, fmpy_python, kind, tmp_path):
    """A foreign build of sources/ — only <SourceFiles> and sources/ as include path, none of
    the project's flags — replaces the binary; bare FMPy then gets the same results: the
    sources are complete, portable C99."""
    import zipfile

    cc = shutil.which("cc") or require("gcc", "compiles the FMU from its sources")
    md = read_model_description(str(fmus[kind]))
    files = md.buildConfigurations[0].sourceFileSets[0].sourceFiles
    unpacked = tmp_path / "unpacked"
    with zipfile.ZipFile(fmus[kind]) as z:
        z.extractall(unpacked)
    binary = unpacked / "binaries" / "linux64" / f"{kind}.so"
    binary.unlink()
    sources = unpacked / "sources"
    subprocess.run([cc, "-std=c99", "-O2", "-shared", "-fPIC", f"-I{sources}", "-o", str(binary),
                    *(str(sources / f) for f in files), "-lm", "-lpthread"],
                   check=True, capture_output=True, text=True, timeout=300)  # fmt: skip
    copy = tmp_path / f"{kind}.fmu"
    with zipfile.ZipFile(copy, "w") as z:
        for path in sorted(unpacked.rglob("*")):
            if path.is_file():
                z.write(path, path.relative_to(unpacked).as_posix())
    start, stop, step = RUNS[kind]
    out = tmp_path / "compiled.npy"
    _run(fmpy_python, FMPY_SCRIPT, copy, json.dumps(start), stop, step, out, cwd=tmp_path)
    compiled, ours = np.load(out), _project_run(fmus[kind], kind)
    assert same_outputs(kind, compiled, ours) == []


# --------------------------------------------------------------------------- the quad


def _master_results(fmus, stop: float, tmp_path: Path) -> dict[str, np.ndarray]:
    """The project's master (``cosim run``, local, Jacobi) on the quad for ``stop`` s."""
    import sys

    out = tmp_path / "master"
    fmu_dir = next(iter(fmus.values())).parent
    proc = subprocess.run(
        [sys.executable, "-m", "cosim.cli", "run", "quad_cube", "--stop-time", str(stop),
         "--fmu-dir", str(fmu_dir), "--out", str(out), "--no-plots", "--no-progress"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    with open(out / "results.csv") as f:
        rows = list(csv.reader(f))
    data = np.array(rows[1:], dtype=float)
    return {name: data[:, i] for i, name in enumerate(rows[0])}


def _wiring(fmus):
    """Per component: binary kind, value references; connections as vr pairs."""
    sc = load_scenario("quad_cube")
    mds = {kind: read_model_description(str(path)) for kind, path in fmus.items()}
    comps = []
    for c in sc.components:
        md = mds[c.kind]
        by_name = {v.name: v for v in md.modelVariables}
        params = [(by_name[k].valueReference, by_name[k].type, v) for k, v in c.parameters.items()]
        comps.append({"name": c.name, "kind": c.kind, "guid": md.guid, "params": params,
                      "vr": {n: v.valueReference for n, v in by_name.items()}})  # fmt: skip
    index = {c["name"]: i for i, c in enumerate(comps)}
    links = [(index[k.source], comps[index[k.source]]["vr"][k.output], index[k.target],
              comps[index[k.target]]["vr"][k.input]) for k in sc.connections]  # fmt: skip
    assert sc.coupling == "jacobi"  # every input from the previous communication point
    return sc, comps, links


#: signals compared between the masters
SIGNALS = ["body.x", "body.y", "body.z", "body.vx", "body.qw", "body.qz", "body.p",
           "motor_1.omega", "motor_3.omega", "controller.omega_ref_2", "trajectory.x"]  # fmt: skip


LIBCOSIM_SCRIPT = """
import json, sys
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimObserver import CosimObserver
from libcosimpy.CosimSlave import CosimLocalSlave
spec = json.loads(open(sys.argv[1]).read())
step_ns = int(round(spec["step"] * 1e9))
ex = CosimExecution.from_step_size(step_ns)
index = {}
for c in spec["components"]:
    index[c["name"]] = ex.add_local_slave(CosimLocalSlave(fmu_path=c["fmu"],
                                                          instance_name=c["name"]))
    for vr, typ, value in c["params"]:
        i = index[c["name"]]
        if typ == "Real":
            ex.real_initial_value(i, vr, float(value))
        elif typ == "Integer":
            ex.integer_initial_value(i, vr, int(value))
        else:
            ex.string_initial_value(i, vr, str(value))
for a, ovr, b, ivr in spec["links"]:
    assert ex.connect_real_variables(a, ovr, b, ivr) == 0, "connect failed"
observer = CosimObserver.create_last_value()
ex.add_observer(observer)
out = {}
steps_per_sample = int(round(spec["every"] / spec["step"]))
for k in range(1, spec["samples"] + 1):
    assert ex.step(steps_per_sample), "libcosim step failed"
    row = {}
    for comp, vr in spec["signals"]:
        row[f"{comp}:{vr}"] = observer.last_real_values(index[comp], [vr])[0]
    out[str(k * steps_per_sample)] = row
json.dump(out, open(sys.argv[2], "w"))
"""


def test_libcosim_runs_the_quad_as_the_project_master_does(fmus, libcosim_python, tmp_path):
    """The quad mission under libcosim (libcosimpy's bundled libcosimc, its fixed-step
    Jacobi algorithm), the same FMUs, connections and 1 ms step: equal to the project's
    master to 1e-9 over 3 s."""
    stop, every = 3.0, 0.5  # the first 3 s of the cube mission (see docs/fmus.md for 34 s)
    ours = _master_results(fmus, stop, tmp_path)
    sc, comps, links = _wiring(fmus)
    signals = [(s.split(".")[0], s.split(".")[1]) for s in SIGNALS]
    vr = {c["name"]: c["vr"] for c in comps}
    spec = {
        "step": sc.step,
        "components": [
            {"name": c["name"], "fmu": str(fmus[c["kind"]]), "params": c["params"]} for c in comps
        ],  # fmt: skip
        "links": links,
        "every": every,
        "samples": int(round(stop / every)),
        "signals": [(comp, vr[comp][name]) for comp, name in signals],
    }
    (tmp_path / "spec.json").write_text(json.dumps(spec))
    _run(libcosim_python, LIBCOSIM_SCRIPT, tmp_path / "spec.json", tmp_path / "out.json",
         cwd=tmp_path)  # fmt: skip
    theirs = json.loads((tmp_path / "out.json").read_text())
    worst = 0.0
    for steps, row in theirs.items():
        i = int(np.flatnonzero(np.isclose(ours["time"], int(steps) * sc.step, atol=1e-9))[0])
        for comp, name in signals:
            ref = ours[f"{comp}.{name}"][i]
            got = row[f"{comp}:{vr[comp][name]}"]
            scale = max(1.0, float(np.max(np.abs(ours[f"{comp}.{name}"]))))
            worst = max(worst, abs(got - ref) / scale)
    print(f"libcosim vs the project master over {stop} s: worst relative difference {worst:.3g}")
    assert worst <= 1e-9, worst
    assert ours["body.x"][-1] > 0.05  # the quad is on its way along the cube's diagonal


def _driver_exe(tmp_path: Path, extra: list[str]) -> Path:
    from cosim import _csources

    exe = tmp_path / "fmu_driver"
    src = _csources.FMUS / "tests" / "fmu_driver.c"
    cmd = ["gcc", *_csources.CFLAGS, "-g", *extra, "-o", str(exe), str(src), "-ldl", "-lm"]
    subprocess.run(cmd, check=True, capture_output=True, text=True, timeout=300)
    return exe


def test_c_master_runs_the_quad_clean_under_valgrind(fmus, tmp_path):
    """One simulated second of the quad through the five FMU binaries, stepped by a C master
    under valgrind memcheck (ASan + UBSan without valgrind): no error, no leak, the project
    master's numbers bit for bit, and every misuse refused."""
    require("gcc", "builds the C master")
    from cosim import _csources

    if not (_csources.FMUS / "tests" / "fmu_driver.c").is_file():
        pytest.skip("the C driver is not in this installation (source checkout only)")
    stop = 1.0
    ours = _master_results(fmus, stop, tmp_path)
    sc, comps, links = _wiring(fmus)
    lines = []
    for c in comps:
        folder = Path(extract(str(fmus[c["kind"]]), unzipdir=str(tmp_path / c["name"])))
        lines.append(f"fmu {c['name']} {folder / 'binaries/linux64' / (c['kind'] + '.so')} "
                     f"{c['guid']}")  # fmt: skip
        for vr, typ, value in c["params"]:
            word = {"Real": "real", "Integer": "integer", "String": "string"}[typ]
            lines.append(f"{word} {c['name']} {vr} {value!r}".replace("'", ""))
    lines += [f"connect {comps[a]['name']} {ovr} {comps[b]['name']} {ivr}"
              for a, ovr, b, ivr in links]  # fmt: skip
    signals = [s.split(".") for s in SIGNALS]
    vr = {c["name"]: c["vr"] for c in comps}
    lines += [f"record {comp} {vr[comp][name]}" for comp, name in signals]
    lines.append(f"run {sc.step!r} {int(round(stop / sc.step))}")
    wiring = tmp_path / "quad.wiring"
    wiring.write_text("\n".join(lines) + "\n")
    if shutil.which("valgrind"):
        exe = _driver_exe(tmp_path, [])
        cmd = ["valgrind", "-q", "--error-exitcode=99", "--leak-check=full",
               "--errors-for-leak-kinds=definite,indirect", str(exe), str(wiring)]  # fmt: skip
        tool = "valgrind memcheck"
    else:
        try:
            exe = _driver_exe(tmp_path, ["-fsanitize=address,undefined",
                                         "-fno-sanitize-recover=all"])  # fmt: skip
        except subprocess.CalledProcessError as exc:
            unavailable(f"neither valgrind nor the sanitizer runtimes are available: {exc.stderr}")
        cmd = [str(exe), str(wiring)]
        tool = "ASan + UBSan"
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, f"{tool}: {run.stdout}\n{run.stderr}"
    assert run.stderr.strip() == "", f"{tool} reported: {run.stderr}"
    records = [line.split() for line in run.stdout.splitlines() if line.startswith("record ")]
    assert len(records) == len(signals)
    for (comp, name), (_, rcomp, _, value) in zip(signals, records, strict=True):
        assert rcomp == comp
        assert float(value) == ours[f"{comp}.{name}"][-1], f"{comp}.{name}"
    summary = run.stdout.strip().splitlines()[-1]
    assert summary.startswith("misuse:") and summary.endswith(" 0 failed"), run.stdout
    assert int(summary.split()[1]) >= 4 * 20


# --------------------------------------------------------------------------- reference results


@pytest.mark.filterwarnings("ignore::DeprecationWarning")  # FMPy's validator on new SciPy
def test_cross_check_folders_validate_and_reproduce(fmus, tmp_path):
    """Reference results beside each FMU in the FMI cross-check layout: FMPy's cross-check
    validator finds no problem, and simulating with the _in.csv and _ref.opt gives _ref.csv."""
    from fmpy.cross_check import validate_result
    from fmpy.cross_check.validate_vendor_repo import validate_test_fmu
    from fmpy.util import read_csv, read_ref_opt_file

    from cosim.fmus.cross_check import NO_EXPERIMENT, write_cross_check

    folders = write_cross_check(tmp_path / "cross-check", fmus)
    assert set(folders) == set(KINDS) - set(NO_EXPERIMENT)
    for kind, folder in folders.items():
        assert validate_test_fmu(str(folder)) == [], kind
        opts = read_ref_opt_file(str(folder / f"{kind}_ref.opt"))
        ref = read_csv(str(folder / f"{kind}_ref.csv"))
        inputs = folder / f"{kind}_in.csv"
        result = simulate_fmu(
            str(folder / f"{kind}.fmu"), stop_time=opts["StopTime"], step_size=opts["StepSize"],
            output_interval=opts["StepSize"], output=list(ref.dtype.names[1:]),
            input=read_csv(str(inputs)) if inputs.is_file() else None,
        )  # fmt: skip
        assert not validate_result(result, ref, opts["StartTime"], opts["StopTime"]), kind
        assert (inputs.is_file()) == (kind != "trajectory")
        moved = [n for n in ref.dtype.names[1:] if np.ptp(ref[n]) > 0]
        assert moved, kind
