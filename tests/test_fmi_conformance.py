"""FMI 2.0 conformance of every native FMU kind, through raw FMI calls (tests/fmi_raw.py).

What the standard asks of a co-simulation FMU and this module checks for each kind:
- the state machine (FMI 2.0, 4.2.4): a call outside the states that allow it is refused with
  fmi2Error and a message naming the state; one allowed there is not refused for its state;
- stopTime (2.1.6): a step whose end lies beyond a defined stopTime is an error, allowing for
  the rounding of k steps of h; undefined after fmi2Reset;
- capability flags: canGetAndSetFMUstate is what the binary does (false for px4_bridge, whose
  connection to PX4 cannot be rewound); fmi2GetFMUstate works in the error state (diagnosis);
- memory (2.1.5): everything comes from the host's allocateMemory and goes back through its
  freeMemory, FMU states included: fmi2FreeInstance frees the states the host did not free; an
  FMU state belongs to its instance; running out of memory at any allocation of
  fmi2GetFMUstate or fmi2SetFMUstate is an error that leaves the instance and the states as
  they were (no leak, no double free) -- checked with a counting, failing allocator here and
  under valgrind by a C host (fmus/tests/fmi_oom.c);
- the logger is called for every status other than fmi2OK (fmi2Discard included);
- ``<ModelStructure><Outputs>`` says ``dependencies=""``: no output changes when an input is
  set, only in fmi2DoStep (the kinds with model exchange list their ME dependencies there,
  states and inputs; in co-simulation their outputs too change only in fmi2DoStep).
The FMI 3.0 front end (fmus/fmi3/) shares the layer; its stopTime, capability flags and
ModelStructure are checked here too.
"""

from __future__ import annotations

import ctypes
import math
import os
import subprocess
import zipfile
from xml.etree import ElementTree

import pytest
from conftest import require, session_fmus
from fmi_raw import DISCARD, ERROR, OK, RawFmu
from fmpy import extract, instantiate_fmu, read_model_description
from fmpy.fmi1 import FMICallException

from cosim import _csources
from cosim.fmus.build import KINDS
from cosim.fmus.model_description import me_interface, variables

H = 1e-3  # the communication step of these checks, s
#: parameters that let each kind initialise on its own (px4_bridge: a free port, and a short
#: wait when a step would ask PX4, which is not there)
PARAMS: dict[str, dict] = {
    "px4_bridge": {"integer": {"port": 0}, "real": {"connect_timeout": 0.2}},
    "trajectory": {"string": {"mission": "cube"}},  # a plan the FMU allocates and states copy
    "controller": {"string": {"layout": "quad_x"}},
    # a table the FMU allocates (a file: the C host of the out-of-memory cases reads
    # parameters without blanks)
    "table": {"string": {"file": str(_csources.FMUS / "table" / "example.csv")}},
}
#: kinds whose FMU state can be restored (the capability flag of their C table)
STATEFUL = [k for k in KINDS if k != "px4_bridge"]
#: kinds that step without a peer process
STEPPING = [k for k in KINDS if k != "px4_bridge"]


@pytest.fixture(scope="module")
def built():
    return session_fmus(), session_fmus(fmi_version=3)


@pytest.fixture
def raw(built, request):
    """A RawFmu of the kind the test is parametrised with; at the end every allocation is back
    and nothing was freed twice."""
    fmu = RawFmu(built[0][request.param])
    fmu.kind = request.param
    yield fmu
    assert not fmu.bad_frees, f"{len(fmu.bad_frees)} invalid or double frees"
    assert not fmu.live, f"{len(fmu.live)} allocations not freed"


def kinds(names):
    return pytest.mark.parametrize("raw", names, indirect=True)


def checked(fmu: RawFmu, status: int) -> int:
    """``status``, after checking the logger was called when it is not fmi2OK."""
    if status != OK:
        assert fmu.log, f"status {status} without a log message"
        assert fmu.log[-1][0] == status, fmu.log[-1]
    return status


