"""Multirotor rigid body and mixer: hover equilibrium, free fall, torque-free rotation,
allocation round trip, saturation priorities, drag, parameter validation; the air's forces
(rotor drag, rolling moment, body drag) against their formulas and analytic solutions."""

import math

import numpy as np
import pytest

from cosim.models.mixer import Mixer
from cosim.models.multirotor import Aerodynamics, Airframe, MultirotorBody, hexa_x500, x500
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


# ------------------------------------------------------------------ the air


def test_the_x500s_air_is_the_gazebo_models():
    """The defaults: PX4's x500 Gazebo model (rotorDragCoefficient, rollingMomentCoefficient,
    the rotor links' height) and the issue's figure, 0.41 N of rotor drag at 1.7 m/s."""
    a = Aerodynamics()
    assert (a.rotor_drag, a.rolling_moment, a.rotor_height) == (8.06428e-05, 1e-06, 0.06)
    assert a.air_density == 1.225
    assert 4 * x500().hover_omega() * a.rotor_drag * 1.7 == pytest.approx(0.41, abs=0.01)


def test_drag_force_and_torques_at_a_known_airspeed():
    """Level, at hover speeds, moving at 1.7 m/s along body x: every term by its formula —
    the rotor drag -4|w|c v, the body drag -1/2 rho C_D A v^2, the hubs' height pitching the
    body (h times the rotor drag), the rolling moment -4|w| mu v about x."""
    af, a = x500(z0=10.0), Aerodynamics()
    body = MultirotorBody(af, aero=a)
    w, v = af.hover_omega(), 1.7
    body.set_state(vx=v)
    body.step(1e-9, **speeds(body, [w] * 4))  # outputs of this state (the step is negligible)
    rotor = -4 * w * a.rotor_drag * v
    bluff = -0.5 * a.air_density * a.drag_area[0] * v * v
    fx, fy, fz = body.air_force()
    assert fx == pytest.approx(rotor + bluff, rel=1e-6)
    assert abs(fy) < 1e-9 and abs(fz) < 1e-9
    d = body.derived()
    assert d["ax"] == pytest.approx((rotor + bluff) / af.mass, rel=1e-6)
    assert d["az"] == pytest.approx(0.0, abs=1e-6)  # the thrust still holds the weight
    assert d["sfx"] == pytest.approx(fx / af.mass, rel=1e-6)  # what the accelerometer reads
    assert d["q_dot"] == pytest.approx(a.rotor_height * rotor / af.inertia[1], rel=1e-6)
    assert d["p_dot"] == pytest.approx(-4 * w * a.rolling_moment * v / af.inertia[0], rel=1e-6)
    assert abs(d["r_dot"]) < 1e-9  # the four hubs' moments about z cancel


def test_rotor_drag_decays_a_horizontal_glide_exponentially():
    """Rotor drag alone (hubs at the centre of mass, no rolling moment, no body drag), level at
    hover speeds: m v' = -4 w c v, so v = v0 e^(-t/tau), x = v0 tau (1 - e^(-t/tau)) with
    tau = m / (4 w c) (8.2 s for the x500); checked to RK4's accuracy, in two directions."""
    af = x500(z0=10.0)
    a = Aerodynamics(rotor_height=0.0, rolling_moment=0.0, drag_area=(0.0, 0.0, 0.0))
    w = af.hover_omega()
    tau = af.mass / (4 * w * a.rotor_drag)
    body = MultirotorBody(af, aero=a)
    body.set_state(vx=1.5, vy=-0.8)
    for _ in range(3000):
        body.step(1e-3, **speeds(body, [w] * 4))
    o, t = body.outputs(), 3.0
    for axis, v0 in (("x", 1.5), ("y", -0.8)):
        assert o["v" + axis] == pytest.approx(v0 * math.exp(-t / tau), rel=1e-9)
        assert o[axis] == pytest.approx(v0 * tau * (1 - math.exp(-t / tau)), rel=1e-9)
    assert o["z"] == pytest.approx(10.0, abs=1e-9)
    for k in ("roll", "pitch", "p", "q", "r"):
        assert abs(o[k]) < 1e-9, k


def test_body_drag_gives_the_terminal_velocity_of_a_falling_body():
    """Rotors stopped (no thrust, no rotor drag), falling level: m v' = -m g + 1/2 rho C_D A v^2
    has v(t) = -v_t tanh(g t / v_t), v_t = sqrt(2 m g / (rho C_D A)) (10.5 m/s for the x500),
    and z(t) = z0 - (v_t^2 / g) ln cosh(g t / v_t)."""
    af, a = x500(z0=100.0), Aerodynamics()
    vt = math.sqrt(2 * af.mass * af.gravity / (a.air_density * a.drag_area[2]))
    body = MultirotorBody(af, aero=a)
    for _ in range(400):
        body.step(1e-2, **speeds(body, [0.0] * 4))
    o, t = body.outputs(), 4.0
    assert o["vz"] == pytest.approx(-vt * math.tanh(af.gravity * t / vt), rel=1e-9)
    assert o["z"] == pytest.approx(
        100.0 - vt**2 / af.gravity * math.log(math.cosh(af.gravity * t / vt)), rel=1e-9
    )
    assert body.air_force()[2] == pytest.approx(0.5 * a.air_density * a.drag_area[2] * o["vz"] ** 2)


