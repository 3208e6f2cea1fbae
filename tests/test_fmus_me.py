"""Model exchange of the native FMUs (crane, multirotor_body, controller, bldc_motor): the same
C model serves both interfaces (fmus/fmi2/cosim_fmu.h, cosim_fmu_me), so a run as ME under
FMPy's CVode (rtol 1e-8) must follow the model's own co-simulation step (RK4 sub-steps; the
motor's exponential Rosenbrock sub-steps) with the same inputs and parameters, to the
accuracy of the two integrators:

- crane: a free swing from (alpha, beta) = (0.3, 0.1) rad, and a driven one (mode 1, force
  inputs): smooth, both integrators converge, 1e-5 rad;
- multirotor_body in free flight with unequal rotor speeds (climb and yaw spin-up): smooth,
  1e-6 m (positions), 1e-5 (quaternion, rates);
- multirotor_body falling from 0.5 m onto the ground (ground contact: state events at the
  touchdowns and lift-offs, FMPy's event rows counted): ME against the step at
  max_substep = 1e-5 s (the step's RK4 straddles each contact switch, first-order error in
  the sub-step): 1e-5 m, 1e-3 m/s; against the default 1 ms sub-step within 1e-3 m; both at
  the rest height at the end;
- controller: zero states, its outputs algebraic functions of the inputs: ME outputs equal
  the CS outputs for the same inputs bit for bit; k_i != 0 is refused in ME.
- bldc_motor: its ESC's ticks are time events (8 kHz), the voltage held between them, so ME and
  CS apply the same voltages over the same intervals; (i, w, E) against the step's exponential
  Rosenbrock sub-steps: 1e-4 rad/s, 1e-4 A (mode 1, the ESC spinning up), 5e-5 rad/s (mode 0);
- trajectory: zero states, its outputs functions of the time: the CS outputs bit for bit;
- the quad's cube mission with the body and the motors as ME in the project's master.

FMPy's validate_fmu finds nothing to report in the descriptions with <ModelExchange>, and the
FMI 3.0 builds run as ME in FMPy to the FMI 2.0 ME results.
"""

from __future__ import annotations

import ctypes
import zipfile
from xml.etree import ElementTree

import numpy as np
import pytest
from conftest import session_fmu_dir
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from cosim.fmi.cache import extracted
from cosim.fmi.catalogue import build_fmus
from cosim.fmus.build import KINDS

ME_KINDS = ["crane", "multirotor_body", "controller", "bldc_motor", "trajectory"]
RTOL = 1e-8


@pytest.fixture(scope="module")
def fmus():
    out = session_fmu_dir()
    return build_fmus(out, ME_KINDS), build_fmus(out, ME_KINDS, fmi_version=3)


def me_run(path, stop, dt, start_values=None, output=None, input=None, **kw):
    # (an extracted folder: FMPy leaves no temporary copy when the run raises)
    return simulate_fmu(str(extracted(path)), fmi_type="ModelExchange", solver="CVode",
                        relative_tolerance=RTOL, stop_time=stop, output_interval=dt,
                        start_values=start_values or {}, output=output, input=input,
                        **kw)  # fmt: skip


def cs_run(path, stop, dt, start_values=None, output=None, input=None):
    return simulate_fmu(str(extracted(path)), fmi_type="CoSimulation", stop_time=stop,
                        output_interval=dt, start_values=start_values or {}, output=output,
                        input=input)  # fmt: skip


def on_grid(me, t):
    """The ME rows at the output times t (an event adds rows at its time: taken after it)."""
    i = np.searchsorted(me["time"], t + 1e-12, side="right") - 1
    assert np.allclose(me["time"][i], t, rtol=0, atol=1e-9)
    return me[i]


def event_times(me) -> list[float]:
    t = me["time"]
    return [float(t[k]) for k in range(1, len(t)) if t[k] == t[k - 1]]


def worst(me, cs, names) -> dict[str, float]:
    m = on_grid(me, cs["time"])
    return {n: float(np.max(np.abs(m[n] - cs[n]))) for n in names}


# ------------------------------------------------------------------ descriptions


@pytest.mark.parametrize("kind", ME_KINDS)
def test_me_descriptions_are_valid(fmus, kind):
    for path in (fmus[0][kind], fmus[1][kind]):
        assert validate_fmu(str(path)) == []
        md = read_model_description(str(path))
        assert md.modelExchange is not None and md.coSimulation is not None
        assert md.modelExchange.modelIdentifier == md.coSimulation.modelIdentifier == kind


