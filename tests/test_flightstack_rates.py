"""The ``rates`` mode's law (flightstack/mission/rates.py) in closed form: hover, a climb at
constant acceleration, a coordinated turn, an attitude error, snap folded in as the angular
acceleration — each against the flatness inverse (cosim/models/flatness.py) and the geometric
controller's law (fmus/controller/controller.c) written out by hand."""

import math

import numpy as np
import pytest

from cosim.models.controller import ControllerParams
from cosim.models.flatness import inverse_dynamics
from cosim.models.multirotor import x500
from cosim.trajectory.multiaxis import point_to_point
from flightstack.mission.frames import LocalFrame
from flightstack.mission.missions import Mission
from flightstack.mission.rates import (
    ATTITUDE_IGNORE,
    RATES_REFERENCE,
    RatesLaw,
    RatesSettings,
    attitude_target_fields,
    mission_attitude,
    ned_rotation,
    rates_reference,
)
from flightstack.mission.setpoints import tabulate

AF = x500()
GAINS = ControllerParams()
K_R, K_W, J = np.array(GAINS.k_R), np.array(GAINS.k_Omega), np.array(AF.inertia)
M, G = AF.mass, AF.gravity
HOVER = 0.574


def law(frame=None, **settings):
    frame = frame or LocalFrame()
    return RatesLaw(frame, RatesSettings(HOVER, **settings))


def reference_row(p=(0, 0, 0), psi=0.0, v=(0, 0, 0), dpsi=0.0, a=(0, 0, 0), j=(0, 0, 0),
                  s=(0, 0, 0), ddpsi=0.0):  # fmt: skip
    return np.array([*p, psi, *v, dpsi, *a, *j, *s, ddpsi], dtype=float)


def derivs(row) -> np.ndarray:
    """The (7, 4, 1) derivative array of a reference row (pop and crackle zero)."""
    r = dict(zip(RATES_REFERENCE, row, strict=True))
    d = np.zeros((7, 4, 1))
    for order, names in enumerate((("x", "y", "z", "psi"), ("vx", "vy", "vz", "vpsi"),
                                   ("ax", "ay", "az", "apsi"), ("jx", "jy", "jz", None),
                                   ("sx", "sy", "sz", None))):  # fmt: skip
        for axis, name in enumerate(names):
            if name is not None:
                d[order, axis, 0] = r[name]
    return d


def rz(angle):
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rx(angle):
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def test_hover_asks_for_no_rate_and_the_hover_thrust():
    psi = 0.7
    ref = reference_row(p=(1.0, -2.0, 3.0), psi=psi)
    cmd = law().command_mission(ref, (1.0, -2.0, 3.0), (0, 0, 0), rz(psi))
    assert cmd.thrust_newton == pytest.approx(M * G, rel=1e-12)
    assert cmd.thrust == pytest.approx(HOVER, rel=1e-12)
    assert np.allclose([cmd.roll_rate, cmd.pitch_rate, cmd.yaw_rate], 0.0, atol=1e-12)


@pytest.mark.parametrize("a_z", [-3.0, 1.5, 4.0])
def test_climb_at_constant_acceleration_is_thrust_alone(a_z):
    ref = reference_row(p=(0, 0, 5.0), v=(0, 0, 1.2), a=(0, 0, a_z))
    cmd = law().command_mission(ref, (0, 0, 5.0), (0, 0, 1.2), np.eye(3))
    flat = inverse_dynamics(derivs(ref), AF)
    assert cmd.thrust_newton == pytest.approx(M * (G + a_z), rel=1e-12)
    assert cmd.thrust_newton == pytest.approx(float(flat.thrust[0]), rel=1e-12)
    assert cmd.thrust == pytest.approx(HOVER * (G + a_z) / G, rel=1e-12)
    assert np.allclose(cmd.rates_flu, 0.0, atol=1e-12)


