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
