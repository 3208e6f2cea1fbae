"""The multirotor body's ground contact (fmus/multirotor_body/multirotor_body.c): at rest it
stays put exactly, the accelerometer reads g, a touchdown shows in it and ends at rest, friction
holds the vehicle against loads below the Coulomb limit and lets it slide above; the flying
scenarios do not touch the ground (their results are those without it)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.models.multirotor import GroundContact, MultirotorBody, x500


def hover_omega(af):
    return math.sqrt(af.mass * af.gravity / (af.n_rotors * af.k_T))


def test_rest_is_exact_and_does_not_drift():
    g = GroundContact()
    af = x500()
    b = MultirotorBody(af, g)
    z_rest = g.z_ground - g.gear_z - af.mass * af.gravity / (4 * g.stiffness)
    assert b.state[2] == pytest.approx(z_rest, abs=1e-15) == b.rest_height()
    d = b.derived()
    assert d["sfz"] == pytest.approx(af.gravity, rel=1e-12)  # the accelerometer reads +g (FLU)
    assert d["contact_force"] == pytest.approx(af.mass * af.gravity, rel=1e-12)
    start = np.array(b.state)
    for _ in range(60_000):  # one minute at 1 ms
        b.step(0.001)
    assert np.max(np.abs(np.array(b.state) - start)) < 1e-12


def test_rest_on_a_raised_ground_with_a_yaw():
    g = GroundContact(z_ground=3.0)
    b = MultirotorBody(x500(yaw0=1.0), g)
    for _ in range(5000):
        b.step(0.001)
    assert b.state[2] == pytest.approx(b.rest_height(), abs=1e-12)
    assert b.outputs()["yaw"] == pytest.approx(1.0, abs=1e-12)


def test_touchdown_shows_in_the_accelerometer_and_ends_at_rest():
    af = x500(z0=0.5)  # feet 0.27 m above the ground: a drop at about 2.3 m/s
    b = MultirotorBody(af, GroundContact())
    sf, z = [], []
    for _ in range(3000):
        b.step(0.001)
        sf.append(b.derived()["sfz"])
        z.append(b.state[2])
    sf = np.array(sf)
    assert np.all(np.abs(sf[:150]) < 1e-9)  # free fall: the accelerometer reads nothing
    assert sf.max() > 5 * af.gravity  # the impact
    # from rest to rest: the accelerometer's integral is gravity's, g T (dv = (sf - g) dt); the
    # impact itself carries the fall's momentum, v = sqrt(2 g h) with h the feet's height
    assert np.sum(sf) * 0.001 == pytest.approx(af.gravity * 3.0, rel=0.02)
    h = 0.5 + GroundContact().gear_z
    hit = np.argmax(sf > 1e-9)
    assert np.sum(sf[hit : hit + 300]) * 0.001 == pytest.approx(
        math.sqrt(2 * af.gravity * h) + 0.3 * af.gravity, rel=0.05
    )
    assert z[-1] == pytest.approx(b.rest_height(), abs=1e-6)
    assert abs(b.state[5]) < 1e-6


def test_takeoff_leaves_the_ground():
    af = x500()
    b = MultirotorBody(af, GroundContact())
    w = 1.1 * hover_omega(af)
    for _ in range(1000):
        b.step(0.001, **{f"omega_{i}": w for i in range(1, 5)})
    d = b.derived()
    assert d["contact_force"] == 0.0 and b.state[2] > b.rest_height() + 0.05
    assert d["sfz"] == pytest.approx(4 * af.k_T * w * w / af.mass, rel=1e-9)


def test_friction_holds_below_the_coulomb_limit_and_slides_above():
    """A constant yaw torque from idling rotors (1, 2 faster: a net clockwise torque) below the
    limit: the vehicle creeps at torque / viscous damping, no more; a pushing tilt above mu N
    slides it."""
    af = x500()
    g = GroundContact()
    b = MultirotorBody(af, g)
    slow, fast = 100.0, 130.0
    speeds = {"omega_1": fast, "omega_2": fast, "omega_3": slow, "omega_4": slow}
    for _ in range(5000):
        b.step(0.001, **speeds)
    torque = 2 * af.k_Q * (fast**2 - slow**2)  # about body z
    r2 = g.gear_x**2 + g.gear_y**2
    creep = torque / (4 * g.viscosity * r2)  # rad/s
    assert abs(b.state[12]) == pytest.approx(creep, rel=0.05)
    assert creep < 1e-3
    # tilted thrust pushing sideways harder than the friction: it slides
    s = GroundContact(friction=0.05)
    b = MultirotorBody(x500(), s)
    b.set_state(qw=math.cos(0.05), qx=math.sin(0.05))  # 5.7 deg roll
    w = 0.9 * hover_omega(af)
    for _ in range(2000):
        b.step(0.001, **{f"omega_{i}": w for i in range(1, 5)})
    assert abs(b.state[1]) > 0.01  # moved along y


def test_bad_ground_parameters_name_themselves():
    with pytest.raises(ValueError, match="ground_stiffness must be a finite number > 0"):
        GroundContact(stiffness=0.0)
    with pytest.raises(ValueError, match="ground_friction"):
        GroundContact(friction=-1.0)


def test_without_ground_the_body_is_the_free_one():
    """Off by default: the body falls freely (the flying scenarios' results are unchanged)."""
    b = MultirotorBody(x500())
    for _ in range(500):
        b.step(0.001)
    assert b.state[2] == pytest.approx(-0.5 * 9.81 * 0.25, rel=1e-9)
    assert b.derived()["sfz"] == 0.0 and b.derived()["contact_force"] == 0.0