def set_values(fmu: RawFmu, c, kind: str) -> None:
    for name, value in PARAMS.get(kind, {}).get("real", {}).items():
        assert fmu.set_real(c, [name], [value]) == OK, fmu.last()
    for name, value in PARAMS.get(kind, {}).get("integer", {}).items():
        vr, n = fmu.refs([name])
        assert fmu.fmi2SetInteger(c, vr, n, (ctypes.c_int * 1)(value)) == OK, fmu.last()
    for name, value in PARAMS.get(kind, {}).get("string", {}).items():
        vr, n = fmu.refs([name])
        assert fmu.fmi2SetString(c, vr, n, (ctypes.c_char_p * 1)(value.encode())) == OK
        fmu.log.clear()


def setup(fmu: RawFmu, c, stop: float | None = None) -> int:
    return fmu.fmi2SetupExperiment(c, 0, 0.0, 0.0, int(stop is not None), stop or 0.0)


def initialized(fmu: RawFmu, name: str = "raw", stop: float | None = None):
    """An instance of the fixture's kind in stepComplete at t = 0 (stopTime ``stop``)."""
    c = fmu.instantiate(name)
    assert c, fmu.log
    assert setup(fmu, c, stop) == OK, fmu.last()
    assert fmu.fmi2EnterInitializationMode(c) == OK
    set_values(fmu, c, fmu.kind)
    assert fmu.fmi2ExitInitializationMode(c) == OK, fmu.last()
    return c


def outputs(fmu: RawFmu) -> list[str]:
    return [v.name for v in fmu.md.modelVariables
            if v.causality == "output" and v.type == "Real"]  # fmt: skip


def real_outputs(fmu: RawFmu, c) -> list[float]:
    status, values = fmu.get_real(c, outputs(fmu))
    assert status == OK, fmu.last()
    return values


def state_ptr(value=None):
    return ctypes.c_void_p(value)


# ------------------------------------------------------------------ the state machine

#: FMI 2.0 co-simulation (4.2.4): the states in which each call is allowed (stepInProgress,
#: stepCanceled: never entered by these FMUs, whose fmi2DoStep returns when the step is done)
ALLOWED = {
    "fmi2SetDebugLogging": {"instantiated", "initializationMode", "stepComplete", "terminated",
                            "error"},
    "fmi2SetupExperiment": {"instantiated"},
    "fmi2EnterInitializationMode": {"instantiated"},
    "fmi2ExitInitializationMode": {"initializationMode"},
    "fmi2Terminate": {"stepComplete"},
    "fmi2GetReal": {"initializationMode", "stepComplete", "terminated", "error"},
    "fmi2SetReal": {"instantiated", "initializationMode", "stepComplete"},
    "fmi2GetFMUstate": {"instantiated", "initializationMode", "stepComplete", "terminated",
                        "error"},
    "fmi2SetFMUstate": {"instantiated", "initializationMode", "stepComplete", "terminated",
                        "error"},
    "fmi2DoStep": {"stepComplete"},
    "fmi2GetBooleanStatus": {"stepComplete", "terminated"},
    "fmi2SetRealInputDerivatives": {"instantiated", "initializationMode", "stepComplete"},
    "fmi2Reset": {"instantiated", "initializationMode", "stepComplete", "terminated", "error"},
}  # fmt: skip
STATES = ["instantiated", "initializationMode", "stepComplete", "terminated", "error"]


def in_state(fmu: RawFmu, state: str):
    c = fmu.instantiate()
    assert c, fmu.log
    if state == "error":
        assert fmu.fmi2DoStep(c, 0.0, H, 1) == ERROR
        return c
    if state == "instantiated":
        return c
    assert setup(fmu, c) == OK and fmu.fmi2EnterInitializationMode(c) == OK
    set_values(fmu, c, fmu.kind)
    if state == "initializationMode":
        return c
    assert fmu.fmi2ExitInitializationMode(c) == OK, fmu.last()
    if state == "terminated":
        assert fmu.fmi2Terminate(c) == OK
    return c


