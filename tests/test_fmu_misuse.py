"""Misuse of the native FMUs: every wrong call returns fmi2Error with a logged message naming
the function and the reason, nothing crashes, and the instance recovers through fmi2Reset
(FMI 2.0 state machine, fmus/fmi2/fmi2_functions.c). Memory comes only from the callbacks and
all of it is given back."""

from __future__ import annotations

import ctypes
import math

import pytest
from conftest import session_fmus
from fmi_raw import ERROR, FATAL, MODEL_EXCHANGE, OK, RawFmu


@pytest.fixture(scope="module")
def fmus():
    return session_fmus()


@pytest.fixture
def bldc(fmus):
    raw = RawFmu(fmus["bldc_motor"])
    yield raw
    assert not raw.live, f"{len(raw.live)} allocations not freed"
    assert not raw.bad_frees, f"{len(raw.bad_frees)} invalid or double frees"


def refused(raw: RawFmu, status: int, *words: str) -> None:
    assert status == ERROR, (status, raw.log[-3:])
    message = raw.last()
    assert all(w in message for w in words), message
    assert raw.log[-1][1] == "logStatusError"


def test_calls_out_of_order_are_refused(bldc):
    c = bldc.instantiate()
    status = bldc.fmi2DoStep(c, 0.0, 1e-3, 1)
    refused(bldc, status, "fmi2DoStep", "not allowed in state instantiated")
    assert bldc.fmi2Reset(c) == OK
    refused(bldc, bldc.get_real(c, ["omega"])[0], "fmi2GetReal", "instantiated")
    assert bldc.fmi2Reset(c) == OK
    refused(bldc, bldc.fmi2ExitInitializationMode(c), "fmi2ExitInitializationMode")
    assert bldc.fmi2Reset(c) == OK
    refused(bldc, bldc.fmi2Terminate(c), "fmi2Terminate")
    bldc.fmi2FreeInstance(c)


def test_error_state_until_reset_then_a_normal_run(bldc):
    c = bldc.instantiate()
    refused(bldc, bldc.fmi2DoStep(c, 0.0, 1e-3, 1), "fmi2DoStep")
    # in the error state only reset, free, FMU states and reads (for diagnosis) are allowed
    refused(bldc, bldc.fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0), "state error")
    assert bldc.fmi2Reset(c) == OK
    assert bldc.fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0) == OK
    assert bldc.fmi2EnterInitializationMode(c) == OK
    assert bldc.set_real(c, ["omega0", "omega_ref"], [300.0, 300.0]) == OK
    assert bldc.fmi2ExitInitializationMode(c) == OK
    for k in range(10):
        assert bldc.fmi2DoStep(c, k * 1e-3, 1e-3, 1) == OK
    status, (omega,) = bldc.get_real(c, ["omega"])
    assert status == OK and abs(omega - 300.0) < 1.0  # the ESC holds the speed
    assert bldc.fmi2Terminate(c) == OK
    refused(bldc, bldc.fmi2Terminate(c), "fmi2Terminate", "terminated")  # terminate twice
    bldc.fmi2FreeInstance(c)


def test_unknown_value_reference_and_wrong_type(bldc):
    c = bldc.initialized()
    n = len(bldc.md.modelVariables)
    refused(bldc, bldc.get_real(c, [n + 10])[0], "unknown value reference", str(n + 10))
    assert bldc.fmi2Reset(c) == OK
    c2 = bldc.initialized("second")
    vr, _ = bldc.refs(["mode"])
    out = (ctypes.c_double * 1)()
    refused(bldc, bldc.fmi2GetReal(c2, vr, 1, out), "mode", "Integer variable, not a Real")
    bldc.fmi2FreeInstance(c2)
    bldc.fmi2FreeInstance(c)


def test_null_arguments(bldc):
    c = bldc.initialized()
    refused(bldc, bldc.fmi2GetReal(c, None, 2, None), "must not be NULL")
    bldc.fmi2FreeInstance(c)
    assert bldc.fmi2DoStep(None, 0.0, 1e-3, 1) == ERROR  # no instance: nothing to log to
    bldc.fmi2FreeInstance(None)