@pytest.mark.parametrize("radius, w, t", [(3.0, 0.8, 0.0), (2.0, 1.3, 1.1), (5.0, -0.6, 2.5)])
def test_a_coordinated_turn_rotates_the_body_at_the_turn_rate_about_the_vertical(radius, w, t):
    """Uniform circle x = r cos wt, y = r sin wt with the heading turning with it (ψ = wt + π/2):
    the attitude is a fixed tilt turned about the vertical at w, so the body rate is w Rᵀe₃
    (|Ω| = |w|), constant (no angular acceleration), and f = m √(g² + (r w²)²)."""
    c, s = math.cos(w * t), math.sin(w * t)
    p = (radius * c, radius * s, 4.0)
    v = (-radius * w * s, radius * w * c, 0.0)
    a = (-radius * w**2 * c, -radius * w**2 * s, 0.0)
    j = (radius * w**3 * s, -radius * w**3 * c, 0.0)
    sn = (radius * w**4 * c, radius * w**4 * s, 0.0)
    ref = reference_row(p=p, psi=w * t + math.pi / 2, v=v, dpsi=w, a=a, j=j, s=sn)
    flat = inverse_dynamics(derivs(ref), AF)
    attitude = flat.rotation[0]
    cmd = law(max_rate_deg=1e3).command_mission(ref, p, v, attitude)
    rates = np.array(cmd.rates_flu)
    assert rates == pytest.approx(w * attitude.T @ np.array([0.0, 0.0, 1.0]), abs=1e-9)
    assert np.linalg.norm(rates) == pytest.approx(abs(w), rel=1e-9)
    assert rates == pytest.approx(flat.body_rates[:, 0], abs=1e-9)  # the flatness inverse
    assert flat.body_acceleration[:, 0] == pytest.approx(0.0, abs=1e-9)
    assert cmd.thrust_newton == pytest.approx(M * math.hypot(G, radius * w**2), rel=1e-9)
    tilt = math.degrees(math.atan2(radius * w**2, G))
    assert math.degrees(math.acos(attitude[2, 2])) == pytest.approx(tilt, rel=1e-9)


@pytest.mark.parametrize("delta", [0.05, -0.2, 0.4])
def test_an_attitude_error_is_turned_back_at_the_ratio_of_the_gains(delta):
    """Hover reference, the body rolled by δ: e_R = (sin δ, 0, 0), Ω_cmd = −k_R/k_Ω e_R, and the
    thrust is the controller's F · R e₃ = m g cos δ."""
    cmd = law(max_rate_deg=1e3).command_mission(reference_row(), (0, 0, 0), (0, 0, 0), rx(delta))
    assert cmd.rates_flu[0] == pytest.approx(-K_R[0] / K_W[0] * math.sin(delta), rel=1e-9)
    assert cmd.rates_flu[1:] == pytest.approx((0.0, 0.0), abs=1e-12)
    assert cmd.thrust_newton == pytest.approx(M * G * math.cos(delta), rel=1e-9)


@pytest.mark.parametrize("snap", [0.5, -2.0])
def test_snap_is_folded_in_as_the_angular_acceleration_over_the_rate_gain(snap):
    """At rest with a snap s along x (no jerk): Ω_d = 0 and Ω̇_d = (0, s/g, 0) (b₃'' = s/g along
    x); the controller's torque J Ω̇_d becomes the rate J Ω̇_d / k_Ω."""
    ref = reference_row(s=(snap, 0.0, 0.0))
    flat = inverse_dynamics(derivs(ref), AF)
    assert flat.body_acceleration[:, 0] == pytest.approx((0.0, snap / G, 0.0), abs=1e-12)
    assert flat.body_rates[:, 0] == pytest.approx(0.0, abs=1e-12)
    cmd = law().command_mission(ref, (0, 0, 0), (0, 0, 0), np.eye(3))
    assert cmd.rates_flu == pytest.approx((0.0, J[1] * snap / G / K_W[1], 0.0), abs=1e-12)
    no_ff = RatesLaw(LocalFrame(), RatesSettings(HOVER), params=ControllerParams(feedforward=0))
    assert no_ff.command_mission(ref, (0, 0, 0), (0, 0, 0), np.eye(3)).rates_flu == (
        pytest.approx((0.0, 0.0, 0.0), abs=1e-12))  # fmt: skip


def test_px4_frames_roll_right_is_rolled_back_with_a_negative_frd_roll_rate():
    """PX4 rolled right by δ (FRD → NED, any heading of the mission frame): the body in the
    mission frame is rolled by δ about its forward axis, and the FRD roll rate comes back −."""
    for heading in (0.0, 0.9, -2.0):
        frame = LocalFrame(heading=heading)
        yaw = heading  # the body's x along the mission frame's x (ψ = 0)
        att = mission_attitude(frame, 0.1, 0.0, yaw)
        assert att == pytest.approx(rx(0.1), abs=1e-12)
        e = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.1, 0.0, yaw]
        cmd = law(frame).command(reference_row(), e)
        assert cmd.roll_rate == pytest.approx(-K_R[0] / K_W[0] * math.sin(0.1), rel=1e-9)
        assert abs(cmd.pitch_rate) < 1e-9 and abs(cmd.yaw_rate) < 1e-9
    assert np.linalg.det(ned_rotation(0.3, -0.2, 1.0)) == pytest.approx(1.0)