def call(fmu: RawFmu, c, fn: str, held: list) -> int:
    """``fn`` with valid arguments for an instance of ``fmu``'s kind."""
    out = outputs(fmu)[0]
    real_in = [v.name for v in fmu.md.modelVariables
               if v.causality == "input" and v.type == "Real"]  # fmt: skip
    if fn in ("fmi2SetupExperiment",):
        return setup(fmu, c)
    if fn in ("fmi2EnterInitializationMode", "fmi2ExitInitializationMode", "fmi2Terminate",
              "fmi2Reset"):  # fmt: skip
        return getattr(fmu, fn)(c)
    if fn == "fmi2SetDebugLogging":
        return fmu.fmi2SetDebugLogging(c, 1, 0, None)
    if fn == "fmi2GetReal":
        return fmu.get_real(c, [out])[0]
    if fn == "fmi2SetReal":
        return fmu.set_real(c, real_in[:1], [0.0]) if real_in else fmu.set_real(c, [], [])
    if fn == "fmi2GetFMUstate":
        state = state_ptr()
        status = fmu.fmi2GetFMUstate(c, ctypes.byref(state))
        held.append(state)
        return status
    if fn == "fmi2SetFMUstate":
        return fmu.fmi2SetFMUstate(c, held[0])
    if fn == "fmi2DoStep":
        return fmu.fmi2DoStep(c, 0.0, H, 1)
    if fn == "fmi2GetBooleanStatus":
        return fmu.fmi2GetBooleanStatus(c, 3, ctypes.byref(ctypes.c_int()))  # fmi2Terminated
    if fn == "fmi2SetRealInputDerivatives":
        return fmu.fmi2SetRealInputDerivatives(c, None, 0, None, None)
    raise AssertionError(fn)


@kinds(STATEFUL)
@pytest.mark.parametrize("fn", list(ALLOWED))
def test_state_machine_table(raw, fn):
    """Every call in every state: refused saying "not allowed in state S" exactly where the
    FMI 2.0 table does not allow it; every non-OK status logged."""
    for state in STATES:
        held: list = []
        c = in_state(raw, state)
        if fn == "fmi2SetFMUstate":  # a state of this instance, taken in this state
            held.append(state_ptr())
            assert raw.fmi2GetFMUstate(c, ctypes.byref(held[0])) == OK, (state, raw.last())
        raw.log.clear()
        status = checked(raw, call(raw, c, fn, held))
        refusal = status == ERROR and "not allowed in state" in raw.last()
        if state in ALLOWED[fn]:
            assert not refusal, f"{fn} refused in {state}: {raw.last()}"
            if fn == "fmi2SetRealInputDerivatives":  # unsupported, says so
                assert status == ERROR and "not supported" in raw.last(), raw.last()
            else:
                assert status == OK, f"{fn} in {state}: {raw.last()}"
        else:
            assert refusal and f"state {state}" in raw.last(), (fn, state, status, raw.log)
        for s in held:
            if s.value:
                assert raw.fmi2FreeFMUstate(c, ctypes.byref(s)) == OK, raw.last()
        raw.fmi2FreeInstance(c)


# ------------------------------------------------------------------ stopTime


@kinds(list(KINDS))
def test_a_step_beyond_stop_time_is_an_error(raw):
    """FMI 2.0, 2.1.6: with stopTimeDefined the FMU must not compute past stopTime; the step
    that would end beyond it is refused before the model steps (px4_bridge: before it waits
    for PX4)."""
    c = initialized(raw, stop=0.01)
    raw.log.clear()
    status = checked(raw, raw.fmi2DoStep(c, 0.0, 0.011, 1))
    assert status == ERROR and "stopTime" in raw.last() and "0.01" in raw.last(), raw.log
    raw.fmi2FreeInstance(c)


@kinds(STEPPING)
def test_stop_time_allows_the_rounding_of_k_steps(raw):
    """Ten steps of 1 ms reach 0.010000000000000002 > 0.01 (rounding): allowed; the next one,
    and a step from there of half a step, are refused; fmi2Reset forgets stopTime."""
    c = initialized(raw, stop=0.01)
    t = 0.0
    for _ in range(10):
        assert raw.fmi2DoStep(c, t, H, 1) == OK, raw.last()
        t += H
    assert t > 0.01  # the rounding the check must allow for
    assert checked(raw, raw.fmi2DoStep(c, t, H, 1)) == ERROR and "stopTime" in raw.last()
    assert raw.fmi2Reset(c) == OK
    assert setup(raw, c) == OK  # stopTime undefined now
    assert raw.fmi2EnterInitializationMode(c) == OK
    set_values(raw, c, raw.kind)
    assert raw.fmi2ExitInitializationMode(c) == OK
    assert raw.fmi2DoStep(c, 0.0, 0.5, 1) == OK, raw.last()
    raw.fmi2FreeInstance(c)
    c = initialized(raw, stop=0.01)
    assert checked(raw, raw.fmi2DoStep(c, 0.0, 0.0105, 1)) == ERROR  # beyond: not rounding
    raw.fmi2FreeInstance(c)