@pytest.mark.parametrize(
    "names, values, words",
    [
        (["omega"], [1.0], ["omega", "is an output, calculated by the FMU"]),
        (["L_e"], [4e-5], ["L_e", "fixed parameter", "before fmi2ExitInitializationMode"]),
        (["omega_ref", "voltage"], [100.0, math.nan], ["input voltage", "finite", "nan"]),
        (["omega_ref"], [math.inf], ["input omega_ref must be a finite number, got inf"]),
    ],
)
def test_set_real_refused_after_initialization(bldc, names, values, words):
    c = bldc.initialized()
    before = bldc.get_real(c, ["omega_ref"])[1]
    refused(bldc, bldc.set_real(c, names, values), "fmi2SetReal", *words)
    assert bldc.get_real(c, ["omega_ref"])[1] == before  # nothing was written
    bldc.fmi2FreeInstance(c)


def test_set_constant_and_bad_choice(fmus):
    traj = RawFmu(fmus["trajectory"])
    c = traj.initialized()
    vr, _ = traj.refs(["plan_format"])
    refused(traj, traj.fmi2SetInteger(c, vr, 1, (ctypes.c_int * 1)(2)), "plan_format", "constant")
    traj.fmi2FreeInstance(c)
    body = RawFmu(fmus["multirotor_body"])
    c = body.instantiate()
    vr, _ = body.refs(["layout"])
    bad = (ctypes.c_char_p * 1)(b"octo")
    refused(body, body.fmi2SetString(c, vr, 1, bad), "layout must be one of quad_x,hexa_x", "octo")
    assert body.fmi2Reset(c) == OK
    refused(body, body.fmi2SetString(c, vr, 1, (ctypes.c_char_p * 1)(None)), "must not be NULL")
    assert body.fmi2Reset(c) == OK
    assert body.fmi2SetString(c, vr, 1, (ctypes.c_char_p * 1)(b"hexa_x")) == OK
    out = (ctypes.c_char_p * 1)()
    assert body.fmi2EnterInitializationMode(c) == OK
    assert body.fmi2GetString(c, vr, 1, out) == OK and out[0] == b"hexa_x"
    body.fmi2FreeInstance(c)
    assert not traj.live and not body.live


@pytest.mark.parametrize("value", [math.nan, -1e-5, 0.0])
def test_nan_or_negative_parameter_fails_initialization(bldc, value):
    c = bldc.instantiate()
    assert bldc.fmi2EnterInitializationMode(c) == OK
    assert bldc.set_real(c, ["L_e"], [value]) == OK  # validated by the model at exit
    refused(bldc, bldc.fmi2ExitInitializationMode(c), "fmi2ExitInitializationMode",
            "L_e must be a finite number > 0")  # fmt: skip
    status, (l_e,) = bldc.get_real(c, ["L_e"])  # the values set are still there to read
    assert status == OK and (math.isnan(l_e) if math.isnan(value) else l_e == value)
    bldc.fmi2FreeInstance(c)


def test_outputs_in_initialization_mode_follow_the_parameters(bldc):
    c = bldc.instantiate()
    assert bldc.fmi2EnterInitializationMode(c) == OK
    assert bldc.set_real(c, ["omega0"], [420.0]) == OK
    assert bldc.get_real(c, ["omega"]) == (OK, [420.0])  # calculated from omega0
    assert bldc.set_real(c, ["L_e"], [-1.0]) == OK
    refused(bldc, bldc.get_real(c, ["omega"])[0], "outputs in initialization mode", "L_e")
    bldc.fmi2FreeInstance(c)


def test_double_free_and_bad_instantiation(bldc):
    c = bldc.initialized()
    bldc.fmi2FreeInstance(c)
    bldc.fmi2FreeInstance(c)  # harmless: the pointer is no longer a live instance
    assert bldc.instantiate("x", guid="{00000000-0000-0000-0000-000000000000}") is None
    assert "does not match this binary" in bldc.last()
    # bldc_motor serves model exchange too (a co-simulation-only kind refuses it:
    # tests/test_fmus_me.py, gain)
    me = bldc.instantiate("x", kind=MODEL_EXCHANGE)
    assert me is not None, bldc.last()
    bldc.fmi2FreeInstance(me)
    assert bldc.instantiate("") is None and "instanceName" in bldc.last()
    c = bldc.initialized("after")  # the binary still serves new instances
    assert bldc.fmi2DoStep(c, 0.0, 1e-3, 1) == OK
    bldc.fmi2FreeInstance(c)