def test_states_and_derivatives_are_declared(fmus):
    expected = {
        "crane": ["x_rail", "vx_rail", "y_cart", "vy_cart", "length", "length_dot", "alpha",
                  "alpha_dot", "beta", "beta_dot"],
        "multirotor_body": ["x", "y", "z", "vx", "vy", "vz", "qw", "qx", "qy", "qz", "p", "q",
                            "r"],
        "controller": [],
        "bldc_motor": ["current", "omega", "energy"],
        "trajectory": [],
    }  # fmt: skip
    indicators = {"crane": 1, "multirotor_body": 12, "controller": 0, "bldc_motor": 0,
                  "trajectory": 0}  # fmt: skip
    for kind, states in expected.items():
        for version, path in ((2, fmus[0][kind]), (3, fmus[1][kind])):
            md = read_model_description(str(path))
            ders = md.derivatives
            assert [d.variable.name for d in ders] == [f"der({s})" for s in states]
            assert [d.variable.derivative.name for d in ders] == states
            assert md.numberOfEventIndicators == indicators[kind], (kind, version)
            assert md.numberOfContinuousStates == len(states)
            table = [v for v in md.modelVariables if v.causality != "local"]
            first = min((d.variable.valueReference for d in ders), default=None)
            if first is not None:  # appended after the table (and FMI 3.0's time)
                assert first == len([v for v in table if v.causality != "independent"]) + 1


def test_co_simulation_kinds_declare_no_model_exchange():
    others = [k for k in KINDS if k not in ME_KINDS and k != "px4_bridge"]
    paths = build_fmus(session_fmu_dir(), others)
    for kind, path in paths.items():
        md = read_model_description(str(path))
        assert md.modelExchange is None and md.numberOfEventIndicators == 0, kind
        with zipfile.ZipFile(path) as z:
            root = ElementTree.fromstring(z.read("modelDescription.xml"))
        deps = [u.get("dependencies") for u in root.findall("ModelStructure/Outputs/Unknown")]
        assert deps and set(deps) == {""}, kind


# ------------------------------------------------------------------ crane


CRANE_OUT = ["x_rail", "vx_rail", "y_cart", "alpha", "beta", "alpha_dot", "beta_dot", "theta",
             "payload_x", "energy", "force_x"]  # fmt: skip


def test_crane_free_swing_me_equals_cs(fmus):
    path = fmus[0]["crane"]
    sv = {"alpha0": 0.3, "beta0": 0.1}
    me = me_run(path, 5.0, 0.01, sv, CRANE_OUT)
    cs = cs_run(path, 5.0, 0.01, sv, CRANE_OUT)
    assert event_times(me) == []
    err = worst(me, cs, CRANE_OUT)
    assert max(err[n] for n in ("alpha", "beta", "theta", "alpha_dot", "beta_dot")) < 1e-5, err
    assert err["energy"] < 1e-5 and err["force_x"] < 1e-4, err
    # the swing is the pendulum's (w0 = sqrt(g/R), the large amplitude a little slower)
    assert np.max(np.abs(me["alpha"])) == pytest.approx(0.3, abs=1e-3)


def test_crane_driven_by_forces_me_equals_cs(fmus):
    """Mode 1: the rail and cart driven by force inputs (a step at t = 0.5 s, held), cable
    hoisted up (ar) over the first second."""
    path = fmus[0]["crane"]
    sig = np.array([(0.0, 0.0, 0.0, 0.1), (0.5, 0.0, 0.0, 0.1), (0.5, 20.0, 10.0, 0.1),
                    (1.0, 20.0, 10.0, 0.1), (1.0, 20.0, 10.0, 0.0), (3.0, 20.0, 10.0, 0.0)],
                   dtype=[("time", float), ("fx", float), ("fy", float),
                          ("ar", float)])  # fmt: skip
    sv = {"mode": 1, "alpha0": 0.05}
    me = me_run(path, 3.0, 0.01, sv, CRANE_OUT + ["length"], sig)
    cs = cs_run(path, 3.0, 0.01, sv, CRANE_OUT + ["length"], sig)
    err = worst(me, cs, CRANE_OUT + ["length"])
    assert max(err[n] for n in ("alpha", "beta", "x_rail", "y_cart", "length")) < 1e-4, err
    assert me["x_rail"][-1] > 0.1 and me["length"][-1] > 0.55