def test_limits_clip_the_command():
    cmd = law(max_rate_deg=10.0).command_mission(reference_row(), (0, 0, 0), (0, 0, 0), rx(1.0))
    assert abs(cmd.roll_rate) == pytest.approx(math.radians(10.0))
    far = law().command_mission(reference_row(p=(0, 0, 100.0)), (0, 0, 0), (0, 0, 0), np.eye(3))
    assert far.thrust == 1.0  # normalised thrust saturates at 1
    low = law().command_mission(reference_row(p=(0, 0, -100.0)), (0, 0, 0), (0, 0, 0), np.eye(3))
    assert low.thrust >= 0.0
    with pytest.raises(ValueError, match="hover_thrust must be in"):
        RatesSettings(1.5)


def test_the_table_carries_the_reference_to_snap_and_the_attitude_target_fields():
    mission = Mission("move", point_to_point((0, 0, 0, 0), (1.0, 0.5, 0.5, 1.0), period=0.15))
    table = tabulate(mission, LocalFrame(), 100.0, "rates", hold=0.2)
    d = mission.derivatives(table.t)
    assert table.flat.shape == (len(table), len(RATES_REFERENCE))
    assert np.array_equal(table.flat, rates_reference(d))
    assert np.array_equal(table.flat[:, 11:14], d[3, :3].T)  # jerk
    assert np.array_equal(table.flat[:, 14:17], d[4, :3].T)  # snap
    assert np.array_equal(table.flat[:, 17], d[2, 3])  # ψ''
    cmd = law().command_mission(reference_row(), (0, 0, 0), (0, 0, 0), np.eye(3))
    fields = attitude_target_fields(cmd, 1, 1, 5)
    assert fields["type_mask"] == ATTITUDE_IGNORE == 128
    assert fields["thrust"] == pytest.approx(HOVER)


def test_the_handover_ramps_the_feedback_in_from_the_reference_and_px4s_thrust():
    """Weight w = (1 − cos(π t/T))/2: at w = 0 the command is the law at zero error (hover: no
    rate, the hover thrust) whatever the attitude and position error, with the start offset
    the thrust is PX4's own; at w = 1 the full law; in between the feedback scales with w."""
    lw = law(max_rate_deg=1e3, handover_ramp=0.5)
    assert [lw.ramp_weight(t) for t in (-1.0, 0.0, 0.25, 0.5, 2.0)] == pytest.approx(
        [0.0, 0.0, 0.5, 1.0, 1.0])  # fmt: skip
    eps = 1e-6  # zero slope at both ends
    assert lw.ramp_weight(eps) < 1e-10 and 1.0 - lw.ramp_weight(0.5 - eps) < 1e-10
    row, tilted = reference_row(), rx(0.3)
    full = lw.command_mission(row, (0.2, 0, 0), (0, 0, 0), tilted)
    start = lw.command_mission(row, (0.2, 0, 0), (0, 0, 0), tilted, 0.0)
    assert start.rates_flu == (0.0, 0.0, 0.0) and start.thrust == pytest.approx(HOVER, rel=1e-12)
    half = lw.command_mission(row, (0.2, 0, 0), (0, 0, 0), tilted, 0.5)
    assert half.rates_flu == pytest.approx(tuple(0.5 * w for w in full.rates_flu), rel=1e-12)
    assert lw.command_mission(row, (0.2, 0, 0), (0, 0, 0), tilted, 1.0) == full
    offset = lw.start_offset(row, 0.45)  # PX4's own thrust at the switch, N over the feed-forward
    assert offset == pytest.approx(M * G * (0.45 / HOVER - 1.0), rel=1e-12)
    px4 = lw.command_mission(row, (0.2, 0, 0), (0, 0, 0), tilted, 0.0, offset)
    assert px4.thrust == pytest.approx(0.45, rel=1e-12)
    assert lw.start_offset(row, float("nan")) == 0.0
    assert law(handover_ramp=0.0).ramp_weight(0.0) == 1.0
    with pytest.raises(ValueError, match="handover_ramp must be in"):
        RatesSettings(HOVER, handover_ramp=-1.0)