def test_without_air_the_body_is_what_it_was():
    """aero=None and Aerodynamics with every coefficient 0 are the same body, bit for bit."""
    zero = Aerodynamics(rotor_drag=0.0, rolling_moment=0.0, drag_area=(0.0, 0.0, 0.0))
    outs = []
    for aero in (None, zero):
        body = MultirotorBody(x500(), aero=aero)
        for k in range(200):
            body.step(1e-3, omega_1=700 + k, omega_2=720, omega_3=710, omega_4=705)
        outs.append(body.outputs())
    assert outs[0] == outs[1]


@pytest.mark.parametrize(
    "field,value",
    [("rotor_drag", -1e-5), ("rolling_moment", float("nan")), ("rotor_height", float("inf")),
     ("drag_area", (0.1, -0.1, 0.0)), ("air_density", -1.0)],
)  # fmt: skip
def test_invalid_air_parameters_name_the_field(field, value):
    with pytest.raises(ValueError, match=field.replace("drag_area", r"drag_area\[2\]")):
        Aerodynamics(**{field: value})


# ------------------------------------------------------------------ propeller efficiency, wind


def test_thrust_efficiency_scales_each_rotors_thrust_and_torque():
    af = x500()
    body = MultirotorBody(af)
    w = [700.0, 720.0, 740.0, 760.0]
    body.step(1e-3, **speeds(body, w))
    intact = body.wrench()
    eta = [1.0, 1.0, 0.6, 1.0]
    body.step(1e-3, **speeds(body, w), **{f"thrust_efficiency_{i + 1}": eta[i] for i in range(4)})
    # the mixer on eta_i w_i^2: the same wrench as speeds sqrt(eta_i) w_i
    ref = Mixer(af).wrench([math.sqrt(e) * x for e, x in zip(eta, w, strict=True)])
    assert body.wrench() == pytest.approx(ref, rel=1e-12, abs=1e-12)
    assert body.wrench()[0] < intact[0]
    # back to 1: bit for bit the intact wrench (1 multiplies exactly)
    body.step(1e-3, thrust_efficiency_3=1.0)
    assert body.wrench() == intact


def test_a_rotor_at_reduced_efficiency_rolls_and_pitches_the_hover():
    af = x500(z0=10.0)
    body = MultirotorBody(af)
    hover = af.hover_omega()
    for _ in range(300):
        body.step(1e-3, **speeds(body, [hover] * 4), thrust_efficiency_3=0.6)
    out = body.outputs()
    assert out["z"] < 10.0  # lost thrust: it sinks
    assert abs(out["roll"]) > 1e-3 and abs(out["pitch"]) > 1e-3  # rotor 3 sits off both axes


@pytest.mark.parametrize("value, message", [
    (1.5, "thrust_efficiency_2 must be in [0.0, 1.0], got 1.5"),
    (-0.1, "thrust_efficiency_2 must be in [0.0, 1.0], got -0.1"),
])  # fmt: skip
def test_thrust_efficiency_out_of_range_is_refused(value, message):
    body = MultirotorBody(x500())
    with pytest.raises(ValueError) as err:
        body.step(1e-3, thrust_efficiency_2=value)
    assert message in str(err.value)


def test_wind_makes_the_airspeed_v_minus_wind():
    # a body moving with the air (v = wind) feels no air at all; at rest in that wind it feels
    # what it feels moving at -wind in still air
    from cosim.models.multirotor import Aerodynamics

    af = x500(z0=10.0)
    hover = [af.hover_omega()] * 4
    wind = {"wind_x": 3.0, "wind_y": -1.5, "wind_z": 0.5}
    with_air = MultirotorBody(af, aero=Aerodynamics())
    with_air.set_state(vx=3.0, vy=-1.5, vz=0.5)
    with_air.step(1e-3, **speeds(with_air, hover), **wind)
    still = MultirotorBody(af)  # no air at all
    still.set_state(vx=3.0, vy=-1.5, vz=0.5)
    still.step(1e-3, **speeds(still, hover))
    assert with_air.air_force() == pytest.approx((0.0, 0.0, 0.0), abs=1e-3)
    assert with_air.state == pytest.approx(still.state, abs=1e-9)
    at_rest = MultirotorBody(af, aero=Aerodynamics())
    at_rest.step(1e-3, **speeds(at_rest, hover), **wind)
    moving = MultirotorBody(af, aero=Aerodynamics())
    moving.set_state(vx=-3.0, vy=1.5, vz=-0.5)
    moving.step(1e-3, **speeds(moving, hover))
    assert at_rest.air_force() == pytest.approx(moving.air_force(), rel=1e-3)
    assert at_rest.air_force()[0] > 0.1  # pushed downwind (+x)
    with pytest.raises(ValueError, match="unknown input 'wind_q'"):
        at_rest.step(1e-3, wind_q=1.0)
