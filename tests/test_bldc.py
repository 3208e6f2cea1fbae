"""BLDC motor (paper eqs. 3-11): stationary solution, transients, step-size independence,
energy balance, ESC saturation, parameter validation."""

import math

import numpy as np
import pytest

from cosim.models.bldc import (
    BldcMotor,
    BldcParams,
    mechanical_time_constant,
    settling_time,
    stationary_current,
    stationary_omega,
    stationary_voltage,
    transient_constants,
)

P0 = BldcParams()


def run(motor, seconds, dt, **inputs):
    for _ in range(int(round(seconds / dt))):
        motor.step(dt, **inputs)
    return motor.outputs()


@pytest.mark.parametrize("volts", [2.0, 8.64, 12.0, 14.8])
def test_voltage_steady_state_is_the_stationary_solution_of_eq8(volts):
    m = BldcMotor(P0.with_(mode=0))
    out = run(m, 0.6, 1e-3, voltage=volts)  # > 20 mechanical time constants
    w = stationary_omega(P0, volts)
    assert out["omega"] == pytest.approx(w, rel=1e-7)
    assert out["current"] == pytest.approx(stationary_current(P0, w), rel=1e-6)
    # eq. (8) with s = 0 and K_b = K_tau = K: K V = W (K² + R γ + R K_d W)
    K = P0.K_b
    assert K * volts == pytest.approx(
        w * (K * K + P0.R_e * P0.gamma_M + P0.R_e * P0.K_d * w), rel=1e-12
    )
    # at steady state the load torque is the propeller drag, the power v·i
    assert out["torque"] == pytest.approx(P0.K_d * w * w, rel=1e-6)
    assert out["power"] == pytest.approx(volts * out["current"], rel=1e-12)


@pytest.mark.parametrize("w", [-500.0, 0.0, 1.0, 300.0, 757.0, 1200.0])
def test_stationary_voltage_and_omega_are_inverse(w):
    assert stationary_omega(P0, stationary_voltage(P0, w)) == pytest.approx(w, abs=1e-9)


def test_esc_steady_state_follows_the_reference():
    m = BldcMotor(P0.with_(omega0=600.0))
    out = run(m, 1.0, 1e-3, omega_ref=757.0)
    assert out["omega"] == pytest.approx(757.0, rel=1e-6)
    assert out["voltage"] == pytest.approx(stationary_voltage(P0, 757.0), rel=1e-5)


def test_electrical_step_response_settles_within_P_of_eq11():
    """Locked-rotor test (rotor inertia so large that ω stays put): after a voltage step the
    current transient has decayed to ≤ e^{-2π}·(1 + 1 %) of the step by t = P (eq. 11) and is
    still clearly unsettled at P/4 — P is the settling time of the electrical transient."""
    w0 = 500.0
    p = P0.with_(mode=0, J_R=1.0e3, omega0=w0)
    m = BldcMotor(p)
    v0 = stationary_voltage(p, w0)
    v1 = v0 + 2.0
    big_p = settling_time(p, w0)
    i0 = m.outputs()["current"]
    i_inf = (v1 - p.K_b * w0) / p.R_e
    dt = big_p / 400
    samples = {}
    for k in range(1, 401):
        m.step(dt, voltage=v1)
        samples[k] = m.outputs()["current"]
    rel = lambda i: abs(i - i_inf) / abs(i_inf - i0)  # noqa: E731
    assert rel(samples[400]) <= math.exp(-2 * math.pi) * 1.01
    assert rel(samples[100]) > 0.1
    assert m.outputs()["omega"] == pytest.approx(w0, rel=1e-6)


def test_default_motor_P_is_2pi_electrical_time_constants():
    big_p = settling_time(P0, 757.0)
    assert big_p == pytest.approx(2 * math.pi * P0.L_e / P0.R_e, rel=0.01)
    assert big_p < 2 * math.pi * P0.L_e / P0.R_e
    # the speed transient under voltage control is much slower than P
    assert mechanical_time_constant(P0, 757.0) > 5 * big_p