def test_fmi3_step_beyond_stop_time_is_an_error(built, tmp_path):
    """The same rule through fmi3EnterInitializationMode(stopTimeDefined)."""
    path = built[1]["gain"]
    folder = extract(str(path), unzipdir=str(tmp_path / "fmu"))
    fmu = instantiate_fmu(folder, read_model_description(str(path)))
    try:
        fmu.enterInitializationMode(startTime=0.0, stopTime=0.01)
        fmu.exitInitializationMode()
        t = 0.0
        for _ in range(10):
            fmu.doStep(currentCommunicationPoint=t, communicationStepSize=H)
            t += H
        with pytest.raises(FMICallException):
            fmu.doStep(currentCommunicationPoint=t, communicationStepSize=H)
        fmu.reset()
        fmu.enterInitializationMode(startTime=0.0)
        fmu.exitInitializationMode()
        fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.5)
    finally:
        fmu.freeInstance()


def test_fmi3_state_from_initialization_mode_restores_there(built, tmp_path):
    """fmi3SetFMUState of a state taken in initialization mode leaves the instance there (it
    used to ask the FMI 2.0 layer for the last successful time, a call refused in that state,
    which put the instance in the error state); ``time`` follows the restored state."""
    path = built[1]["gain"]
    md = read_model_description(str(path))
    time_vr = next(v.valueReference for v in md.modelVariables if v.name == "time")
    fmu = instantiate_fmu(extract(str(path), unzipdir=str(tmp_path / "fmu")), md)
    try:
        fmu.enterInitializationMode(startTime=0.25)
        early = fmu.getFMUState()
        fmu.exitInitializationMode()
        fmu.doStep(currentCommunicationPoint=0.25, communicationStepSize=0.5)
        assert fmu.getFloat64([time_vr]) == [0.75]
        fmu.setFMUState(early)
        assert fmu.getFloat64([time_vr]) == [0.25]
        fmu.exitInitializationMode()
        fmu.doStep(currentCommunicationPoint=0.25, communicationStepSize=0.5)
        fmu.freeFMUState(early)
    finally:
        fmu.freeInstance()


def test_fmi3_states_belong_to_their_instance(built, tmp_path):
    """The FMI 3.0 front end over the same layer: a state of instance a is refused by b, and
    freeing a with its state not freed leaves b running."""
    path = built[1]["bldc_motor"]
    md = read_model_description(str(path))
    folder = extract(str(path), unzipdir=str(tmp_path / "fmu"))
    a = instantiate_fmu(folder, md)
    b = instantiate_fmu(folder, md)
    try:
        for fmu in (a, b):
            fmu.enterInitializationMode(startTime=0.0)
            fmu.exitInitializationMode()
        state = a.getFMUState()
        with pytest.raises(FMICallException):
            b.setFMUState(state)
        with pytest.raises(FMICallException):
            b.freeFMUState(state)
        b.reset()
        a.freeInstance()
        a = None
        b.enterInitializationMode(startTime=0.0)
        b.exitInitializationMode()
        b.doStep(currentCommunicationPoint=0.0, communicationStepSize=H)
    finally:
        for fmu in (a, b):
            if fmu is not None:
                fmu.freeInstance()


# ------------------------------------------------------------------ capability flags


@pytest.mark.parametrize("kind", list(KINDS))
def test_can_get_and_set_fmu_state_is_what_the_binary_does(built, kind):
    """canGetAndSetFMUstate (FMI 2.0) and canGetAndSetFMUState (FMI 3.0) come from the model's
    C table: true where a restored state steps on exactly (tests/test_fmus.py), false for
    px4_bridge, whose binary refuses fmi2GetFMUstate saying why."""
    expected = kind in STATEFUL
    for path in built:
        assert read_model_description(str(path[kind])).coSimulation.canGetAndSetFMUstate is \
            expected  # fmt: skip
    fmu = RawFmu(built[0][kind])
    fmu.kind = kind
    c = initialized(fmu)
    state = state_ptr()
    status = checked(fmu, fmu.fmi2GetFMUstate(c, ctypes.byref(state)))
    if expected:
        assert status == OK and state.value
        assert fmu.fmi2SetFMUstate(c, state) == OK, fmu.last()
        assert fmu.fmi2FreeFMUstate(c, ctypes.byref(state)) == OK
    else:
        assert status == ERROR and "canGetAndSetFMUstate is false" in fmu.last(), fmu.log
        assert not state.value
    fmu.fmi2FreeInstance(c)
    assert not fmu.live and not fmu.bad_frees


