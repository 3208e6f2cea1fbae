"""Flatness inverse dynamics: analytic cases, consistency of the exact derivatives, agreement
with the controller's closed form, and the open-loop round trip through the forward body."""

import math

import numpy as np
import pytest

from cosim import trajectory
from cosim.models.bldc import BldcParams, stationary_voltage
from cosim.models.controller import reference_attitude
from cosim.models.flatness import from_trajectory, inverse_dynamics
from cosim.models.multirotor import MultirotorBody, hexa_x500, x500
from cosim.trajectory import missions

AF = x500()


def lissajous(t, amp=(1.0, 0.6, 0.4, 0.8), freq=(0.9, 1.3, 0.7, 0.5)):
    """Flat outputs a_i sin(w_i t) for x, y, z, psi with their exact derivatives 0..6."""
    t = np.asarray(t, dtype=float)
    d = np.empty((7, 4, t.size))
    for ax in range(4):
        a, w = amp[ax], freq[ax]
        for k in range(7):
            d[k, ax] = a * w**k * np.sin(w * t + k * math.pi / 2)
    return d


def planned(t, period=0.125, dist=(1.0, -0.5, 0.8, 0.5)):
    return np.stack([trajectory.plan(dd, period=period).derivatives(t) for dd in dist], axis=1)


def test_hover_is_mg_and_hover_speeds_and_stationary_voltage():
    d = np.zeros((7, 4, 3))
    d[0, 3] = 0.4  # any constant yaw
    motor = BldcParams()
    fs = inverse_dynamics(d, AF, motor)
    assert np.allclose(fs.thrust, AF.mass * AF.gravity, rtol=1e-14)
    assert np.allclose(fs.rotor_speed, AF.hover_omega(), rtol=1e-12)
    assert np.allclose(fs.voltage, stationary_voltage(motor, AF.hover_omega()), rtol=1e-12)
    assert np.allclose(fs.yaw, 0.4) and np.allclose(fs.roll, 0) and np.allclose(fs.pitch, 0)
    assert np.allclose(fs.body_rates, 0.0, atol=1e-15)


def test_constant_acceleration_tilts_by_atan_a_over_g():
    a = 3.0
    d = np.zeros((7, 4, 1))
    d[2, 0] = a
    fs = inverse_dynamics(d, AF)
    assert fs.pitch[0] == pytest.approx(math.atan2(a, AF.gravity), rel=1e-12)
    assert fs.thrust[0] == pytest.approx(AF.mass * math.hypot(a, AF.gravity), rel=1e-12)


def test_constant_yaw_rate_gives_pure_r():
    d = np.zeros((7, 4, 5))
    d[1, 3] = 0.7
    d[0, 3] = np.linspace(0, 1, 5)
    fs = inverse_dynamics(d, AF)
    assert np.allclose(fs.body_rates, [[0.0], [0.0], [0.7]], atol=1e-14)


def test_exact_derivatives_agree_with_finite_differences():
    t = np.linspace(0.0, 4.0, 40001)
    h = t[1] - t[0]
    motor = BldcParams()
    fs = inverse_dynamics(lissajous(t), AF, motor)
    pairs = [
        (fs.rotor_speed, fs.rotor_acceleration),
        (fs.rotor_acceleration, fs.rotor_jerk),
        (fs.body_rates, fs.body_acceleration),
        (fs.body_acceleration, fs.body_jerk),
        (fs.torque, fs.torque_dot),
        (fs.torque_dot, fs.torque_ddot),
        (fs.thrust, fs.thrust_dot),
        (fs.current, fs.current_dot),
    ]
    for f, df in pairs:
        fd = np.gradient(f, h, axis=-1)[..., 5:-5]
        exact = df[..., 5:-5]
        assert np.max(np.abs(fd - exact)) <= 1e-5 * max(1.0, np.max(np.abs(exact)))


def test_matches_the_controller_closed_form():
    t = np.linspace(0.0, 6.0, 13)
    d = lissajous(t)
    fs = inverse_dynamics(d, AF)
    for k in range(t.size):
        tv = d[2, :3, k] + np.array([0.0, 0.0, AF.gravity])
        cols, om, dom = reference_attitude(
            tuple(tv), tuple(d[3, :3, k]), tuple(d[4, :3, k]), d[0, 3, k], d[1, 3, k], d[2, 3, k]
        )
        assert np.allclose(np.array(cols).T, fs.rotation[k], atol=1e-13)
        assert np.allclose(om, fs.body_rates[:, k], atol=1e-12)
        assert np.allclose(dom, fs.body_acceleration[:, k], atol=1e-12)


def open_loop(af, d_of_t, duration, dt=1e-3):
    """Feed the inverse-dynamics rotor speeds (at each step's midpoint) to the forward body."""
    n = int(round(duration / dt))
    tm = (np.arange(n) + 0.5) * dt
    w = inverse_dynamics(d_of_t(tm), af).rotor_speed
    d0 = d_of_t(np.array([0.0]))
    fs0 = inverse_dynamics(d0, af)
    body = MultirotorBody(af)
    q = fs0.quaternion[:, 0]
    pos, vel, om = d0[0, :3, 0], d0[1, :3, 0], fs0.body_rates[:, 0]
    body.set_state(**dict(zip(("x", "y", "z"), pos, strict=True)),
                   **dict(zip(("vx", "vy", "vz"), vel, strict=True)),
                   **dict(zip(("qw", "qx", "qy", "qz"), q, strict=True)),
                   **dict(zip(("p", "q", "r"), om, strict=True)))  # fmt: skip
    err = 0.0
    tk = np.arange(1, n + 1) * dt
    ref = d_of_t(tk)
    for k in range(n):
        body.step(dt, **{f"omega_{i + 1}": w[i, k] for i in range(af.n_rotors)})
        o = body.outputs()
        err = max(err, math.dist((o["x"], o["y"], o["z"]), ref[0, :3, k]))
    return err


@pytest.mark.parametrize("af", [x500(), hexa_x500()], ids=["quad_x", "hexa_x"])
def test_round_trip_open_loop_lissajous(af):
    assert open_loop(af, lissajous, 2.0) <= 1e-3


def test_round_trip_open_loop_planned_2s_move():
    """A 2 s smooth move (the planner's family with P = 0.125 s) on all four axes."""
    assert open_loop(AF, planned, 2.0) <= 1e-3


def test_cube_mission_is_feasible_with_smooth_rotor_speeds():
    traj = missions.cube_mission()
    t = np.linspace(0.0, traj.duration, 20001)
    motor = BldcParams()
    fs = from_trajectory(traj, t, AF, motor)
    assert np.all(fs.feasible(AF, motor))
    # pop is continuous, so rotor jerk ω̈ is continuous: no jump between neighbouring samples
    # bigger than what its own derivative allows (bounded by max|ω̈| · 5 dt-scale)
    jumps = np.max(np.abs(np.diff(fs.rotor_jerk, axis=1)))
    assert jumps < 0.05 * np.max(np.abs(fs.rotor_jerk))


def test_invalid_shape_and_anisotropic_drag():
    with pytest.raises(ValueError, match="derivs"):
        inverse_dynamics(np.zeros((5, 4, 3)), AF)
    with pytest.raises(ValueError, match="drag"):
        inverse_dynamics(np.zeros((7, 4, 3)), x500(drag=(0.1, 0.1, 0.3)))
    d = np.zeros((7, 4, 1))
    d[2, 2] = -AF.gravity  # free fall: no thrust direction
    with pytest.raises(ValueError, match="thrust"):
        inverse_dynamics(d, AF)
