"""Multirotor rigid body and mixer: hover equilibrium, free fall, torque-free rotation,
allocation round trip, saturation priorities, drag, parameter validation."""

import math

import numpy as np
import pytest

from cosim.models.mixer import Mixer
from cosim.models.multirotor import Airframe, MultirotorBody, hexa_x500, x500
from cosim.models.rotation import euler_to_quat, quat_to_euler, quat_to_matrix

AIRFRAMES = {"quad_x": x500(yaw0=0.7, z0=5.0), "hexa_x": hexa_x500(yaw0=-1.2)}


def speeds(body, w):
    return {f"omega_{i + 1}": w[i] for i in range(body.airframe.n_rotors)}


@pytest.mark.parametrize("name", AIRFRAMES)
def test_hover_mixer_speeds_hold_the_body_still(name):
    af = AIRFRAMES[name]
    body = MultirotorBody(af)
    w = body.mixer.rotor_speeds(af.mass * af.gravity, 0.0, 0.0, 0.0)
    assert not body.mixer.saturated
    assert w == pytest.approx([af.hover_omega()] * af.n_rotors, rel=1e-12)
    start = body.outputs()
    for _ in range(5000):
        body.step(1e-3, **speeds(body, w))
    end = body.outputs()
    for k in ("x", "y", "z", "qw", "qx", "qy", "qz"):
        assert end[k] == pytest.approx(start[k], abs=1e-9), k
    for k in ("vx", "vy", "vz", "p", "q", "r"):
        assert abs(end[k]) < 1e-9, k
    assert end["yaw"] == pytest.approx(af.yaw0, abs=1e-9)


def test_free_fall_is_parabolic():
    body = MultirotorBody(x500(z0=100.0))
    for _ in range(200):
        body.step(0.01, **speeds(body, [0.0] * 4))
    o = body.outputs()
    assert o["z"] == pytest.approx(100.0 - 0.5 * 9.81 * 2.0**2, abs=1e-9)
    assert o["vz"] == pytest.approx(-9.81 * 2.0, abs=1e-9)


def test_torque_free_rotation_conserves_energy_and_angular_momentum():
    af = x500(inertia=(0.02, 0.03, 0.05), gravity=9.81)
    body = MultirotorBody(af)
    body.set_state(p=1.0, q=0.2, r=-0.5)  # near the intermediate axis: tumbling
    J = np.diag(af.inertia)

    def invariants():
        s = body.state
        om = np.array(s[10:13])
        R = np.array(quat_to_matrix(tuple(s[6:10])))
        return 0.5 * om @ J @ om, R @ (J @ om)

    e0, h0 = invariants()
    for _ in range(10000):
        body.step(1e-3, **speeds(body, [0.0] * 4))
    e1, h1 = invariants()
    assert e1 == pytest.approx(e0, rel=1e-8)
    assert np.allclose(h1, h0, rtol=0, atol=1e-8 * np.linalg.norm(h0))
    assert math.fsum(c * c for c in body.state[6:10]) == pytest.approx(1.0, abs=1e-14)


def test_constant_yaw_torque_spins_up_linearly():
    af = x500()
    body = MultirotorBody(af)
    tz = 0.01
    w = body.mixer.rotor_speeds(af.mass * af.gravity, 0.0, 0.0, tz)
    _, tx, ty, tz_real = body.mixer.wrench(np.array(w))
    assert tz_real == pytest.approx(tz, rel=1e-12)
    for _ in range(1000):
        body.step(1e-3, **speeds(body, w))
    o = body.outputs()
    assert o["r"] == pytest.approx(tz / af.inertia[2] * 1.0, rel=1e-9)
    assert o["yaw"] == pytest.approx(0.5 * tz / af.inertia[2] * 1.0**2, rel=1e-9)
    assert abs(o["z"]) < 1e-9