@kinds(STATEFUL)
def test_get_fmu_state_in_the_error_state(raw):
    """FMI 2.0 allows fmi2GetFMUstate in the error state (to look at what went wrong); the
    state it gives restores the error state, and a state from before the error leads out."""
    c = initialized(raw)
    good = state_ptr()
    assert raw.fmi2GetFMUstate(c, ctypes.byref(good)) == OK
    assert raw.fmi2DoStep(c, 1.0, H, 1) == ERROR  # the wrong time: the error state
    bad = state_ptr()
    assert checked(raw, raw.fmi2GetFMUstate(c, ctypes.byref(bad))) == OK, raw.last()
    assert raw.fmi2SetFMUstate(c, good) == OK
    assert raw.fmi2DoStep(c, 0.0, H, 1) == OK, raw.last()
    assert raw.fmi2SetFMUstate(c, bad) == OK
    assert raw.fmi2DoStep(c, 0.0, H, 1) == ERROR and "state error" in raw.last()
    for s in (good, bad):
        assert raw.fmi2FreeFMUstate(c, ctypes.byref(s)) == OK
    raw.fmi2FreeInstance(c)


# ------------------------------------------------------------------ FMU states and memory


@kinds(STATEFUL)
def test_fmu_states_belong_to_their_instance_and_die_with_it(raw):
    """A state of instance a is not one of b (refused by b's Set and Free, b unchanged);
    fmi2FreeInstance(a) frees a's states the host did not free (FMI 2.0, 2.1.5: the FMU
    releases all memory it allocated)."""
    a, b = initialized(raw, "a"), initialized(raw, "b")
    assert raw.fmi2DoStep(b, 0.0, H, 1) == OK
    before = real_outputs(raw, b)
    states = [state_ptr() for _ in range(3)]
    for s in states:
        assert raw.fmi2GetFMUstate(a, ctypes.byref(s)) == OK
    raw.log.clear()
    assert checked(raw, raw.fmi2SetFMUstate(b, states[0])) == ERROR
    assert "not an FMU state of this instance" in raw.last(), raw.log
    assert checked(raw, raw.fmi2FreeFMUstate(b, ctypes.byref(states[1]))) == ERROR
    assert states[1].value  # not freed, not cleared
    assert raw.fmi2Reset(b) == OK
    raw.fmi2FreeInstance(a)  # with its three states
    assert raw.fmi2SetupExperiment(b, 0, 0.0, 0.0, 0, 0.0) == OK
    assert raw.fmi2EnterInitializationMode(b) == OK
    set_values(raw, b, raw.kind)
    assert raw.fmi2ExitInitializationMode(b) == OK
    assert raw.fmi2DoStep(b, 0.0, H, 1) == OK
    assert real_outputs(raw, b) == before
    raw.fmi2FreeInstance(b)
    # the raw fixture's teardown: nothing of a or b is left allocated, nothing freed twice


def _steps(raw: RawFmu, c, t: float, n: int) -> float:
    for _ in range(n):
        assert raw.fmi2DoStep(c, t, H, 1) == OK, raw.last()
        t += H
    return t