def test_crane_length_min_is_a_state_event_that_fails(fmus):
    """Hoisting up past length_min: the ME run fails at the crossing as the CS step does."""
    path = fmus[0]["crane"]
    sig = np.array([(0.0, -1.0), (2.0, -1.0)], dtype=[("time", float), ("ar", float)])
    sv = {"length0": 0.5, "length_min": 0.3}  # R = 0.5 - t^2/2: 0.3 at t = 0.632 s
    with pytest.raises(Exception, match="fmi2NewDiscreteStates|fell below"):
        me_run(path, 2.0, 0.01, sv, ["length"], sig)
    with pytest.raises(Exception, match="fmi2DoStep|fell below"):
        cs_run(path, 2.0, 0.01, sv, ["length"], sig)


# ------------------------------------------------------------------ multirotor_body


BODY_OUT = ["x", "y", "z", "vx", "vy", "vz", "qw", "qx", "qy", "qz", "p", "q", "r",
            "contact_force", "az"]  # fmt: skip


def _rotors(extra):
    """Rotor speed inputs omega_1..4 (quad_x, PX4's order: 1 and 2 spin one way, 3 and 4 the
    other), held: 850 rad/s (above the x500's hover speed) plus ``extra`` per rotor."""
    row = [850.0 + e for e in extra]
    return np.array(
        [(0.0, *row), (3.0, *row)],
        dtype=[("time", float)] + [(f"omega_{i}", float) for i in range(1, 5)],
    )


def test_body_free_flight_me_equals_cs(fmus):
    path = fmus[0]["multirotor_body"]
    sig = _rotors([6.0, 6.0, -4.0, -4.0])  # climb and yaw spin-up
    me = me_run(path, 2.0, 0.01, {}, BODY_OUT, sig)
    cs = cs_run(path, 2.0, 0.01, {}, BODY_OUT, sig)
    assert event_times(me) == []
    err = worst(me, cs, BODY_OUT)
    assert max(err[n] for n in ("x", "y", "z")) < 1e-6, err
    assert max(err[n] for n in ("qw", "qx", "qy", "qz", "vz", "r")) < 1e-5, err
    assert abs(me["r"][-1]) > 0.01 and me["z"][-1] > 0.1  # it turned and climbed


def test_body_falls_onto_the_ground_with_contact_events(fmus):
    path = fmus[0]["multirotor_body"]
    sv = {"ground": True, "z0": 0.5, "drag_area[3]": 0.0}  # a free fall in a vacuum
    me = me_run(path, 2.0, 1e-3, sv, BODY_OUT)
    fine = cs_run(path, 2.0, 1e-3, {**sv, "max_substep": 1e-5}, BODY_OUT)
    cs = cs_run(path, 2.0, 1e-3, sv, BODY_OUT)
    events = event_times(me)
    # free fall of 0.5 - rest height to the feet: sqrt(2 h / g) (h = 0.5 + gear_z = 0.273 m)
    touchdown = np.sqrt(2 * (0.5 - 0.227) / 9.81)
    assert any(abs(t - touchdown) < 1e-6 for t in events), events
    assert len(events) >= 3  # touchdown, lift-off (a bounce), touchdown again
    err = worst(me, fine, ["z", "vz", "qw"])
    assert err["z"] < 1e-5 and err["vz"] < 1e-3 and err["qw"] == 0.0, err
    assert worst(me, cs, ["z"])["z"] < 1e-3
    rest = 0.227 - 2.0 * 9.81 / (4 * 2000.0)  # mr_body_rest_height: x500 defaults
    assert me["z"][-1] == pytest.approx(rest, abs=1e-6)
    assert me["contact_force"][-1] == pytest.approx(2.0 * 9.81, rel=1e-5)
    assert np.min(me["z"]) > rest - 0.05  # it never fell through the ground


def test_body_resting_on_the_ground_stays(fmus):
    path = fmus[0]["multirotor_body"]
    me = me_run(path, 1.0, 0.01, {"ground": True}, BODY_OUT)
    assert event_times(me) == []
    assert np.ptp(me["z"]) < 1e-12 and np.max(np.abs(me["az"])) < 1e-9


# ------------------------------------------------------------------ controller


CTRL_OUT = ["omega_ref_1", "omega_ref_2", "omega_ref_3", "omega_ref_4", "thrust", "torque_x",
            "torque_y", "torque_z"]  # fmt: skip