def test_bad_step_arguments(bldc):
    c = bldc.initialized()
    refused(bldc, bldc.fmi2DoStep(c, 0.0, 0.0, 1), "communicationStepSize must be a finite")
    assert bldc.fmi2Reset(c) == OK
    c2 = bldc.initialized("b")
    refused(bldc, bldc.fmi2DoStep(c2, 0.0, math.nan, 1), "communicationStepSize")
    c3 = bldc.initialized("c")
    assert bldc.fmi2DoStep(c3, 0.0, 1e-3, 1) == OK
    refused(bldc, bldc.fmi2DoStep(c3, 0.5, 1e-3, 1), "currentCommunicationPoint 0.5")
    for x in (c, c2, c3):
        bldc.fmi2FreeInstance(x)


def test_unsupported_calls_say_why(bldc):
    c = bldc.initialized()
    size = ctypes.c_size_t()
    refused(bldc, bldc.fmi2SerializedFMUstateSize(c, None, ctypes.byref(size)),
            "canSerializeFMUstate is false")  # fmt: skip
    bldc.fmi2FreeInstance(c)
    c = bldc.initialized("d")
    refused(bldc, bldc.fmi2CancelStep(c), "no step is in progress")
    c2 = bldc.initialized("e")
    cats = (ctypes.c_char_p * 1)(b"logEverything")
    refused(bldc, bldc.fmi2SetDebugLogging(c2, 1, 1, cats), "unknown log category")
    c3 = bldc.initialized("f")
    refused(bldc, bldc.fmi2SetFMUstate(c3, None), "not an FMU state")
    flag = ctypes.c_int(1)
    c4 = bldc.initialized("g")
    assert bldc.fmi2GetBooleanStatus(c4, 3, ctypes.byref(flag)) == OK and flag.value == 0
    for x in (c, c2, c3, c4):
        bldc.fmi2FreeInstance(x)


def test_fmu_state_round_trip_and_free(bldc):
    c = bldc.initialized(params={"omega0": 200.0})
    state = ctypes.c_void_p()
    assert bldc.fmi2GetFMUstate(c, ctypes.byref(state)) == OK
    assert bldc.fmi2DoStep(c, 0.0, 0.01, 1) == OK
    after = bldc.get_real(c, ["omega", "energy"])[1]
    assert bldc.fmi2GetFMUstate(c, ctypes.byref(state)) == OK  # reuses the same state
    assert bldc.fmi2DoStep(c, 0.01, 0.01, 1) == OK
    assert bldc.fmi2SetFMUstate(c, state) == OK
    assert bldc.get_real(c, ["omega", "energy"])[1] == after
    assert bldc.fmi2FreeFMUstate(c, ctypes.byref(state)) == OK and not state.value
    assert bldc.fmi2FreeFMUstate(c, ctypes.byref(state)) == OK  # freeing NULL: nothing
    bldc.fmi2FreeInstance(c)


def test_every_kind_allocates_only_through_the_callbacks_and_frees_it_all(fmus):
    for kind, path in fmus.items():
        raw = RawFmu(path)
        params = {"mission": "cube"} if kind == "trajectory" else {}
        c = raw.instantiate(kind)
        if params:
            vr, _ = raw.refs(["mission"])
            assert raw.fmi2SetString(c, vr, 1, (ctypes.c_char_p * 1)(b"cube")) == OK
        assert raw.fmi2EnterInitializationMode(c) == OK
        assert raw.fmi2ExitInitializationMode(c) == OK, raw.log
        for k in range(5):
            assert raw.fmi2DoStep(c, k * 1e-3, 1e-3, 1) == OK, raw.log
        assert raw.fmi2Reset(c) == OK
        assert raw.fmi2Terminate(c) == ERROR  # instantiated again after the reset
        raw.fmi2FreeInstance(c)
        assert raw.allocations > 0 and not raw.live and not raw.bad_frees, kind
        assert all(status < FATAL for status, _, _ in raw.log)