def test_eq9_solves_the_transient_side_of_eq8_and_ends_at_omega_stat():
    w_stat = 757.0
    c = transient_constants(P0, w_stat)
    A, B, C, D = c["A"], c["B"], c["C"], c["D"]
    assert 2 * math.pi / A == pytest.approx(settling_time(P0, w_stat), rel=1e-12)
    t = np.linspace(-5e-3, 5e-3, 20001)
    th = 1e-3
    x = A / 2 * (th - t)
    w = -C / D - (A * B / D) * np.tanh(x)
    sech2 = 1.0 / np.cosh(x) ** 2
    dw = (A * B / D) * (A / 2) * sech2
    ddw = (A * B / D) * (A / 2) ** 2 * 2 * sech2 * np.tanh(x)
    resid = B * ddw + (C + D * w) * dw
    assert np.max(np.abs(resid)) <= 1e-9 * np.max(np.abs(C * dw))
    assert -C / D + A * B / D == pytest.approx(w_stat, rel=1e-9)


@pytest.mark.parametrize("mode", [0, 1])
def test_result_does_not_depend_on_caller_step(mode):
    """Stated tolerance: 1e-4 relative (measured < 1e-5) between 10 µs, 1 ms and 20 ms steps."""
    p = P0.with_(mode=mode, omega0=300.0)
    inputs = {"voltage": 11.0} if mode == 0 else {"omega_ref": 800.0}
    outs = [run(BldcMotor(p), 0.2, dt, **inputs) for dt in (1e-5, 1e-3, 2e-2)]
    for o in outs[1:]:
        for key in ("omega", "current", "energy"):
            assert o[key] == pytest.approx(outs[0][key], rel=1e-4), key


