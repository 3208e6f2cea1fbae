"""The scalar fast paths agree with the general (vectorised or method-by-method) formulations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.models.bldc import BldcMotor, BldcParams, exp_rosenbrock_2x2, stationary_voltage
from cosim.models.multirotor import MultirotorBody, hexa_x500, x500
from cosim.trajectory import Limits, plan
from cosim.trajectory.baselines import BASELINES
from cosim.trajectory.missions import cube_mission
from cosim.trajectory.multiaxis import Concatenation, Hold, StraightLine, point_to_point


def _times(duration: float) -> np.ndarray:
    """Before, across (dense, with every segment edge region) and after the motion."""
    return np.concatenate(
        [np.linspace(-0.5, duration + 0.5, 2001), [0.0, duration, duration * (1 - 1e-12)]]
    )


@pytest.mark.parametrize(
    "profile",
    [
        plan(64.0, period=1.0),
        plan(-3.0, period=0.3),
        plan(2 * math.pi, period=1.0),
        plan(1.5, Limits(velocity=1.0, acceleration=2.0, jerk=10.0, pop=500.0)),
        plan(0.5, period=0.7, duration=15.0),
    ],
    ids=["base_case", "negative", "yaw", "limits", "stretched"],
)
def test_smooth_profile_evaluate_equals_derivatives(profile):
    t = _times(profile.duration)
    vector = profile.derivatives(t)
    scalar = np.array([profile.evaluate(float(x)) for x in t]).T
    scale = np.max(np.abs(vector), axis=1, keepdims=True)
    assert scale.min() > 0.0
    assert np.max(np.abs(scalar - vector) / scale) <= 1e-12
    # at rest outside [0, duration]: start 0 before, the signed distance after
    assert profile.evaluate(-1.0) == (0.0,) * 7
    assert profile.evaluate(profile.duration + 1.0) == (profile.distance,) + (0.0,) * 6


def _as_columns(trajectory, t: np.ndarray) -> np.ndarray:
    d = trajectory.derivatives(t)
    return d.transpose(1, 0, 2).reshape(7 * len(trajectory.axes), -1).T


@pytest.mark.parametrize(
    "trajectory",
    [
        cube_mission(),
        point_to_point([1, 2, 3, 0], [-5, 2, 1, -2], period=0.5),
        Hold([1.0, -2.0, 3.0, 0.5], 2.0),
        StraightLine([0, 0, 0, 0], [1, 2, 0, 0], BASELINES["min_snap"](1.0, 3.0)),
        Concatenation(
            [
                point_to_point([0, 0], [1, 1], axes=("x", "y"), period=0.4),
                Hold([1, 1], 0.3, axes=("x", "y")),
                point_to_point([1, 1], [0, 2], axes=("x", "y"), period=0.2),
            ]
        ),
    ],
    ids=["cube", "line", "hold", "baseline_profile", "concatenation_2d"],
)
def test_columns_at_equals_derivatives(trajectory):
    t = _times(trajectory.duration)
    vector = _as_columns(trajectory, t)
    scalar = np.array([trajectory.columns_at(float(x)) for x in t])
    assert scalar.shape == vector.shape == (t.size, 7 * len(trajectory.axes))
    scale = np.maximum(np.max(np.abs(vector), axis=0), 1e-300)
    assert np.max(np.abs(scalar - vector) / scale) <= 1e-12
    assert all(type(v) is float for v in trajectory.columns_at(0.37 * trajectory.duration))


def _esc_reference_step(motor: BldcMotor, dt: float, omega_ref: float) -> None:
    """Mode 1 written with the tick and sub-step methods (the formulation of the docs)."""
    p = motor.params
    motor._omega_ref = omega_ref
    remaining = dt
    tol = 1e-12 * max(dt, motor._esc_period)
    while remaining > tol:
        if motor._esc_timer <= tol:
            motor._esc_update()
            motor._esc_timer = motor._esc_period
        h = min(motor._esc_timer, remaining)
        n = max(1, math.ceil(h / p.max_substep - 1e-9))
        for _ in range(n):
            motor._advance(h / n, motor.voltage)
        remaining -= h
        motor._esc_timer -= h
    motor.time += dt


@pytest.mark.parametrize(
    "changes",
    [{}, {"esc_feedforward": 1}, {"esc_bidirectional": 1, "max_substep": 5e-5}],
    ids=["default", "feedforward", "bidirectional_small_substep"],
)
@pytest.mark.parametrize("dt", [1e-3, 7e-4, 2e-2])
def test_bldc_esc_loop_equals_tick_and_substep_methods(changes, dt):
    params = BldcParams(mode=1, **changes)
    fast, reference = BldcMotor(params), BldcMotor(params)
    for k in range(300):
        ref = 300.0 + 150.0 * (k % 9) - (900.0 if k % 13 == 0 else 0.0)
        fast.step(dt, omega_ref=ref)
        _esc_reference_step(reference, dt, ref)
    assert fast.outputs() == reference.outputs()
    assert fast.esc_integral == reference.esc_integral


def test_exp_rosenbrock_real_branch_matches_the_matrix_function():
    """h φ₁(hA) f for real eigenvalues, against the eigen-decomposition in numpy."""
    a = np.array([[-2000.0, -207.6], [351.9, -45.0]])
    f = np.array([3.0, -40.0])
    h = 1.25e-4
    lam, vec = np.linalg.eig(h * a)
    assert np.all(np.isreal(lam))
    phi = vec @ np.diag(np.expm1(lam) / lam) @ np.linalg.inv(vec)
    expected = h * phi @ f
    got = exp_rosenbrock_2x2(a[0, 0], a[0, 1], a[1, 0], a[1, 1], f[0], f[1], h)
    assert np.allclose(got, expected, rtol=1e-12, atol=0.0)


def test_bldc_holds_omega0_at_the_stationary_voltage():
    p = BldcParams(mode=1)
    motor = BldcMotor(p)
    for _ in range(50):
        motor.step(1e-3, omega_ref=p.omega0)
    assert motor.omega == pytest.approx(p.omega0, rel=1e-9)
    assert motor.voltage == pytest.approx(stationary_voltage(p, p.omega0), rel=1e-9)


@pytest.mark.parametrize("airframe", [x500(), hexa_x500()], ids=["quad", "hexa"])
def test_body_wrench_equals_the_mixer_matrix(airframe):
    body = MultirotorBody(airframe)
    rng = np.random.default_rng(3)
    for _ in range(20):
        omega = rng.uniform(-300.0, 1000.0, airframe.n_rotors)
        body.omega = omega.tolist()
        expected = body.mixer.wrench(omega)
        assert np.allclose(body.wrench(), expected, rtol=1e-13, atol=1e-15)


def test_body_rejects_non_finite_inputs_by_name():
    body = MultirotorBody(x500())
    with pytest.raises(ValueError, match="omega_2"):
        body.step(1e-3, omega_2=math.nan)
    with pytest.raises(ValueError, match="dt"):
        body.step(math.inf, omega_1=700.0)
    with pytest.raises(ValueError, match="omega_9"):
        body.step(1e-3, omega_9=700.0)
