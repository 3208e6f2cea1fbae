"""3D overhead crane: energy conservation, pendulum frequency (small and large amplitude),
relative equilibrium under constant acceleration, force/acceleration mode consistency,
hoisting kinematics, Table 1 metrics, parameter validation."""

import math

import numpy as np
import pytest
from scipy.special import ellipk

from cosim.models.crane import Crane, CraneParams, crane_metrics, simulate_feedforward


def swing_energy(c):
    """Mechanical energy above the hanging-at-rest level."""
    p = c.params
    return c.mechanical_energy() + p.payload_mass * p.gravity * c.state[4]


def test_undamped_pendulum_conserves_energy_over_100_periods():
    p = CraneParams(alpha0=0.3, beta0=-0.2, alpha_dot0=0.4, beta_dot0=0.9)
    c = Crane(p)
    e0 = swing_energy(c)
    periods = 100
    t_end = periods * 2 * math.pi / p.omega0
    dt = 0.01
    worst = 0.0
    for _ in range(int(t_end / dt) + 1):
        c.step(dt)
        worst = max(worst, abs(swing_energy(c) - e0))
    assert worst / e0 <= 1e-6
    assert max(abs(c.state[6]), abs(c.state[8])) > 0.05  # it really swung in 3D


def zero_crossing_period(c, seconds, dt):
    times, prev = [], c.state[6]
    for k in range(int(seconds / dt)):
        c.step(dt)
        a = c.state[6]
        if prev < 0.0 <= a:  # upward crossing, linear interpolation
            times.append((k + prev / (prev - a)) * dt)
        prev = a
    return float(np.mean(np.diff(times)))


@pytest.mark.parametrize("length", [0.3, 0.5, 1.0])
def test_small_angle_frequency_is_sqrt_g_over_L(length):
    p = CraneParams(length=length, alpha0=1e-4)
    period = zero_crossing_period(Crane(p), 20 * 2 * math.pi / p.omega0, 1e-3)
    assert 2 * math.pi / period == pytest.approx(math.sqrt(9.81 / length), rel=1e-6)


def test_large_amplitude_period_is_the_elliptic_integral():
    theta0 = 1.0
    p = CraneParams(alpha0=theta0)
    period = zero_crossing_period(Crane(p), 10 * 2 * math.pi / p.omega0, 1e-3)
    exact = 4.0 * ellipk(math.sin(theta0 / 2) ** 2) / p.omega0
    assert period == pytest.approx(exact, rel=1e-6)


def test_constant_acceleration_relative_equilibrium():
    """Under a constant rail acceleration a the payload hangs still at α = -atan(a/g)."""
    a = 1.5
    p = CraneParams(alpha0=-math.atan2(a, 9.81))
    c = Crane(p)
    for _ in range(300):
        c.step(0.01, ax=a, ay=0.0)
    o = c.outputs()
    assert o["alpha"] == pytest.approx(p.alpha0, abs=1e-9)
    assert abs(o["beta"]) < 1e-12
    assert o["x_rail"] == pytest.approx(0.5 * a * 3.0**2, rel=1e-12)
    # the rail drive pushes rail, cart and payload plus friction
    tot = p.rail_mass + p.cart_mass + p.payload_mass
    assert o["force_x"] == pytest.approx(tot * a + p.friction_x * a * 3.0, rel=1e-9)


def replay_error(dt, seconds=1.0):
    """Drive a crane by forces, replay its rail/cart accelerations (mean over each step) in
    acceleration mode; return the final state differences and the worst drive-force error."""
    cf = Crane(CraneParams(mode=1))
    ca = Crane(CraneParams(mode=0))
    worst_force = 0.0
    for k in range(int(round(seconds / dt))):
        t = k * dt
        f = {"fx": 30.0 * math.sin(3 * t), "fy": 20.0 * math.cos(2 * t) - 20.0}
        cf.inputs.update(f)
        o0 = cf.outputs()
        cf.step(dt, **f)
        o1 = cf.outputs()
        ca.step(dt, ax=0.5 * (o0["ax_rail"] + o1["ax_rail"]),
                ay=0.5 * (o0["ay_cart"] + o1["ay_cart"]))  # fmt: skip
        ca.inputs.update(ax=o1["ax_rail"], ay=o1["ay_cart"])
        worst_force = max(worst_force, abs(ca.outputs()["force_x"] - f["fx"]))
    return np.array([ca.state[i] - cf.state[i] for i in (0, 2, 6, 8)]), worst_force


