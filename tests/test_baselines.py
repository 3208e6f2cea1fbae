"""The classical baselines: boundary conditions, consistency of derivatives and optimality."""

import math

import numpy as np
import pytest
from numpy.polynomial import Polynomial

from cosim.trajectory.baselines import (
    BASELINES,
    MIN_TORQUE_ROOTS,
    AccelerationBangBang,
    ConstantVelocity,
    MinimumAcceleration,
    MinimumTorque,
    RestToRestPolynomial,
)
from cosim.trajectory.profile import Profile

POLYNOMIAL_ORDER = {"min_acceleration": 2, "min_jerk": 3, "min_snap": 4, "min_crackle": 5}


@pytest.mark.parametrize("name", sorted(BASELINES))
@pytest.mark.parametrize("distance, duration", [(64.0, 16.0), (-2.5, 0.7), (1e-3, 3.0)])
def test_rest_to_rest_and_exact_distance(name, distance, duration):
    p = BASELINES[name](distance, duration)
    assert isinstance(p, Profile)
    assert p.duration == duration and p.distance == distance
    before = p.derivatives(np.array([-5.0, -1e-9]))
    after = p.derivatives(np.array([duration, duration + 1e-9, duration + 5.0]))
    assert np.all(before == 0.0)
    assert np.all(after[0] == pytest.approx(distance, rel=1e-12, abs=1e-15))
    assert np.all(np.abs(after[1:]) == 0.0)
    assert p.derivatives(0.0)[0] == pytest.approx(0.0, abs=1e-12 * abs(distance))


@pytest.mark.parametrize("name", sorted(BASELINES))
def test_each_derivative_integrates_to_the_previous(name):
    """∫ d^(k+1) over [0, t] = d^(k)(t) − d^(k)(0) on the open interval (independent check)."""
    p = BASELINES[name](3.0, 2.0)
    t = np.linspace(1e-9, 2.0 - 1e-9, 40001)
    d = p.derivatives(t)
    # bang-bang: the acceleration jumps at T/2 (its jerk is a Dirac impulse there)
    for k in range(2 if name == "bang_bang" else 6):
        integral = np.concatenate(
            ([0.0], np.cumsum((d[k + 1][1:] + d[k + 1][:-1]) * 0.5 * np.diff(t)))
        )
        scale = max(1.0, np.abs(d[k]).max())
        assert np.max(np.abs(d[k] - d[k][0] - integral)) < 1e-4 * scale, k


@pytest.mark.parametrize("name, n", sorted(POLYNOMIAL_ORDER.items()))
def test_polynomial_boundary_conditions_and_euler_lagrange(name, n):
    p = BASELINES[name](5.0, 2.0)
    assert isinstance(p, RestToRestPolynomial) and p.order == n
    s = p.normalised
    assert s.degree() == 2 * n - 1
    for k in range(1, n):  # derivatives 1..n-1 vanish at both ends
        assert abs(s.deriv(k)(0.0)) < 1e-9 and abs(s.deriv(k)(1.0)) < 1e-9
    # Euler–Lagrange equation of ½∫(s^(n))² dt: s^(2n) = 0 (implied by the degree), checked on
    # the evaluated profile where the orders reach
    if 2 * n <= 6:
        t = np.linspace(0.0, 2.0, 101)
        assert np.max(np.abs(p.derivatives(t)[2 * n])) < 1e-9
    # first variation: ∫ s^(n) δ^(n) dτ = 0 for every admissible δ (δ^(k) = 0 at the ends, k<n)
    bump = (Polynomial([0.0, 1.0]) * Polynomial([1.0, -1.0])) ** n
    for m in range(4):
        delta = bump * Polynomial([0.0] * m + [1.0])
        inner = (s.deriv(n) * delta.deriv(n)).integ()
        norm = math.sqrt(((delta.deriv(n)) ** 2).integ()(1.0) * ((s.deriv(n)) ** 2).integ()(1.0))
        assert abs(inner(1.0) - inner(0.0)) < 1e-8 * norm


def test_known_polynomials():
    assert np.allclose(BASELINES["min_jerk"](1.0, 1.0).normalised.coef, [0, 0, 0, 10, -15, 6])
    assert np.allclose(BASELINES["min_acceleration"](1.0, 1.0).normalised.coef, [0, 0, 3, -2])


def test_bang_bang_is_the_time_optimal_acceleration_limited_move():
    d, T = 64.0, 16.0
    p = AccelerationBangBang(d, T)
    peaks = p.peaks()
    a = 4 * d / T**2
    assert peaks["acceleration"] == pytest.approx(a)
    assert peaks["velocity"] == pytest.approx(2 * d / T)
    # time-optimal for its acceleration bound: every other rest-to-rest move of the same
    # distance and duration needs a larger peak acceleration
    t = np.linspace(0.0, T, 20001)
    for other in ("min_acceleration", "min_jerk", "min_snap", "min_torque"):
        assert np.abs(BASELINES[other](d, T).derivatives(t)[2]).max() > a * (1 + 1e-3), other
    assert p.derivatives(T / 2)[0] == pytest.approx(d / 2)