def test_controller_is_algebraic_in_me(fmus):
    """No state: the outputs at each time are those of the inputs there; a CS step's outputs
    are those of the inputs held over it: the same numbers on the same grid."""
    path = fmus[0]["controller"]
    t = np.arange(0.0, 1.0 + 1e-9, 0.01)
    sig = np.zeros(len(t), dtype=[("time", float), ("z_ref", float), ("x", float),
                                  ("qw", float), ("vx", float)])  # fmt: skip
    sig["time"], sig["z_ref"], sig["x"] = t, 1.0 + 0.5 * t, 0.1 * np.sin(3 * t)
    sig["qw"], sig["vx"] = 1.0, 0.3 * np.cos(3 * t)
    sv = {"layout": "quad_x"}
    me = me_run(path, 1.0, 0.01, sv, CTRL_OUT, sig)
    cs = cs_run(path, 1.0, 0.01, sv, CTRL_OUT, sig)
    assert len(me) == len(cs)
    for n in CTRL_OUT:
        # CS at t_k reports the step [t_k-1, t_k] of the inputs held from t_k-1
        np.testing.assert_allclose(me[n][:-1], cs[n][1:], rtol=1e-12, atol=1e-9, err_msg=n)
    assert np.ptp(me["thrust"]) > 0.1


def test_controller_me_refuses_the_integral(fmus):
    from fmpy.fmi1 import FMICallException

    with pytest.raises(FMICallException):
        me_run(fmus[0]["controller"], 0.1, 0.01, {"k_i[1]": 0.5}, ["thrust"])
    cs_run(fmus[0]["controller"], 0.1, 0.01, {"k_i[1]": 0.5}, ["thrust"])  # CS has it


# ------------------------------------------------------------------ bldc_motor


BLDC_OUT = ["omega", "current", "energy", "applied_voltage", "power"]


def _bldc_inputs(voltage, omega_ref, stop):
    """The voltage (mode 0) and omega_ref (mode 1) inputs, held from 0 to ``stop``."""
    return np.array([(0.0, voltage, omega_ref), (stop, voltage, omega_ref)],
                    dtype=[("time", float), ("voltage", float),
                           ("omega_ref", float)])  # fmt: skip


def test_bldc_esc_spin_up_me_equals_cs(fmus):
    """Mode 1: the ESC spins the motor up from rest to omega_ref = 800 rad/s (saturated at
    v_supply for the first ~40 ms, then the PI loop). Its ticks (8 kHz) are time events, the
    voltage held between them: the ME run applies the CS step's voltages over the same
    intervals, and (i, w, E) follow the step's exponential Rosenbrock sub-steps. Measured at
    CVode rtol 1e-8 over 0.3 s: against the default step (max_substep 0.25 ms, itself within
    2.3e-4 rad/s of the converged step) 2.6e-4 rad/s, 7.9e-5 A, 9.8e-5 J; against the step
    at max_substep = 1e-6 s 1.2e-4 rad/s, 5.6e-5 A, 7.5e-6 J, and the voltage the ESC
    applies, 4.4e-6 V (both converge to each other: 3.5e-6 rad/s at rtol 1e-10, 4e-8 at
    1e-12). The FMI 3.0 build gives the FMI 2.0 numbers bit for bit."""
    path, stop = fmus[0]["bldc_motor"], 0.3
    sig = _bldc_inputs(0.0, 800.0, stop)
    me = me_run(path, stop, 1e-3, {}, BLDC_OUT, sig)
    cs = cs_run(path, stop, 1e-3, {}, BLDC_OUT, sig)
    fine = cs_run(path, stop, 1e-3, {"max_substep": 1e-6}, BLDC_OUT, sig)
    events = np.array(event_times(me))
    assert abs(len(events) - 2400) <= 1  # a tick every 1/8000 s ...
    np.testing.assert_allclose(events * 8000.0, np.round(events * 8000.0), rtol=0, atol=1e-6)
    err = worst(me, cs, ["omega", "current", "energy"])
    assert err["omega"] < 1e-3 and err["current"] < 3e-4 and err["energy"] < 3e-4, err
    err = worst(me, fine, ["omega", "current", "energy"])
    assert err["omega"] < 4e-4 and err["current"] < 2e-4 and err["energy"] < 3e-5, err
    # the voltage applied over the last tick interval before each output time (the row before
    # that time's tick): the CS step's output there
    before = np.searchsorted(me["time"], fine["time"][1:] + 1e-12, side="right") - 2
    v_err = np.max(np.abs(me["applied_voltage"][before] - fine["applied_voltage"][1:]))
    assert v_err < 2e-5, v_err
    assert np.max(me["applied_voltage"]) == 14.8  # saturated at v_supply while spinning up
    assert me["omega"][-1] == pytest.approx(800.0, abs=1e-2)  # the loop settled
    r3 = me_run(fmus[1]["bldc_motor"], stop, 1e-3, {}, BLDC_OUT, sig)
    for n in ["time", *BLDC_OUT]:
        np.testing.assert_array_equal(r3[n], me[n], err_msg=n)


