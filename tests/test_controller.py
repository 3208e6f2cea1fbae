"""Geometric SE(3) controller with flatness feed-forward and mixer: the paper's cube mission,
recovery from large attitude errors, model mismatch with integral action, saturation."""

import math

import numpy as np
import pytest

from cosim.models.bldc import BldcParams
from cosim.models.closed_loop import simulate_tracking
from cosim.models.controller import ControllerParams, GeometricController
from cosim.models.flatness import from_trajectory
from cosim.models.multirotor import MultirotorBody, hexa_x500, x500
from cosim.models.rotation import euler_to_quat
from cosim.trajectory import missions


def test_cube_mission_ideal_rotors():
    """x, y, z 0→64 m and back, ψ 0→2π and back, each leg plan(64, period=1) (16 s)."""
    res = simulate_tracking(missions.cube_mission(), dt=5e-3)
    assert res.t[-1] > missions.cube_mission().duration
    assert res.saturated_steps == 0
    # regression bounds, about 3x what this model gives (1.5e-4 m RMS)
    assert res.rms_position_error < 5e-4
    assert res.max_position_error < 1e-3
    # heading: ZYX yaw of the flatness attitude (ψ fixes b₁c's projection, not Euler yaw)
    yaw_ref = from_trajectory(missions.cube_mission(), res.t).yaw
    yaw_err = np.angle(np.exp(1j * (res.yaw - yaw_ref)))
    assert np.max(np.abs(yaw_err)) < 1e-3


def test_cube_mission_through_bldc_motors_with_esc():
    res = simulate_tracking(missions.cube_mission(), dt=5e-3, motor=BldcParams())
    # regression bounds, about 3x what this model gives (7.6e-4 m RMS: the ESC lag of
    # ≈ 12 ms is not fed forward)
    assert res.rms_position_error < 2.5e-3
    assert res.max_position_error < 5e-3


def test_cube_mission_hexa():
    af = hexa_x500()
    res = simulate_tracking(missions.cube_mission(), dt=5e-3, airframe=af)
    assert res.rms_position_error < 2e-3


def test_feedforward_matters():
    """Without the flatness feed-forward the same gains track the cube far worse."""
    res = simulate_tracking(
        missions.cube_mission(), dt=1e-2, controller=ControllerParams(feedforward=0)
    )
    ff = simulate_tracking(missions.cube_mission(), dt=1e-2)
    assert res.rms_position_error > 20 * ff.rms_position_error


def closed_loop_hold(body, ctl, seconds, dt=2e-3, **ref):
    for _ in range(int(round(seconds / dt))):
        o = body.outputs()
        ctl.step(dt, **ref, **{s: o[s] for s in ctl.state_names})
        co = ctl.outputs()
        body.step(dt, **{f"omega_{i + 1}": co[f"omega_ref_{i + 1}"] for i in range(4)})
    return body.outputs()


def test_recovers_from_large_attitude_error():
    af = x500(z0=50.0)
    body = MultirotorBody(af)
    q = euler_to_quat(2.0, -0.5, 2.5)  # 115° roll, far-off heading
    body.set_state(qw=q[0], qx=q[1], qy=q[2], qz=q[3], p=3.0, r=-2.0)
    ctl = GeometricController(ControllerParams(), af)
    o = closed_loop_hold(body, ctl, 8.0, x_ref=0.0, y_ref=0.0, z_ref=50.0, psi_ref=0.5)
    assert abs(o["roll"]) < 1e-3 and abs(o["pitch"]) < 1e-3
    assert o["yaw"] == pytest.approx(0.5, abs=1e-3)
    assert math.dist((o["x"], o["y"], o["z"]), (0.0, 0.0, 50.0)) < 0.02


def test_integral_action_removes_mass_mismatch():
    model = x500()
    real = x500(mass=2.3)  # +15 % payload the controller does not know
    ref = dict(x_ref=1.0, y_ref=-1.0, z_ref=2.0, psi_ref=0.0)
    no_i = closed_loop_hold(MultirotorBody(real), GeometricController(ControllerParams(), model),
                            10.0, **ref)  # fmt: skip
    gains = ControllerParams(k_i=(6.0, 6.0, 6.0))
    with_i = closed_loop_hold(MultirotorBody(real), GeometricController(gains, model), 20.0, **ref)
    sag = 2.0 - no_i["z"]
    assert sag == pytest.approx(0.3 * 9.81 / 18.0, rel=0.02)  # k_x e = Δm g
    assert abs(with_i["z"] - 2.0) < 1e-3


def test_saturation_keeps_rotors_in_range_and_flags_it():
    af = x500()
    body = MultirotorBody(af)
    ctl = GeometricController(ControllerParams(), af)
    seen = False
    dt = 2e-3
    for _ in range(4000):
        o = body.outputs()
        ctl.step(dt, x_ref=20.0, y_ref=0.0, z_ref=10.0, psi_ref=3.0,
                 **{s: o[s] for s in ctl.state_names})  # fmt: skip
        co = ctl.outputs()
        w = [co[f"omega_ref_{i + 1}"] for i in range(4)]
        assert all(af.omega_min - 1e-9 <= v <= af.omega_max + 1e-9 for v in w)
        seen |= co["saturated"] == 1.0
        body.step(dt, **{f"omega_{i + 1}": w[i] for i in range(4)})
    assert seen
    o = body.outputs()
    assert math.dist((o["x"], o["y"], o["z"]), (20.0, 0.0, 10.0)) < 0.05


def test_hover_output_is_the_hover_speed():
    af = x500()
    ctl = GeometricController(ControllerParams(), af)
    ctl.step(1e-3, qw=1.0)
    out = ctl.outputs()
    assert [out[f"omega_ref_{i}"] for i in range(1, 5)] == pytest.approx(
        [af.hover_omega()] * 4, rel=1e-12
    )


@pytest.mark.parametrize(
    "field,value",
    [("k_x", (1.0, -1.0, 1.0)), ("k_R", (1.0, float("nan"), 1.0)), ("max_tilt", 2.0),
     ("feedforward", 3), ("integral_limit", 0.0)],
)  # fmt: skip
def test_invalid_gains_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        ControllerParams(**{field: value})


def test_unknown_input_rejected():
    with pytest.raises(ValueError, match="z_reff"):
        GeometricController().step(1e-3, z_reff=1.0)