@kinds(STATEFUL)
def test_out_of_memory_at_every_allocation_of_get_fmu_state(raw):
    """The k-th allocation of fmi2GetFMUstate fails, for every k: fmi2Error with a message,
    nothing leaked, nothing freed twice; a state given to be updated keeps its old contents."""
    c = initialized(raw)
    t = _steps(raw, c, 0.0, 3)
    probe = state_ptr()
    raw.arm(None)
    assert raw.fmi2GetFMUstate(c, ctypes.byref(probe)) == OK
    n_new = raw.attempts
    raw.arm(None)
    assert raw.fmi2GetFMUstate(c, ctypes.byref(probe)) == OK  # update in place
    n_update = raw.attempts
    assert n_new >= 3  # the state, its string table, its model struct
    at_3 = real_outputs(raw, c)
    t = _steps(raw, c, t, 2)
    for k in range(1, n_new + 1):
        live = dict(raw.live)
        fresh = state_ptr()
        raw.arm(k)
        status = checked(raw, raw.fmi2GetFMUstate(c, ctypes.byref(fresh)))
        raw.arm(None)
        assert status == ERROR and "out of memory" in raw.last(), (k, raw.log[-2:])
        assert not fresh.value and raw.live == live, f"allocation {k}: leaked"
        assert raw.fmi2SetFMUstate(c, probe) == OK  # out of the error state
        t = _steps(raw, c, t - 2 * H, 2)
    for k in range(1, n_update + 1):
        raw.arm(k)
        status = checked(raw, raw.fmi2GetFMUstate(c, ctypes.byref(probe)))
        raw.arm(None)
        assert status == ERROR, k
        assert raw.fmi2SetFMUstate(c, probe) == OK  # still the state at t = 3 ms
        assert real_outputs(raw, c) == at_3, f"allocation {k}: the old state was damaged"
    assert raw.fmi2FreeFMUstate(c, ctypes.byref(probe)) == OK
    raw.fmi2FreeInstance(c)


@kinds(STATEFUL)
def test_out_of_memory_at_every_allocation_of_set_fmu_state(raw):
    """The k-th allocation of fmi2SetFMUstate fails, for every k: fmi2Error with a message, the
    instance as it was (its values, still steppable after a successful restore), nothing
    leaked, nothing freed twice (the double free an audit found: strings freed, then freed
    again on the error path)."""
    c = initialized(raw)
    t = _steps(raw, c, 0.0, 3)
    state = state_ptr()
    assert raw.fmi2GetFMUstate(c, ctypes.byref(state)) == OK
    at_3 = real_outputs(raw, c)
    t = _steps(raw, c, t, 2)
    at_5 = real_outputs(raw, c)
    raw.arm(None)
    assert raw.fmi2SetFMUstate(c, state) == OK
    n_set = raw.attempts
    if any(r["type"] == "String" and r["choices"] is None for r in variables(raw.kind)):
        assert n_set >= 1  # the copies of the strings
    _steps(raw, c, 3 * H, 2)
    for k in range(1, n_set + 1):
        raw.arm(k)
        status = checked(raw, raw.fmi2SetFMUstate(c, state))
        raw.arm(None)
        assert status == ERROR and "out of memory" in raw.last(), (k, raw.log[-2:])
        assert not raw.bad_frees, f"allocation {k}: freed twice"
        assert real_outputs(raw, c) == at_5, f"allocation {k}: the instance changed"
        assert raw.fmi2SetFMUstate(c, state) == OK, raw.last()
        assert real_outputs(raw, c) == at_3
        _steps(raw, c, 3 * H, 2)
        assert real_outputs(raw, c) == at_5
    assert raw.fmi2FreeFMUstate(c, ctypes.byref(state)) == OK
    raw.fmi2FreeInstance(c)


def _oom_host(tmp_path):
    """fmus/tests/fmi_oom.c, compiled with the project's flags."""
    exe = tmp_path / "fmi_oom"
    src = _csources.FMUS / "tests" / "fmi_oom.c"
    cmd = ["gcc", *_csources.CFLAGS, "-g", "-o", str(exe), str(src), "-ldl", "-lm"]
    subprocess.run(cmd, check=True, capture_output=True, text=True, timeout=300)
    return exe