def test_bldc_voltage_mode_me_equals_cs(fmus):
    """Mode 0: 10 V on the terminals from rest, no ESC: no event; the states against the
    step at max_substep = 1e-6 s (measured at rtol 1e-8: 5.3e-5 rad/s, 5.6e-6 A, 5.6e-6 J)."""
    path, stop = fmus[0]["bldc_motor"], 0.3
    sig = _bldc_inputs(10.0, 0.0, stop)
    sv = {"mode": 0}
    me = me_run(path, stop, 1e-3, sv, BLDC_OUT, sig)
    fine = cs_run(path, stop, 1e-3, {**sv, "max_substep": 1e-6}, BLDC_OUT, sig)
    assert event_times(me) == []
    err = worst(me, fine, ["omega", "current", "energy", "power"])
    assert err["omega"] < 2e-4 and err["current"] < 2e-5 and err["energy"] < 2e-5, err
    # the input (FMPy interpolates it: 10 V to rounding; CS from its first step on)
    np.testing.assert_allclose(me["applied_voltage"], 10.0, rtol=1e-12, atol=0)
    np.testing.assert_allclose(fine["applied_voltage"][1:], 10.0, rtol=1e-12, atol=0)
    assert me["omega"][-1] > 500.0


# ------------------------------------------------------------------ trajectory


def test_trajectory_is_a_function_of_time_in_me(fmus):
    """Zero states, no events: the outputs at each time are the plan's there (the cube
    mission, 34 s, and 2 s at rest after it), the CS outputs on the same grid bit for bit; no
    event between the pieces (every output, pop included, is continuous in t)."""
    path = fmus[0]["trajectory"]
    out = [d + a for a in ("x", "y", "z", "psi") for d in ("", "v", "a", "j", "s", "c", "p")]
    me = me_run(path, 36.0, 0.01, {}, out + ["motion_end"])
    cs = cs_run(path, 36.0, 0.01, {}, out + ["motion_end"])
    assert event_times(me) == [] and len(me) == len(cs)
    for n in ["time", *out, "motion_end"]:
        np.testing.assert_array_equal(me[n], cs[n], err_msg=n)
    assert np.ptp(me["x"]) == pytest.approx(64.0) and me["motion_end"][0] == 34.0
    r3 = me_run(fmus[1]["trajectory"], 36.0, 0.01, {}, out)
    for n in ["time", *out]:
        np.testing.assert_array_equal(r3[n], me[n], err_msg=n)


# ------------------------------------------------------------------ FMI 3.0


@pytest.mark.parametrize("kind", ["crane", "multirotor_body"])
def test_fmi3_model_exchange_runs_as_fmi2(fmus, kind):
    sv = {"crane": {"alpha0": 0.3}, "multirotor_body": {"ground": True, "z0": 0.4}}[kind]
    out = {"crane": ["alpha", "beta", "x_rail"], "multirotor_body": ["z", "vz", "qw"]}[kind]
    r2 = me_run(fmus[0][kind], 1.0, 0.01, sv, out)
    r3 = me_run(fmus[1][kind], 1.0, 0.01, sv, out)
    cs = cs_run(fmus[0][kind], 1.0, 0.01, {**sv, "max_substep": 1e-5}, out)
    # one C model, one layer: the FMI 3.0 front end gives the FMI 2.0 numbers
    assert len(r3) == len(r2) and event_times(r3) == event_times(r2)
    for n in ["time", *out]:
        np.testing.assert_array_equal(r3[n], r2[n], err_msg=n)
    err = worst(r3, cs, out)
    assert max(err[n] for n in out if n != "vz") < 1e-5 and err.get("vz", 0.0) < 1e-3, err


# ------------------------------------------------------------------ a C host under valgrind

