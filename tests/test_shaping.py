"""ZV / ZVD input shaping: the shaped command leaves no residual vibration at the design mode."""

import math

import numpy as np
import pytest

from cosim.trajectory.baselines import AccelerationBangBang, MinimumJerk, MinimumSnap
from cosim.trajectory.shaping import ShapedProfile, Shaper, zv, zvd


def residual_amplitude(profile, omega, zeta, t_end, breaks=(), nodes=12, panels=400):
    """Swing left in a damped oscillator θ'' + 2ζωθ' + ω²θ = −a(t) driven by the command.

    Exact Duhamel integral θ(t_end) = −∫ h(t_end − τ) a(τ) dτ, h(t) = e^{−ζωt} sin(ω_d t)/ω_d,
    by Gauss–Legendre quadrature on panels whose edges include every point where the
    acceleration jumps (``breaks``), so each panel integrates a smooth function; returns the
    free-oscillation amplitude at ``t_end`` (after the command ends).
    """
    wd = omega * math.sqrt(1 - zeta**2)
    edges = sorted({0.0, t_end, *[b for b in breaks if 0.0 < b < t_end]})
    x, w = np.polynomial.legendre.leggauss(nodes)
    theta = rate = 0.0
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        sub = np.linspace(lo, hi, panels + 1)
        half, mid = np.diff(sub) / 2, (sub[1:] + sub[:-1]) / 2
        tau = (mid[:, None] + half[:, None] * x).ravel()
        weight = (half[:, None] * w).ravel()
        a = profile.derivatives(tau)[2]
        age = t_end - tau
        decay = np.exp(-zeta * omega * age)
        theta -= np.sum(weight * a * decay * np.sin(wd * age) / wd)
        rate -= np.sum(weight * a * decay * (np.cos(wd * age) - zeta * omega / wd
                                             * np.sin(wd * age)))  # fmt: skip
    return math.hypot(theta, (rate + zeta * omega * theta) / wd)


@pytest.mark.parametrize("make", [zv, zvd])
@pytest.mark.parametrize("zeta", [0.0, 0.05, 0.3])
def test_shaper_amplitudes_and_zero_residual_at_design(make, zeta):
    s = make(2.0, zeta)
    assert sum(s.amplitudes) == pytest.approx(1.0)
    assert all(a > 0 for a in s.amplitudes)
    wd = 2.0 * math.sqrt(1 - zeta**2)
    assert s.duration == pytest.approx((1 if make is zv else 2) * math.pi / wd)
    assert s.residual_vibration(2.0, zeta) < 1e-12
    assert Shaper((1.0,), (0.0,)).residual_vibration(2.0, zeta) == pytest.approx(1.0)


def test_zvd_is_flat_at_the_design_frequency_and_more_robust_than_zv():
    w = 3.0
    h = 1e-3
    v_zvd = [zvd(w).residual_vibration(w * (1 + e)) for e in (-h, h)]
    v_zv = [zv(w).residual_vibration(w * (1 + e)) for e in (-h, h)]
    assert max(v_zvd) < 1e-5  # quadratic in the frequency error
    assert min(v_zv) > 1e-4  # linear in the frequency error
    for err in (0.1, 0.2):
        assert zvd(w).residual_vibration(w * (1 + err)) < zv(w).residual_vibration(w * (1 + err))


@pytest.mark.parametrize(
    "base_cls, make, zeta",
    [
        (AccelerationBangBang, zv, 0.0),
        (AccelerationBangBang, zvd, 0.1),
        (MinimumJerk, zv, 0.0),
        (MinimumJerk, zvd, 0.2),
    ],
)
def test_shaped_command_leaves_no_residual_swing_in_a_simulated_oscillator(base_cls, make, zeta):
    omega = 2 * math.pi / 0.9  # a mode the short move excites strongly
    duration = 1.3
    base = base_cls(1.0, duration)
    shaper = make(omega, zeta)
    shaped = ShapedProfile(base, shaper)
    t_end = shaped.duration + 0.5
    # the acceleration jumps at the ends of each copy (and mid-way for bang-bang)
    breaks = [ti + f * duration for ti in shaper.times for f in (0.0, 0.5, 1.0)]
    unshaped = residual_amplitude(base, omega, zeta, t_end, breaks)
    residual = residual_amplitude(shaped, omega, zeta, t_end, breaks)
    assert unshaped > 1e-3  # the plain command does leave a swing (∝ |F(ω)|)
    assert residual < 1e-9  # of a unit move: zero to quadrature accuracy
    # and a 5 % frequency error leaves a visible swing: the zero is at the design mode only
    detuned = residual_amplitude(ShapedProfile(base, make(1.05 * omega, zeta)), omega, zeta,
                                 t_end + 0.2, breaks)  # fmt: skip
    assert detuned > 1e3 * residual


def test_shaped_profile_interface_and_continuity():
    base = MinimumSnap(4.0, 2.0)
    s = zvd(5.0, 0.1)
    p = ShapedProfile(base, s)
    assert p.distance == 4.0
    assert p.duration == pytest.approx(2.0 + s.duration)
    assert np.all(p.derivatives(-1.0) == 0.0) and np.all(p.derivatives(0.0)[:4] == 0.0)
    end = p.derivatives(np.array([p.duration, p.duration + 3.0]))
    assert np.allclose(end[0], 4.0) and np.allclose(end[1:], 0.0)
    # a min-snap command is continuous up to jerk; the shaped one too (no jump at impulse times)
    for ti in s.times:
        near = p.derivatives(np.array([ti - 1e-9, ti + 1e-9]))
        assert np.allclose(near[:4, 0], near[:4, 1], atol=1e-6)
    t = np.linspace(0.0, p.duration, 7)
    manual = sum(a * base.derivatives(t - ti) for a, ti in zip(s.amplitudes, s.times, strict=True))
    assert np.allclose(p.derivatives(t), manual)


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: zv(0.0), "omega"),
        (lambda: zv(-1.0), "omega"),
        (lambda: zvd(math.nan), "omega"),
        (lambda: zv(1.0, 1.0), "zeta"),
        (lambda: zvd(1.0, -0.1), "zeta"),
        (lambda: Shaper((0.5, 0.4), (0.0, 1.0)), "sum to 1"),
        (lambda: Shaper((0.5, 0.5), (0.1, 1.0)), "times"),
        (lambda: Shaper((0.5, 0.5), (0.0,)), "equal length"),
        (lambda: ShapedProfile("x", zv(1.0)), "base"),
    ],
)
def test_bad_input(call, match):
    with pytest.raises(ValueError, match=match):
        call()