@pytest.mark.parametrize("kind", STATEFUL)
def test_out_of_memory_under_valgrind(built, kind, tmp_path):
    """The C host fmus/tests/fmi_oom.c fails every allocation of fmi2GetFMUstate (new and
    updated state) and fmi2SetFMUstate in turn, under valgrind memcheck: no invalid read,
    write or free, no leak, every failure fmi2Error with a logged message."""
    valgrind = require("valgrind", "valgrind runs the out-of-memory cases")
    gcc = require("gcc", "gcc compiles the C host of the out-of-memory cases")
    assert valgrind and gcc
    folder = extract(str(built[0][kind]), unzipdir=str(tmp_path / kind))
    md = read_model_description(str(built[0][kind]))
    binary = os.path.join(folder, "binaries", "linux64", f"{kind}.so")
    args = [binary, md.guid]
    vr = {v.name: v.valueReference for v in md.modelVariables}
    for typ, values in PARAMS.get(kind, {}).items():
        args += [f"{typ}:{vr[name]}={value}" for name, value in values.items()]
    exe = _oom_host(tmp_path)
    run = subprocess.run(
        [valgrind, "-q", "--error-exitcode=99", "--leak-check=full",
         "--errors-for-leak-kinds=definite,indirect", str(exe), *args],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert run.returncode == 0, f"valgrind: {run.stdout}\n{run.stderr}"
    assert run.stderr.strip() == "", run.stderr
    counts, summary = run.stdout.strip().splitlines()[-2:]
    _, _, n_new, _, n_update, _, n_set = counts.split()
    assert summary == f"oom: {2 * (int(n_new) + int(n_update) + int(n_set)) + 1} checks, 0 failed"
    assert int(n_new) >= 3, run.stdout  # the state, its string table, its model struct


# ------------------------------------------------------------------ logging


@kinds(["gain", "bldc_motor"])
def test_every_status_other_than_ok_is_logged(raw):
    """fmi2Discard too (FMI 2.0, 2.1.3: the logger is called whenever a status other than OK
    is returned): the status queries this FMU cannot answer."""
    c = initialized(raw)
    raw.log.clear()
    assert checked(raw, raw.fmi2GetStatus(c, 0, ctypes.byref(ctypes.c_int()))) == DISCARD
    assert "fmi2GetStatus" in raw.last()
    assert checked(raw, raw.fmi2GetIntegerStatus(c, 0, ctypes.byref(ctypes.c_int()))) == DISCARD
    assert checked(raw, raw.fmi2GetStringStatus(c, 2, ctypes.byref(ctypes.c_char_p()))) \
        == DISCARD  # fmt: skip
    assert checked(raw, raw.fmi2GetRealStatus(c, 0, ctypes.byref(ctypes.c_double()))) == DISCARD
    assert checked(raw, raw.fmi2GetBooleanStatus(c, 0, ctypes.byref(ctypes.c_int()))) == DISCARD
    assert all(status == DISCARD and category == "logStatusDiscard"
               for status, category, _ in raw.log), raw.log  # fmt: skip
    time = ctypes.c_double()
    assert raw.fmi2GetRealStatus(c, 2, ctypes.byref(time)) == OK and time.value == 0.0
    raw.fmi2FreeInstance(c)


# ------------------------------------------------------------------ ModelStructure


def _structure(path, version: int):
    with zipfile.ZipFile(path) as z:
        root = ElementTree.fromstring(z.read("modelDescription.xml"))
    return root.findall("ModelStructure/Outputs/Unknown" if version == 2
                        else "ModelStructure/Output")  # fmt: skip


@pytest.mark.parametrize("kind", list(KINDS))
def test_outputs_depend_on_no_input_directly(built, kind):
    """Every output is listed with dependencies="" (FMI 2.0 and 3.0) -- or, for a kind with
    model exchange, with its ME dependencies: only states and inputs --, and in co-simulation
    that is true: in stepComplete, setting every input to another value changes no output
    until fmi2DoStep."""
    me = me_interface(kind)
    for version, path in ((2, built[0][kind]), (3, built[1][kind])):
        listed = _structure(path, version)
        assert listed, kind
        if me is None:
            assert all(u.get("dependencies") == "" for u in listed), (version, kind)
            continue
        rows = variables(kind)
        known = set(me["states"]) | {i for i, r in enumerate(rows) if r["causality"] == "input"}
        ref = (lambda d: d - 1) if version == 2 else (lambda d: d)  # index / value reference
        for u in listed:
            assert {ref(int(d)) for d in u.get("dependencies").split()} <= known, (version, u)
    fmu = RawFmu(built[0][kind])
    fmu.kind = kind
    c = initialized(fmu)
    before = real_outputs(fmu, c)
    inputs = [v.name for v in fmu.md.modelVariables if v.causality == "input" and v.type == "Real"]
    if inputs:
        status, values = fmu.get_real(c, inputs)
        assert status == OK
        assert fmu.set_real(c, inputs, [v + 1.5 for v in values]) == OK, fmu.last()
    after = real_outputs(fmu, c)
    assert all(math.isnan(a) and math.isnan(b) or a == b for a, b in zip(before, after,
                                                                     strict=True))
    fmu.fmi2FreeInstance(c)