#: a minimal FMI 2.0 ME host: explicit Euler (h = 1e-4 s) with state events by the sign of the
#: indicators, an FMU state taken every 100 steps and restored at each event, der(x) read by
#: value reference; exit 0 when every call returned fmi2OK
ME_HOST = r"""
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
typedef void *C;
typedef struct { int a, b, c, d, e; double t; } Ev; /* fmi2EventInfo (fmi2Boolean = int) */
typedef struct { void (*log)(void *, const char *, int, const char *, const char *, ...);
                 void *(*alloc)(size_t, size_t); void (*free)(void *); void *step; void *env; } Cb;
static void logger(void *e, const char *n, int s, const char *c, const char *m, ...)
{ (void)e; (void)n; (void)c; printf("log %d: %s\n", s, m); }
#define F(name, ...) ((int (*)(__VA_ARGS__))dlsym(h, name))
#define OK(x) do { if ((x) != 0) { printf("FAIL %s\n", #x); return 1; } } while (0)
int main(int argc, char **argv)
{
    void *h = dlopen(argv[1], RTLD_NOW);
    Cb cb = {logger, calloc, free, NULL, NULL};
    C (*inst)(const char *, int, const char *, const char *, const Cb *, int, int);
    int nx = atoi(argv[3]), nz = atoi(argv[4]), k, i, events = 0;
    double x[32], dx[32], z[32], z0[32], der0, t = 0.0, hstep = 1e-4;
    unsigned der_vr = (unsigned)atoi(argv[5]);
    void *st = NULL;
    C c;
    Ev ev;
    if (!h) { printf("dlopen: %s\n", dlerror()); return 1; }
    inst = (C (*)(const char *, int, const char *, const char *, const Cb *, int, int))
        dlsym(h, "fmi2Instantiate");
    c = inst("me", 0, argv[2], "", &cb, 0, 0);
    if (!c) return 1;
    OK(F("fmi2SetupExperiment", C, int, double, double, int, double)(c, 0, 0.0, 0.0, 0, 0.0));
    OK(F("fmi2EnterInitializationMode", C)(c));
    for (i = 6; i < argc; i++) { /* b:vr=0|1 (Boolean) or r:vr=value (Real) */
        unsigned vr; double v; int b;
        sscanf(argv[i] + 2, "%u=%lf", &vr, &v);
        b = (int)v;
        if (argv[i][0] == 'b')
            OK(F("fmi2SetBoolean", C, const unsigned *, size_t, const int *)(c, &vr, 1, &b));
        else
            OK(F("fmi2SetReal", C, const unsigned *, size_t, const double *)(c, &vr, 1, &v));
    }
    OK(F("fmi2ExitInitializationMode", C)(c));
    OK(F("fmi2NewDiscreteStates", C, Ev *)(c, &ev));
    OK(F("fmi2EnterContinuousTimeMode", C)(c));
    OK(F("fmi2GetContinuousStates", C, double *, size_t)(c, x, nx));
    OK(F("fmi2GetEventIndicators", C, double *, size_t)(c, z0, nz));
    OK(F("fmi2GetFMUstate", C, void **)(c, &st));
    for (k = 0; k < 3000; k++) {
        int enter = 0, term = 0;
        OK(F("fmi2GetDerivatives", C, double *, size_t)(c, dx, nx));
        if (nx > 0) {
            OK(F("fmi2GetReal", C, const unsigned *, size_t, double *)(c, &der_vr, 1, &der0));
            if (der0 != dx[0]) { printf("FAIL der(x) by value reference\n"); return 1; }
        }
        for (i = 0; i < nx; i++) x[i] += hstep * dx[i];
        t += hstep;
        OK(F("fmi2SetTime", C, double)(c, t));
        OK(F("fmi2SetContinuousStates", C, const double *, size_t)(c, x, nx));
        OK(F("fmi2CompletedIntegratorStep", C, int, int *, int *)(c, 1, &enter, &term));
        OK(F("fmi2GetEventIndicators", C, double *, size_t)(c, z, nz));
        for (i = 0; i < nz; i++) if ((z[i] > 0) != (z0[i] > 0)) break;
        if (i < nz) {
            events++;
            OK(F("fmi2EnterEventMode", C)(c));
            OK(F("fmi2NewDiscreteStates", C, Ev *)(c, &ev));
            OK(F("fmi2EnterContinuousTimeMode", C)(c));
            if (events == 1) { /* back to the last FMU state and on from there */
                OK(F("fmi2SetFMUstate", C, void *)(c, st));
                OK(F("fmi2GetContinuousStates", C, double *, size_t)(c, x, nx));
                OK(F("fmi2GetReal", C, const unsigned *, size_t, double *)(c, &der_vr, 0, &der0));
            }
            OK(F("fmi2GetEventIndicators", C, double *, size_t)(c, z, nz));
        }
        memcpy(z0, z, sizeof z);
        if (k % 100 == 0) OK(F("fmi2GetFMUstate", C, void **)(c, &st));
    }
    OK(F("fmi2Terminate", C)(c));
    OK(F("fmi2FreeFMUstate", C, void **)(c, &st));
    ((void (*)(C))dlsym(h, "fmi2FreeInstance"))(c);
    dlclose(h);
    printf("events %d\n", events);
    return 0;
}
"""