def test_vmax_is_constant_velocity():
    p = ConstantVelocity(10.0, 4.0)
    t = np.linspace(0.0, 3.999, 50)
    assert np.allclose(p.derivatives(t)[1], 2.5)
    assert np.allclose(p.derivatives(t)[2:], 0.0)


def test_min_torque_roots():
    for lam in MIN_TORQUE_ROOTS:
        assert abs(lam**4 - lam**2 + 1) < 1e-12


@pytest.mark.parametrize("time_unit", [None, 1.0, 0.25])
def test_min_torque_satisfies_its_boundary_value_problem(time_unit):
    d, T = 64.0, 16.0
    p = MinimumTorque(d, T, time_unit=time_unit)
    u = T if time_unit is None else time_unit
    ends = p.derivatives(np.array([0.0, T]))
    assert ends[0] == pytest.approx([0.0, d], abs=1e-9 * d)
    assert ends[1] == pytest.approx([0.0, 0.0], abs=1e-9 * d / u)
    t = np.linspace(0.0, T, 2001)[:-1]
    r = p.derivatives(t)
    # Euler–Lagrange equation in τ = t/u: r'''' − r'' + r = 0 (closed-form derivatives)
    residual = r[4] * u**4 - r[2] * u**2 + r[0]
    assert np.max(np.abs(residual)) < 1e-8 * d
    # the same from finite differences of the position alone (independent of the derivatives)
    h = 1e-2 * u
    tt = np.linspace(0.1 * T, 0.9 * T, 41)
    pos = [p(tt + k * h) for k in (-2, -1, 0, 1, 2)]
    d2 = (pos[3] - 2 * pos[2] + pos[1]) / h**2
    d4 = (pos[4] - 4 * pos[3] + 6 * pos[2] - 4 * pos[1] + pos[0]) / h**4
    assert np.max(np.abs(d4 * u**4 - d2 * u**2 + pos[2])) < 1e-3 * d


def test_min_torque_is_a_minimum_of_its_cost():
    p = MinimumTorque(3.0, 2.0)
    base_cost = p.cost()
    tau = np.linspace(0.0, 1.0, 200001)
    t = np.minimum(tau * 2.0, np.nextafter(2.0, 0.0))  # the closed interval, from the inside
    r = p.derivatives(t)
    u = p.time_unit
    for m in range(3):
        # admissible perturbation: δ = δ' = 0 at both ends
        delta = Polynomial([0, 0, 1]) * Polynomial([1, -1]) ** 2 * Polynomial([0] * m + [1])
        dv = [delta(tau), delta.deriv(1)(tau), delta.deriv(2)(tau)]
        first = r[0] * dv[0] + r[1] * u * dv[1] + r[2] * u * u * dv[2]
        first_variation = np.sum((first[1:] + first[:-1]) * 0.5 * np.diff(tau))
        second = dv[0] ** 2 + dv[1] ** 2 + dv[2] ** 2
        second_variation = np.sum((second[1:] + second[:-1]) * 0.5 * np.diff(tau))
        assert abs(first_variation) < 1e-6 * math.sqrt(second_variation * 2 * base_cost)
    # and the cost never beats the minimum-acceleration cubic under the same cost...
    cubic = MinimumAcceleration(3.0, 2.0).derivatives(t)
    cubic_cost = 0.5 * np.sum(
        np.diff(tau)
        * 0.5
        * sum((cubic[k][1:] * u**k) ** 2 + (cubic[k][:-1] * u**k) ** 2 for k in range(3))
    )
    assert base_cost < cubic_cost


def test_min_torque_tends_to_the_cubic_when_the_time_unit_is_long():
    """With time_unit ≫ T the r̈² term dominates: the minimiser tends to the cubic."""
    t = np.linspace(0.0, 2.0, 101)
    slow = MinimumTorque(1.0, 2.0, time_unit=200.0).derivatives(t)[0]
    cubic = MinimumAcceleration(1.0, 2.0).derivatives(t)[0]
    assert np.max(np.abs(slow - cubic)) < 1e-3


@pytest.mark.parametrize("name", sorted(BASELINES))
@pytest.mark.parametrize(
    "bad", [(1.0, 0.0), (1.0, -1.0), (math.nan, 1.0), (1.0, math.inf), ("x", 1)]
)
def test_bad_input_names_the_parameter(name, bad):
    with pytest.raises(ValueError, match="distance|duration"):
        BASELINES[name](*bad)