def test_linear_drag_decays_velocity_exponentially():
    d = 0.3
    af = x500(drag=(d, d, d))
    body = MultirotorBody(af)
    body.set_state(vx=2.0)
    w = [af.hover_omega()] * 4
    for _ in range(2000):
        body.step(1e-3, **speeds(body, w))
    o = body.outputs()
    k = d / af.mass
    assert o["vx"] == pytest.approx(2.0 * math.exp(-k * 2.0), rel=1e-9)
    assert o["x"] == pytest.approx(2.0 / k * (1 - math.exp(-k * 2.0)), rel=1e-9)


@pytest.mark.parametrize("name", AIRFRAMES)
def test_mixer_round_trip_when_unsaturated(name):
    af = AIRFRAMES[name]
    mixer = Mixer(af)
    rng = np.random.default_rng(1)
    for _ in range(50):
        u = np.array(
            [af.mass * af.gravity * rng.uniform(0.8, 1.2), *rng.uniform(-0.3, 0.3, 2),
             rng.uniform(-0.03, 0.03)]
        )  # fmt: skip
        w = mixer.rotor_speeds(*u)
        if not mixer.saturated:
            assert np.allclose(mixer.wrench(np.array(w)), u, rtol=1e-10, atol=1e-12)


def test_mixer_saturation_keeps_roll_pitch_and_sacrifices_yaw():
    af = x500()
    mixer = Mixer(af)
    thrust, tx, ty, tz = af.mass * af.gravity, 0.4, -0.2, 0.5  # yaw far beyond authority
    w = np.array(mixer.rotor_speeds(thrust, tx, ty, tz))
    assert mixer.saturated
    assert np.all(w >= af.omega_min - 1e-9) and np.all(w <= af.omega_max + 1e-9)
    t, rx, ry, rz = mixer.wrench(w)
    assert (rx, ry, t) == pytest.approx((tx, ty, thrust), rel=1e-9)
    assert 0.0 < rz < tz


def test_mixer_saturation_shifts_thrust_before_cutting_roll():
    af = x500()
    mixer = Mixer(af)
    thrust = 4 * af.k_T * af.omega_max**2 * 0.98  # almost full throttle
    w = np.array(mixer.rotor_speeds(thrust, 1.0, 0.0, 0.0))
    assert mixer.saturated
    t, rx, ry, _ = mixer.wrench(w)
    assert rx == pytest.approx(1.0, rel=1e-9) and abs(ry) < 1e-9
    assert t < thrust


def test_hexa_layout_alternates_spin_and_balances():
    af = hexa_x500()
    angles = np.array(af.rotor_angles_deg) % 360
    order = np.argsort(angles)
    spins = np.array(af.spin)[order]
    assert np.all(spins[:-1] != spins[1:])
    m = Mixer(af).matrix
    assert np.allclose(m[1:].sum(axis=1), 0.0, atol=1e-18)


def test_euler_quaternion_round_trip():
    for rpy in [(0.1, -0.2, 0.3), (-1.0, 0.5, 3.0), (0.0, 0.0, -2.5)]:
        assert quat_to_euler(euler_to_quat(*rpy)) == pytest.approx(rpy, abs=1e-12)


def test_bit_identical_repeat():
    outs = []
    for _ in range(2):
        body = MultirotorBody()
        for k in range(300):
            body.step(1e-3, omega_1=700 + k, omega_2=720, omega_3=710, omega_4=705)
        outs.append(body.outputs())
    assert outs[0] == outs[1]


@pytest.mark.parametrize(
    "field,value",
    [("mass", -1.0), ("mass", float("nan")), ("inertia", (0.1, 0.0, 0.1)), ("layout", "octo"),
     ("k_T", 0.0), ("drag", (0.1, -0.1, 0.0)), ("spin", (1, 1, 1, 1, 1)),
     ("omega_min", 2000.0)],
)  # fmt: skip
def test_invalid_parameters_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        Airframe(**{field: value})


def test_unknown_input_is_rejected():
    body = MultirotorBody()
    with pytest.raises(ValueError, match="omega_5"):
        body.step(1e-3, omega_5=1.0)