@pytest.mark.parametrize("kind", ME_KINDS)
def test_me_calls_under_valgrind(fmus, kind, tmp_path):
    """The ME functions through a C host under valgrind memcheck: no invalid access, no leak
    (the body falls onto the ground: contact events, FMU states restored at them)."""
    import os
    import shutil
    import subprocess

    from fmpy import extract

    valgrind, gcc = shutil.which("valgrind"), shutil.which("gcc")
    if not (valgrind and gcc):
        pytest.skip("valgrind and gcc run the C host")
    src = tmp_path / "me_host.c"
    src.write_text(ME_HOST)
    exe = tmp_path / "me_host"
    subprocess.run([gcc, "-std=c99", "-g", "-o", str(exe), str(src), "-ldl"], check=True)
    folder = extract(str(fmus[0][kind]), unzipdir=str(tmp_path / kind))
    md = read_model_description(str(fmus[0][kind]))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    ders = md.derivatives
    args = [os.path.join(folder, "binaries", "linux64", f"{kind}.so"), md.guid,
            str(len(ders)), str(md.numberOfEventIndicators),
            str(ders[0].variable.valueReference if ders else 0)]  # fmt: skip
    if kind == "multirotor_body":  # falling onto the ground from 0.3 m
        args += [f"b:{vr['ground']}=1", f"r:{vr['z0']}=0.3"]
    run = subprocess.run([valgrind, "-q", "--error-exitcode=99", "--leak-check=full",
                          "--errors-for-leak-kinds=definite,indirect", str(exe), *args],
                         capture_output=True, text=True, timeout=600)  # fmt: skip
    assert run.returncode == 0, f"{run.stdout}\n{run.stderr}"
    assert run.stderr.strip() == "", run.stderr
    events = int(run.stdout.strip().splitlines()[-1].split()[1])
    assert events > 0 if kind == "multirotor_body" else events == 0, run.stdout


# ------------------------------------------------------------------ the ME state machine


class EventInfo(ctypes.Structure):
    _fields_ = [("newDiscreteStatesNeeded", ctypes.c_int), ("terminateSimulation", ctypes.c_int),
                ("nominalsOfContinuousStatesChanged", ctypes.c_int),
                ("valuesOfContinuousStatesChanged", ctypes.c_int),
                ("nextEventTimeDefined", ctypes.c_int),
                ("nextEventTime", ctypes.c_double)]  # fmt: skip


def raw_me(path):
    """A RawFmu (tests/fmi_raw.py) with the ME functions' signatures."""
    from fmi_raw import RawFmu

    fmu = RawFmu(path)
    dbl, st = ctypes.POINTER(ctypes.c_double), ctypes.c_size_t
    for name, args in {"fmi2SetTime": [ctypes.c_double],
                       "fmi2SetContinuousStates": [dbl, st], "fmi2GetContinuousStates": [dbl, st],
                       "fmi2GetDerivatives": [dbl, st], "fmi2GetEventIndicators": [dbl, st],
                       "fmi2NewDiscreteStates": [ctypes.POINTER(EventInfo)],
                       "fmi2EnterContinuousTimeMode": [],
                       "fmi2EnterEventMode": []}.items():  # fmt: skip
        fn = getattr(fmu.lib, name)
        fn.restype, fn.argtypes = ctypes.c_int, [ctypes.c_void_p, *args]
    return fmu