def test_force_mode_and_acceleration_mode_agree():
    """Same motion up to the O(dt²) error of the replay (halving dt divides it by 4), and
    the drive forces the acceleration mode reports are the applied ones."""
    e1, f1 = replay_error(1e-3)
    e2, f2 = replay_error(5e-4)
    assert np.max(np.abs(e2)) < 5e-5
    big = np.abs(e1) > 1e-7
    assert np.all((np.abs(e1[big] / e2[big]) > 3.5) & (np.abs(e1[big] / e2[big]) < 4.5))
    assert f2 < 0.05  # of 30 N


def test_hoisting_without_swing_follows_the_cable():
    c = Crane(CraneParams(length=0.5))
    for _ in range(100):
        c.step(0.01, ar=0.2)
    o = c.outputs()
    assert o["length"] == pytest.approx(0.5 + 0.5 * 0.2 * 1.0, rel=1e-12)
    assert o["payload_z"] == pytest.approx(-o["length"], rel=1e-12)
    assert o["theta"] == 0.0


def test_plan_period_equal_to_the_pendulum_period_leaves_no_residual_swing():
    """The smooth family's windows (P, 2P, 4P, 8P) all vanish in frequency at 2π/P: with
    P = 2π/ω₀ the move leaves (almost, the model is nonlinear) no swing; detuned, it does."""
    import cosim.trajectory as traj

    p = CraneParams()
    t0 = 2 * math.pi / p.omega0
    res = {}
    for name, period in (("tuned", t0), ("detuned", 0.7 * t0)):
        prof = traj.plan(0.6, period=period)
        t = np.arange(0.0, prof.duration + 3.0, 2e-3)
        d = prof.derivatives(t)
        out = simulate_feedforward(p, t, d[2], 0.5 * d[2])
        res[name] = crane_metrics(t, out["theta"], out["payload_x"], out["payload_y"], d[0],
                                  0.5 * d[0], out["force_x"], out["force_y"],
                                  t_end=prof.duration)  # fmt: skip
    assert res["tuned"].residual_swing < 0.01 * res["detuned"].residual_swing
    assert res["detuned"].residual_swing > 1e-5
    assert res["tuned"].max_error_x < 0.01 and res["tuned"].torque_cost > 0.0


def test_metrics_on_known_signals():
    t = np.linspace(0.0, 2.0, 2001)
    theta = 0.1 * np.sin(2 * np.pi * t) * (t < 1.0) + 0.01 * (t >= 1.0)
    m = crane_metrics(t, theta, t + 0.002, 2 * t, t, 2 * t - 0.003, 2 * np.ones_like(t),
                      np.zeros_like(t), t_end=1.0)  # fmt: skip
    assert m.max_theta == pytest.approx(0.1, rel=1e-6)
    assert m.max_error_x == pytest.approx(0.002)
    assert m.max_error_y == pytest.approx(0.003)
    assert m.torque_cost == pytest.approx(4.0 * 2.0)
    assert m.residual_swing == pytest.approx(0.01)
    with pytest.raises(ValueError, match="theta"):
        crane_metrics(t, theta[:-1], t, t, t, t)


@pytest.mark.parametrize(
    "field,value",
    [("payload_mass", -1.0), ("length", float("nan")), ("mode", 3), ("cart_mass", -0.1),
     ("alpha0", 2.0), ("gravity", 0.0)],
)  # fmt: skip
def test_invalid_parameters_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        CraneParams(**{field: value})


def test_cable_too_short_stops_cleanly():
    c = Crane(CraneParams(length=0.1, length_min=0.05))
    with pytest.raises(ValueError, match="length_min"):
        for _ in range(100):
            c.step(0.01, ar=-1.0)