def test_energy_balance():
    """∫ v i dt = ∫ R i² + Δ(½ L i²) + Δ(½ J ω²) + ∫ (γ ω² + K_d |ω|³) dt."""
    p = P0.with_(mode=0)
    m = BldcMotor(p)
    dt = 2e-5
    n = 10000
    i = np.empty(n + 1)
    w = np.empty(n + 1)
    i[0], w[0] = m.outputs()["current"], m.outputs()["omega"]
    for k in range(n):
        m.step(dt, voltage=12.0 if k < n // 2 else 6.0)
        o = m.outputs()
        i[k + 1], w[k + 1] = o["current"], o["omega"]
    t = np.arange(n + 1) * dt
    losses = np.trapezoid(p.R_e * i**2 + p.gamma_M * w**2 + p.K_d * np.abs(w) ** 3, t)
    stored = 0.5 * p.L_e * (i[-1] ** 2 - i[0] ** 2) + 0.5 * p.inertia * (w[-1] ** 2 - w[0] ** 2)
    assert m.outputs()["energy"] == pytest.approx(losses + stored, rel=1e-4)


def test_esc_saturates_at_supply_and_does_not_wind_up():
    p = P0.with_(omega0=700.0)
    m = BldcMotor(p)
    w_max = stationary_omega(p, p.v_supply)
    out = run(m, 0.5, 1e-3, omega_ref=w_max + 300.0)  # unreachable
    assert out["voltage"] == pytest.approx(p.v_supply, rel=1e-12)
    assert out["omega"] == pytest.approx(w_max, rel=1e-4)
    # back to a reachable reference: the frozen integrator lets the speed recover promptly
    out = run(m, 0.15, 1e-3, omega_ref=700.0)
    assert abs(out["omega"] - 700.0) < 5.0
    assert 0.0 <= out["voltage"] <= p.v_supply


def test_negative_reference_is_clipped_to_zero_voltage_unidirectional():
    m = BldcMotor(P0.with_(omega0=500.0))
    out = run(m, 0.5, 1e-3, omega_ref=-100.0)
    assert out["voltage"] == 0.0
    assert out["omega"] >= 0.0  # drag and back-EMF braking only, no reversal


def test_bit_identical_repeat():
    a = run(BldcMotor(), 0.05, 1e-3, omega_ref=900.0)
    b = run(BldcMotor(), 0.05, 1e-3, omega_ref=900.0)
    assert a == b


def test_reset_restores_initial_state():
    m = BldcMotor(P0.with_(omega0=400.0))
    first = m.outputs()
    run(m, 0.05, 1e-3, omega_ref=900.0)
    m.reset()
    assert m.outputs() == first


@pytest.mark.parametrize(
    "field,value",
    [("L_e", 0.0), ("R_e", float("nan")), ("J_M", -1e-6), ("K_b", -0.01), ("mode", 2),
     ("v_supply", float("inf")), ("esc_rate", 0.0), ("omega0", float("nan"))],
)  # fmt: skip
def test_invalid_parameters_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        BldcParams(**{field: value})


def test_invalid_step_and_input():
    m = BldcMotor()
    with pytest.raises(ValueError, match="dt"):
        m.step(0.0, omega_ref=1.0)
    with pytest.raises(ValueError, match="omega_ref"):
        m.step(1e-3, omega_ref=float("nan"))


# ------------------------------------------------------------------ faults (tunable)

W_HOVER = 757.4823462631  # the x500's hover speed [rad/s]


def test_faults_are_tunable_rows_off_by_default():
    from cosim.fmus.model_description import variables

    rows = {r["name"]: r for r in variables("bldc_motor")}
    for name in ("efficiency", "winding_open", "rotor_stuck", "esc_cutoff"):
        assert rows[name]["causality"] == "parameter" and rows[name]["variability"] == "tunable"
    assert rows["efficiency"]["start"] == 1.0 and rows["winding_open"]["start"] is False
    assert rows["thrust_efficiency"]["causality"] == "output"
    assert P0.efficiency == 1.0 and not (P0.winding_open or P0.rotor_stuck or P0.esc_cutoff)
    # every other row keeps its value reference (the faults are appended)
    names = [r["name"] for r in variables("bldc_motor")]
    assert names.index("omega_dot") == 25 and names[-1] == "thrust_efficiency"


@pytest.mark.parametrize("eta", [1.0, 0.6, 0.0])
def test_efficiency_scales_the_propeller_load(eta):
    # under the ESC at a constant reference the speed holds; the load torque and the current
    # are those of eta K_d: i = (gamma_M w + eta K_d w^2)/K_tau
    m = BldcMotor(P0.with_(omega0=W_HOVER, efficiency=eta))
    out = run(m, 0.4, 1e-3, omega_ref=W_HOVER)
    w = out["omega"]
    assert w == pytest.approx(W_HOVER, rel=1e-9)
    assert out["current"] == pytest.approx((P0.gamma_M * w + eta * P0.K_d * w * w) / P0.K_tau,
                                           rel=1e-7)  # fmt: skip
    assert out["torque"] == pytest.approx(eta * P0.K_d * w * w, rel=1e-7, abs=1e-9)
    assert out["thrust_efficiency"] == eta


def test_efficiency_changed_while_running_and_bitwise_default():
    a, b = BldcMotor(P0.with_(omega0=W_HOVER)), BldcMotor(P0.with_(omega0=W_HOVER))
    b.set_fault(efficiency=1.0)  # 1 multiplies exactly: the intact motor bit for bit
    for _ in range(50):
        a.step(1e-3, omega_ref=800.0)
        b.step(1e-3, omega_ref=800.0)
    assert a.outputs() == b.outputs()
    b.set_fault(efficiency=0.5)
    run(b, 0.3, 1e-3, omega_ref=800.0)
    assert b.outputs()["current"] < 0.6 * a.outputs()["current"]


def test_open_winding_coasts_down_as_the_riccati_solution():
    # i = 0: J w' = -gamma_M w - K_d w^2, so 1/w = (1/w0 + b/a) e^{a t} - b/a with
    # a = gamma_M/J, b = K_d/J
    m = BldcMotor(P0.with_(omega0=W_HOVER))
    m.set_fault(winding_open=1)
    t = 0.3
    out = run(m, t, 1e-3, omega_ref=W_HOVER)
    J = P0.inertia
    a, b = P0.gamma_M / J, P0.K_d / J
    w = 1.0 / ((1.0 / W_HOVER + b / a) * math.exp(a * t) - b / a)
    assert out["omega"] == pytest.approx(w, rel=1e-5)
    assert out["current"] == 0.0 and out["power"] == 0.0
    energy = out["energy"]
    run(m, 0.1, 1e-3, omega_ref=W_HOVER)
    assert m.outputs()["energy"] == energy  # no current, no energy drawn


def test_stuck_rotor_draws_the_stall_current():
    m = BldcMotor(P0.with_(omega0=W_HOVER))
    m.step(1e-3, omega_ref=W_HOVER)
    m.set_fault(rotor_stuck=1)
    out = run(m, 0.3, 1e-3, omega_ref=W_HOVER)
    assert out["omega"] == 0.0 and out["omega_dot"] == 0.0 and out["torque"] == 0.0
    # the ESC's PI winds up to v_supply; L di/dt = v - R i: i = v_supply/R_e
    assert out["voltage"] == P0.v_supply
    assert out["current"] == pytest.approx(P0.v_supply / P0.R_e, rel=1e-9)
    m.set_fault(rotor_stuck=0)  # freed: it spins up again under the ESC
    run(m, 0.3, 1e-3, omega_ref=W_HOVER)
    assert m.outputs()["omega"] > 0.5 * W_HOVER


@pytest.mark.parametrize("mode", [0, 1])
def test_esc_cutoff_shorts_the_windings_and_brakes(mode):
    volts = stationary_voltage(P0, W_HOVER)
    brake = BldcMotor(P0.with_(omega0=W_HOVER, mode=mode))
    coast = BldcMotor(P0.with_(omega0=W_HOVER, mode=mode))
    brake.set_fault(esc_cutoff=1)
    coast.set_fault(winding_open=1)
    brake.step(1e-3, voltage=volts, omega_ref=W_HOVER)
    first = brake.outputs()
    assert first["voltage"] == 0.0 and first["current"] < 0.0  # the back-EMF drives it back
    b = run(brake, 0.2, 1e-3, voltage=volts, omega_ref=W_HOVER)
    c = run(coast, 0.2, 1e-3, voltage=volts, omega_ref=W_HOVER)
    # shorted: tau = J R_e/(K_b K_tau) = 23 ms, so 0.2 s later < 1 % of the speed; the open
    # winding only coasts (drag alone)
    assert b["omega"] < 0.01 * W_HOVER < 0.5 * W_HOVER < c["omega"]
    brake.set_fault(esc_cutoff=0)
    b = run(brake, 0.3, 1e-3, voltage=volts, omega_ref=W_HOVER)
    assert b["omega"] == pytest.approx(W_HOVER, rel=1e-2)  # re-armed


@pytest.mark.parametrize("fault, value, message", [
    ("efficiency", 1.5, "efficiency must be in [0.0, 1.0], got 1.5"),
    ("efficiency", -0.25, "efficiency must be in [0.0, 1.0], got -0.25"),
    ("winding_open", 2, "winding_open must be 0 or 1, got 2"),
])  # fmt: skip
def test_bad_fault_values_are_refused_in_one_line(fault, value, message):
    with pytest.raises(ValueError) as err:
        BldcParams(**{fault: value})
    assert message in str(err.value)
    m = BldcMotor()
    m.set_fault(**{fault: value})  # as a host sets a tunable parameter: refused at the step
    with pytest.raises(ValueError) as err:
        m.step(1e-3)
    assert message in str(err.value) and "\n" not in str(err.value)
    with pytest.raises(ValueError, match="fault must be one of"):
        m.set_fault(R_e=0.2)


# ------------------------------------------------------------------ faults in the FMU (CS, ME)


@pytest.fixture(scope="module")
def motor_fmu(tmp_path_factory):
    from cosim.fmi.cache import extracted
    from cosim.fmi.catalogue import build_fmus

    return str(extracted(build_fmus(tmp_path_factory.mktemp("bldc"), ["bldc_motor"])
                         ["bldc_motor"]))  # fmt: skip


def _me_loop(path, stop, switch_at, fault):
    """Model exchange by hand: explicit Euler from ESC tick to ESC tick (its time events,
    1/8000 s apart), the motor at hover under its ESC; at ``switch_at`` the Boolean fault is
    set in event mode, then fmi2NewDiscreteStates. Returns the rows (t, current, omega) and
    the eventInfo of the switch."""
    import ctypes
    from collections import namedtuple

    from fmpy import read_model_description
    from fmpy.fmi2 import FMU2Model

    event_info = namedtuple("event_info", "newDiscreteStatesNeeded terminateSimulation "
                            "nominalsOfContinuousStatesChanged valuesOfContinuousStatesChanged "
                            "nextEventTimeDefined nextEventTime")  # fmt: skip
    md = read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Model(guid=md.guid, unzipDirectory=path,
                    modelIdentifier=md.modelExchange.modelIdentifier, instanceName="m")
    fmu.instantiate()
    try:
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.setReal([vr["omega0"], vr["omega_ref"]], [W_HOVER, W_HOVER])
        fmu.exitInitializationMode()
        info = event_info(*fmu.newDiscreteStates())
        fmu.enterContinuousTimeMode()
        t, rows, switched = 0.0, [], None
        x_buf, dx_buf = (ctypes.c_double * 3)(), (ctypes.c_double * 3)()
        while t < stop - 1e-12:
            t_next = min(info.nextEventTime if info.nextEventTimeDefined else stop, stop)
            if switched is None and t < switch_at < t_next:
                t_next = switch_at
            fmu.getContinuousStates(x_buf, 3)
            fmu.getDerivatives(dx_buf, 3)
            x = np.ctypeslib.as_array(x_buf, (3,)) + (t_next - t) * np.ctypeslib.as_array(
                dx_buf, (3,))
            fmu.setTime(t_next)
            fmu.setContinuousStates((ctypes.c_double * 3)(*x), 3)
            t = t_next
            fmu.completedIntegratorStep()
            tick = info.nextEventTimeDefined and abs(t - info.nextEventTime) < 1e-12
            now = switched is None and t >= switch_at - 1e-12
            if tick or now:
                fmu.enterEventMode()
                if now:
                    fmu.setBoolean([vr[fault]], [True])
                info = event_info(*fmu.newDiscreteStates())
                if now:
                    switched = info
                fmu.enterContinuousTimeMode()
            i, w = fmu.getReal([vr["current"], vr["omega"]])
            rows.append((t, i, w))
    finally:
        fmu.terminate()
        fmu.freeInstance()
    return np.array(rows), switched


@pytest.mark.parametrize("fault, state", [("winding_open", 1), ("rotor_stuck", 2)])
def test_fault_set_at_an_event_jumps_in_model_exchange(motor_fmu, fault, state):
    rows, info = _me_loop(motor_fmu, 0.06, 0.03, fault)
    assert info.valuesOfContinuousStatesChanged  # the host must re-read the states
    after = rows[rows[:, 0] >= 0.03 - 1e-12]
    before = rows[rows[:, 0] < 0.03 - 1e-12]
    assert np.all(before[:, state] != 0.0)
    assert np.all(after[:, state] == 0.0)  # the jump, then held by the derivatives
    # the co-simulation model with the fault set at the same communication point
    m = BldcMotor(P0.with_(omega0=W_HOVER))
    run(m, 0.03, 1e-3, omega_ref=W_HOVER)
    m.set_fault(**{fault: 1})
    out = run(m, 0.03, 1e-3, omega_ref=W_HOVER)
    other = 2 if state == 1 else 1
    ref = out["omega"] if other == 2 else out["current"]
    # explicit Euler at the 125 us ticks against the step's exponential Rosenbrock sub-steps
    assert after[-1, other] == pytest.approx(ref, rel=2e-2)


def test_efficiency_from_the_start_me_equals_cs(motor_fmu):
    from fmpy import simulate_fmu

    start = {"omega0": W_HOVER, "omega_ref": W_HOVER, "efficiency": 0.6}
    kw = dict(start_values=start, stop_time=0.2, output_interval=1e-3,
              output=["omega", "current", "thrust_efficiency"])  # fmt: skip
    me = simulate_fmu(motor_fmu, fmi_type="ModelExchange", solver="CVode",
                      relative_tolerance=1e-8, **kw)  # fmt: skip
    cs = simulate_fmu(motor_fmu, fmi_type="CoSimulation", **kw)
    assert abs(me["omega"][-1] - cs["omega"][-1]) < 1e-3
    assert abs(me["current"][-1] - cs["current"][-1]) < 3e-4
    assert me["thrust_efficiency"][-1] == cs["thrust_efficiency"][-1] == 0.6
    # the ESC holds the speed with 60 % of the propeller's load: the stationary current
    w = cs["omega"][-1]
    assert cs["current"][-1] == pytest.approx((P0.gamma_M * w + 0.6 * P0.K_d * w * w)
                                              / P0.K_tau, rel=1e-4)  # fmt: skip