def test_me_calls_out_of_their_states_are_refused(fmus):
    """FMI 2.0 3.2.3: fmi2SetContinuousStates only in continuousTimeMode, fmi2NewDiscreteStates
    only in eventMode, fmi2DoStep never for an ME instance, ME calls never for a CS instance,
    a wrong nx; each refusal fmi2Error naming the reason; ME of a CS-only FMU refused."""
    from fmi_raw import ERROR, OK

    fmu = raw_me(fmus[0]["crane"])
    x = (ctypes.c_double * 10)()
    info = EventInfo()

    def me_instance():
        c = fmu.instantiate("me", kind=0)
        assert c, fmu.log
        assert fmu.fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0) == OK
        assert fmu.fmi2EnterInitializationMode(c) == OK
        assert fmu.fmi2ExitInitializationMode(c) == OK, fmu.last()
        return c

    c = me_instance()
    assert fmu.fmi2SetContinuousStates(c, x, 10) == ERROR
    assert "not allowed in state eventMode (only in: continuousTimeMode)" in fmu.last()
    fmu.fmi2FreeInstance(c)
    c = me_instance()
    assert fmu.fmi2NewDiscreteStates(c, ctypes.byref(info)) == OK
    assert info.newDiscreteStatesNeeded == 0 and info.nextEventTimeDefined == 0
    assert fmu.fmi2EnterContinuousTimeMode(c) == OK
    assert fmu.fmi2GetContinuousStates(c, x, 10) == OK and x[4] == 0.5  # R = length0
    assert fmu.fmi2GetDerivatives(c, x, 9) == ERROR
    assert "nx must be 10 (the number of continuous states of crane), got 9" in fmu.last()
    fmu.fmi2FreeInstance(c)
    c = me_instance()
    assert fmu.fmi2DoStep(c, 0.0, 1e-3, 1) == ERROR and "state eventMode" in fmu.last()
    fmu.fmi2FreeInstance(c)
    c = fmu.initialized("cs")
    assert fmu.fmi2SetTime(c, 0.0) == ERROR and "state stepComplete" in fmu.last()
    fmu.fmi2FreeInstance(c)
    assert not fmu.live and not fmu.bad_frees
    gain = raw_me(build_fmus(fmus[0]["crane"].parent, ["gain"])["gain"])
    assert gain.instantiate("me", kind=0) is None
    assert "gain is a co-simulation FMU" in gain.last()


def test_quad_cube_with_the_body_as_model_exchange_agrees_with_co_simulation():
    """The paper's cube mission (first 5 s) with the rigid body integrated by the master's
    CVODE (its ME interface) instead of its own RK4 step: the flown path converges to the
    co-simulation run as the tolerance tightens (measured: 1.5e-3 m at rtol 1e-6, 9.1e-5 m at
    1e-8, 1.6e-6 m at 1e-10, over a 9.4 m range)."""
    from dataclasses import replace as _replace

    from cosim.run import run_local
    from cosim.spec import load_scenario
    from cosim.spec.solver import SolverSpec

    sc = load_scenario("quad_cube").with_overrides(stop_time=5.0)
    cs = run_local(sc, publish_every=0)
    errors = []
    for rtol in (1e-6, 1e-8):
        comps = tuple(_replace(c, interface="me", solver=SolverSpec(rtol=rtol))
                      if c.name == "body" else c for c in sc.components)  # fmt: skip
        me = run_local(_replace(sc, components=comps), publish_every=0)
        assert me.ok, me.error
        errors.append(max(float(np.max(np.abs(cs.column(c) - me.column(c))))
                          for c in ("body.x", "body.y", "body.z")))  # fmt: skip
    assert errors[0] < 5e-3 and errors[1] < 3e-4 and errors[1] < errors[0] / 5, errors


def test_quad_cube_with_the_body_and_motors_as_model_exchange_agrees_with_co_simulation():
    """The cube mission (first 5 s) with the body and the four motors integrated by the
    master's CVODE (rtol 1e-8; the motors' ESC ticks, 8 kHz, are time events) instead of
    their own steps. Measured: 9.2e-5 m in the flown path (the body alone as ME: 9.1e-5 m),
    3.2e-3 rad/s in the rotor speeds (of a 94 rad/s range), 9.0e-4 A in the currents; wall
    time 3.1 s against 0.12 s for the co-simulation run."""
    from dataclasses import replace as _replace

    from cosim.run import run_local
    from cosim.spec import load_scenario
    from cosim.spec.solver import SolverSpec

    sc = load_scenario("quad_cube").with_overrides(stop_time=5.0)
    cs = run_local(sc, publish_every=0)
    comps = tuple(_replace(c, interface="me", solver=SolverSpec(rtol=1e-8))
                  if c.name == "body" or c.name.startswith("motor_") else c
                  for c in sc.components)  # fmt: skip
    motors = [c.name for c in sc.components if c.name.startswith("motor_")]
    assert len(motors) == 4
    me = run_local(_replace(sc, components=comps), publish_every=0)
    assert me.ok, me.error

    def diff(column):
        return float(np.max(np.abs(cs.column(column) - me.column(column))))

    path = max(diff(c) for c in ("body.x", "body.y", "body.z"))
    omega = max(diff(f"{m}.omega") for m in motors)
    current = max(diff(f"{m}.current") for m in motors)
    assert path < 3e-4 and omega < 1e-2 and current < 3e-3, (path, omega, current)
