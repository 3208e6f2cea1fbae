"""The FMI 3.0 co-simulation variants (fmus/fmi3/ over the same FMI 2.0 layer and models):
valid, only fmi3* exported, the FMI 2.0 FMUs' results bit for bit, the same refusals."""

from __future__ import annotations

import subprocess
import zipfile

import pytest
from conftest import session_fmus, unavailable
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu
from test_fmu_portability import RUNS, same_outputs

from cosim.fmi.cache import extracted
from cosim.fmus.build import KINDS


@pytest.fixture(scope="module")
def both():
    return session_fmus(), session_fmus(fmi_version=3)


@pytest.mark.parametrize("kind", list(KINDS))
def test_fmi3_fmu_is_valid_and_exports_only_fmi3(both, kind):
    path = both[1][kind]
    assert validate_fmu(str(path)) == []
    md = read_model_description(str(path))
    assert md.fmiVersion == "3.0" and md.coSimulation.modelIdentifier == kind
    assert md.guid == read_model_description(str(both[0][kind])).guid  # the same table
    time = [v for v in md.modelVariables if v.causality == "independent"]
    assert [v.name for v in time] == ["time"]
    with zipfile.ZipFile(path) as z:
        names = set(z.namelist())
    assert f"binaries/x86_64-linux/{kind}.so" in names
    assert {"sources/buildDescription.xml", "sources/fmi3/fmi3_functions.c"} <= names
    folder = str(extracted(path))
    nm = subprocess.run(["nm", "-D", "--defined-only", f"{folder}/binaries/x86_64-linux/{kind}.so"],
                        capture_output=True, text=True)  # fmt: skip
    if nm.returncode != 0:
        unavailable(f"nm (binutils) does not run: {nm.stderr.strip()}")
    exported = {line.split()[-1] for line in nm.stdout.splitlines() if line.strip()}
    assert exported and all(n.startswith("fmi3") for n in exported), exported
    assert {"fmi3InstantiateCoSimulation", "fmi3DoStep", "fmi3GetFloat64"} <= exported


@pytest.mark.parametrize("kind", list(KINDS))
def test_fmi3_results_are_the_fmi2_results(both, kind):
    start, stop, step = RUNS[kind]
    runs = [simulate_fmu(str(paths[kind]), start_values=start, stop_time=stop, step_size=step,
                         output_interval=step) for paths in both]  # fmt: skip
    assert runs[0].dtype.names == runs[1].dtype.names
    assert same_outputs(kind, runs[0], runs[1]) == []


def test_fmi3_refusals_name_the_reason(both):
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi3 import FMU3Slave

    path = both[1]["bldc_motor"]
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    log = []

    def logger(env, status, category, message):
        log.append((status, (message or b"").decode()))

    fmu = FMU3Slave(guid=md.guid, unzipDirectory=str(extracted(path)),
                    modelIdentifier="bldc_motor", instanceName="m")  # fmt: skip
    fmu.instantiate(loggingOn=True, logMessage=logger)
    fmu.enterInitializationMode(startTime=0.0)
    fmu.exitInitializationMode()
    fmu.doStep(0.0, 1e-3)
    assert fmu.getFloat64([vr["time"]]) == [1e-3]
    with pytest.raises(FMICallException):
        fmu.setFloat64([vr["time"]], [5.0])
    assert "time (value reference" in log[-1][1] and log[-1][0] == 3
    fmu.reset()
    fmu.enterInitializationMode(startTime=0.0)
    fmu.exitInitializationMode()
    with pytest.raises(FMICallException):
        fmu.setFloat64([vr["L_e"]], [1e-5])
    assert "fixed parameter" in log[-1][1]
    fmu.reset()
    with pytest.raises(FMICallException):
        fmu.enterEventMode()
    assert "no event mode" in log[-1][1]
    fmu.freeInstance()


def test_fmi3_fmu_state_replays(both):
    from fmpy.fmi3 import FMU3Slave

    path = both[1]["trajectory"]
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU3Slave(guid=md.guid, unzipDirectory=str(extracted(path)),
                    modelIdentifier="trajectory", instanceName="t")  # fmt: skip
    fmu.instantiate()
    fmu.setString([vr["mission"]], ["cube"])
    fmu.enterInitializationMode(startTime=0.0)
    fmu.exitInitializationMode()
    t = 0.0
    for _ in range(50):
        fmu.doStep(t, 0.1)
        t += 0.1
    state = fmu.getFMUState()
    t0 = t
    first = []
    for _ in range(20):
        fmu.doStep(t, 0.1)
        t += 0.1
        first.append(fmu.getFloat64([vr["x"], vr["vpsi"]]))
    fmu.setFMUState(state)
    t = t0
    again = []
    for _ in range(20):
        fmu.doStep(t, 0.1)
        t += 0.1
        again.append(fmu.getFloat64([vr["x"], vr["vpsi"]]))
    fmu.freeFMUState(state)
    fmu.terminate()
    fmu.freeInstance()
    assert first == again and first[0] != first[-1]
