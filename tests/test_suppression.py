"""Robust vibration suppression: the residual of a damped mode (closed form against quadrature
and an integrated oscillator), the issue's crane case, the choice by the worst case over a
band, damping, several modes, input checks, and the C member with prescribed widths."""

import itertools
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cosim.trajectory import Limits, plan
from cosim.trajectory.family import SmoothProfile
from cosim.trajectory.residual import integrated_residual, residual, sensitivity
from cosim.trajectory.shaping import ShapedProfile, zv, zvd
from cosim.trajectory.suppression import (
    Mode,
    is_cancelled,
    modes,
    option_classes,
    with_fixed,
    worst_residual,
)
from cosim.trajectory.windows import optimal_windows, windows_with_fixed

#: the issue's crane move: 2 m, V 0.5, A 0.5, J 2, P 0.1, ω0 = √9.81 (1 m cable)
CRANE = dict(distance=2.0, limits=Limits(velocity=0.5, acceleration=0.5, jerk=2.0), period=0.1)
OMEGA0 = math.sqrt(9.81)


def crane(**kw):
    return plan(CRANE["distance"], CRANE["limits"], period=CRANE["period"], **kw)


def dense_worst(profile, mode: Mode) -> float:
    """The worst residual over the band on an independent dense grid."""
    e = np.linspace(-mode.band, mode.band, 20001)
    return float(np.max(residual(profile, mode.omega * (1 + e), mode.zeta)))


settle = settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@settle
@given(
    distance=st.floats(0.05, 20.0),
    velocity=st.floats(0.2, 3.0),
    acceleration=st.floats(0.2, 3.0),
    period=st.floats(0.02, 0.3),
    ratio=st.floats(0.2, 5.0),
    zeta=st.sampled_from([0.0, 0.02, 0.3]),
    shaped=st.booleans(),
    negative=st.booleans(),
)
def test_closed_form_residual_matches_quadrature(
    distance, velocity, acceleration, period, ratio, zeta, shaped, negative
):
    lim = Limits(velocity=velocity, acceleration=acceleration)
    p = plan(-distance if negative else distance, lim, period=period)
    omega = ratio * 2 * math.pi / p.duration
    if shaped:
        p = ShapedProfile(p, zvd(1.3 * omega, zeta))
    omegas = omega * np.array([0.5, 1.0, 1.7, 3.1])
    exact = residual(p, omegas, zeta)
    quad = integrated_residual(p, omegas, zeta, panels=100)
    scale = distance * np.max(np.abs(plan(distance, lim, period=period).derivatives(
        np.linspace(0, p.duration, 64))[1])) / omega  # fmt: skip
    assert np.max(np.abs(exact - quad)) <= 1e-9 * scale


def test_closed_form_matches_the_integrated_oscillator():
    """x'' + 2ζωx' + ω²x = −a(t) integrated by an explicit Runge–Kutta method (scipy's DOP853)
    between the widths' partial sums: the closed form agrees to 1e-10 m (0.1 nm in ~40 mm)."""
    from scipy.integrate import solve_ivp

    p = crane()
    for ratio, zeta in ((1.02, 0.0), (1.0, 0.05)):
        omega = OMEGA0 * ratio

        def rhs(t, y, omega=omega, zeta=zeta):
            a = p.derivatives(np.array([t]))[2, 0]
            return [y[1], -a - 2 * zeta * omega * y[1] - omega**2 * y[0]]

        y = [0.0, 0.0]
        edges = sorted({0.0, p.duration, *np.cumsum((0.0, p.period, *p.widths))})
        for lo, hi in zip(edges[:-1], edges[1:], strict=True):
            y = solve_ivp(rhs, (lo, hi), y, method="DOP853", rtol=1e-12, atol=1e-15).y[:, -1]
        assert math.hypot(y[0], y[1] / omega) == pytest.approx(residual(p, omega, zeta), abs=1e-10)


def test_the_issues_crane_numbers_and_the_robust_choice():
    """The issue's case (residual swing at 1.02 ω0: 23.8 mm suppressed, 20.1 mm not, ZV 0.63,
    ZVD 0.02; ζ = 0.05: 42.4 mm, ZV 3.1) and what a ±2 %, 1 mm target picks instead."""
    base, exact = crane(), crane(suppress=[OMEGA0])
    at = OMEGA0 * 1.02
    assert 1e3 * residual(base, at) == pytest.approx(20.1, abs=0.05)
    assert 1e3 * residual(exact, at) == pytest.approx(23.8, abs=0.05)
    assert 1e3 * residual(ShapedProfile(base, zv(OMEGA0)), at) == pytest.approx(0.63, abs=0.005)
    assert 1e3 * residual(ShapedProfile(base, zvd(OMEGA0)), at) == pytest.approx(0.02, abs=0.001)
    assert 1e3 * residual(exact, OMEGA0, 0.05) == pytest.approx(42.3, abs=0.05)
    assert 1e3 * residual(ShapedProfile(base, zv(OMEGA0)), OMEGA0, 0.05) == pytest.approx(
        3.1, abs=0.05
    )
    mode = Mode(OMEGA0, band=0.02, residual=1e-3)
    robust = crane(suppress=[mode])
    assert dense_worst(robust, mode) <= 1e-3
    assert robust.suppression.worst[0] == pytest.approx(dense_worst(robust, mode), rel=1e-6)
    # it is shorter than ZV (which also meets 1 mm over ±2 %) and than ZVD
    assert robust.duration < base.duration + math.pi / OMEGA0
    assert dense_worst(exact, mode) > 20e-3  # the exact zero alone does not meet it


@pytest.mark.parametrize(
    "mode",
    [
        Mode(OMEGA0, band=0.02, residual=1e-3),
        Mode(OMEGA0, band=0.05, residual=1e-3),
        Mode(OMEGA0, band=0.10, residual=1e-3),
        Mode(OMEGA0, zeta=0.05, band=0.05, residual=1e-3),
        Mode(OMEGA0, zeta=0.1, residual=5e-3),
    ],
)
def test_the_choice_meets_its_target_and_is_the_shortest_option_that_does(mode):
    p = crane(suppress=[mode])
    assert dense_worst(p, mode) <= mode.residual * (1 + 1e-9)
    base = optimal_windows(CRANE["distance"], CRANE["limits"], CRANE["period"])
    meeting = [d for _, d, w in option_classes(CRANE["distance"], CRANE["limits"], base, mode)
               if w <= mode.residual]  # fmt: skip
    assert meeting and p.duration <= min(meeting) * (1 + 1e-12)


def test_without_a_target_the_least_worst_case_within_zvds_time():
    mode = Mode(OMEGA0, band=0.02)
    p = crane(suppress=[mode])
    base = crane()
    assert p.duration <= base.duration + 2 * math.pi / OMEGA0 * (1 + 1e-12)
    zvd_worst = dense_worst(ShapedProfile(base, zvd(OMEGA0)), mode)
    assert dense_worst(p, mode) <= zvd_worst * (1 + 1e-6)


def test_damped_mode_is_cancelled_exactly_and_an_infinite_target_changes_nothing():
    p = crane(suppress=[Mode(OMEGA0, zeta=0.05)])
    assert residual(p, OMEGA0, 0.05) < 1e-12
    assert residual(crane(suppress=[OMEGA0]), OMEGA0, 0.05) > 0.04  # in-family alone: 42 mm
    same = crane(suppress=[Mode(OMEGA0, band=0.1, residual=math.inf)])
    assert isinstance(same, SmoothProfile) and same.widths == crane().widths


def test_former_api_unchanged_and_mode_mapping_accepted():
    old = crane(suppress=[OMEGA0])
    new = crane(suppress=[Mode(OMEGA0)])
    assert old.widths == new.widths and residual(old, OMEGA0) < 1e-12
    assert old.suppression.options == ("zero: w4 = 2·τ",)
    as_map = crane(suppress=[{"omega": OMEGA0, "zeta": 0.05}])
    assert residual(as_map, OMEGA0, 0.05) < 1e-12
    assert modes(3.0) == (Mode(3.0),) and modes(None) == ()


def test_double_zero_is_quadratic_in_the_frequency_error():
    base = optimal_windows(CRANE["distance"], CRANE["limits"], CRANE["period"])
    tau = 2 * math.pi / OMEGA0
    w = with_fixed(CRANE["distance"], CRANE["limits"], CRANE["period"], {3: tau, 4: 2 * tau})
    single = with_fixed(CRANE["distance"], CRANE["limits"], CRANE["period"], {3: tau})
    assert w is not None and single is not None and base.duration < w.duration
    dbl, one = SmoothProfile(2.0, w), SmoothProfile(2.0, single)
    h = 1e-5  # well inside the nearest other zero (w4 of the single option is near 2τ)
    r1, r2 = residual(dbl, OMEGA0 * (1 + h)), residual(dbl, OMEGA0 * (1 + 2 * h))
    assert r2 / r1 == pytest.approx(4.0, rel=0.02)  # ∝ ε²
    s1, s2 = residual(one, OMEGA0 * (1 + h)), residual(one, OMEGA0 * (1 + 2 * h))
    assert s2 / s1 == pytest.approx(2.0, rel=0.02)  # ∝ ε


def test_two_robust_modes_each_meet_their_target():
    ms = [Mode(OMEGA0, band=0.02, residual=1e-3), Mode(7.3, zeta=0.02, band=0.03, residual=1e-3)]
    p = crane(suppress=ms)
    for m, w in zip(ms, p.suppression.worst, strict=True):
        assert dense_worst(p, m) <= m.residual * (1 + 1e-9)
        assert w == pytest.approx(dense_worst(p, m), rel=1e-4, abs=1e-12)


def test_sensitivity_curve():
    p = crane(suppress=[Mode(OMEGA0, band=0.02, residual=1e-3)])
    ratios, curves = p.suppression.sensitivity(np.linspace(0.9, 1.1, 11))
    assert curves[0].shape == (11,)
    assert curves[0] == pytest.approx(residual(p, OMEGA0 * ratios))
    r, c = sensitivity(p, OMEGA0)
    assert r.shape == c.shape == (201,)


def test_worst_residual_refines_the_sampled_maximum():
    p = crane()
    mode = Mode(OMEGA0, band=0.05)
    w = worst_residual(p.windows, (), 2.0, mode)
    assert w == pytest.approx(dense_worst(p, mode), rel=1e-6)


@pytest.mark.parametrize(
    "suppress, match",
    [
        ([Mode(OMEGA0, band=0.1, residual=1e-9)], "residual target 1e-09 cannot be met"),
        ([{"omega": 3.0, "damping": 0.1}], "takes the keys omega, zeta, band, residual"),
        (["fast"], "each item must be a frequency"),
    ],
)
def test_refusals_are_one_line(suppress, match):
    with pytest.raises(ValueError, match=match) as err:
        crane(suppress=suppress)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"omega": -1.0}, "omega"),
        ({"omega": math.inf}, "omega"),
        ({"omega": 1.0, "zeta": 1.0}, r"zeta \(damping ratio\) must be in \[0, 1\)"),
        ({"omega": 1.0, "band": 0.6}, r"band .* must be in \[0, 0.5\]"),
        ({"omega": 1.0, "residual": -1.0}, "residual"),
        ({"omega": 1.0, "residual": math.nan}, "residual"),
        ({"omega": True}, "omega"),
    ],
)
def test_mode_validation(kw, match):
    with pytest.raises(ValueError, match=match):
        Mode(**kw)


@pytest.mark.parametrize(
    "mode", [Mode(OMEGA0, band=0.02, residual=1e-3), Mode(OMEGA0, zeta=0.05, residual=1e-4)]
)
def test_robust_modes_with_a_target_duration(mode):
    p = crane(suppress=[mode], duration=8.0)
    assert p.duration == pytest.approx(8.0, rel=1e-9)
    worst = dense_worst(p, mode) if mode.band else residual(p, mode.omega, mode.zeta)
    assert worst <= mode.residual * (1 + 1e-9)
    peaks = p.peaks()
    for name in ("velocity", "acceleration", "jerk"):  # every limit still holds
        assert peaks[name] <= CRANE["limits"].bound(name) * (1 + 1e-9)
    with pytest.raises(ValueError, match="duration must be ≥ the minimum") as err:
        crane(suppress=[Mode(OMEGA0, band=0.05, residual=1e-3)], duration=7.0)
    assert "\n" not in str(err.value)


@settings(max_examples=40, deadline=None)
@given(
    distance=st.floats(0.05, 30.0),
    acceleration=st.floats(0.1, 5.0),
    jerk=st.one_of(st.none(), st.floats(0.5, 50.0)),
    period=st.floats(0.01, 0.3),
    boxes=st.sampled_from([2, 3, 4]),
    which=st.integers(1, 4),
    tau=st.floats(0.1, 3.0),
    shift=st.integers(-1, 2),
)
def test_c_member_with_prescribed_widths_equals_the_python_rule(
    distance, acceleration, jerk, period, boxes, which, tau, shift
):
    lim = Limits(velocity=1.0, acceleration=acceleration, jerk=jerk)
    base = windows_with_fixed(distance, lim, period, {}, boxes)
    i = min(which, boxes)
    fixed = {i: max(1, round(base.widths[i - 1] / tau) + shift) * tau}
    a = windows_with_fixed(distance, lim, period, fixed, boxes)
    b = with_fixed(distance, lim, period, fixed, boxes)
    assert (a is None) == (b is None)
    if a is not None:
        assert (a.gain, a.widths) == (b.gain, b.widths)


def _exhaustive(distance, limits, base, omegas):
    """The exact cancellation by trying every option (the former search): the 4 shortest
    single-width zeros per frequency and ZV, every combination; frequencies already on a zero
    of the member are left alone."""
    omegas = [w for w in omegas if not is_cancelled(base, w)]
    if not omegas:
        return base.duration, base, 0
    per = []
    for w in omegas:
        tau = 2 * math.pi / w
        found = []
        for i in range(1, base.boxes + 1):
            k0 = base.widths[i - 1] / tau
            for m in range(math.floor(k0) - 1, math.ceil(k0) + 3):
                member = with_fixed(distance, limits, base.period, {i: m * tau}) if m >= 1 else None
                if member is not None:
                    found.append((member.duration, {i: m * tau}))
        found.sort(key=lambda item: item[0])
        per.append([f for _, f in found[:4]] + [None])
    best = None
    for combo in itertools.product(*per):
        fixed, clash = {}, False
        for c in combo:
            for i, v in (c or {}).items():
                clash |= i in fixed and not math.isclose(fixed[i], v, rel_tol=1e-12)
                fixed[i] = v
        member = None if clash else (with_fixed(distance, limits, base.period, fixed)
                                     if fixed else base)  # fmt: skip
        if member is None:
            continue
        shaped = sum(c is None for c in combo)
        total = member.duration + sum(
            math.pi / w for w, c in zip(omegas, combo, strict=True) if c is None
        )
        if best is None or total < best[0]:
            best = (total, member, shaped)
    return best


@settings(max_examples=40, deadline=None)
@given(
    distance=st.floats(0.1, 100.0),
    velocity=st.floats(0.3, 10.0),
    acceleration=st.floats(0.3, 10.0),
    jerk=st.floats(0.3, 30.0),
    period=st.sampled_from([0.01, 0.05, 0.1]),
    periods=st.lists(st.floats(0.3, 4.0), min_size=1, max_size=2),
)
def test_pruned_exact_search_equals_trying_every_option(
    distance, velocity, acceleration, jerk, period, periods
):
    lim = Limits(velocity=velocity, acceleration=acceleration, jerk=jerk)
    base = optimal_windows(distance, lim, period)
    omegas = list(dict.fromkeys(2 * math.pi / t for t in periods))
    total, member, shaped = _exhaustive(distance, lim, base, omegas)
    p = plan(distance, lim, period=period, suppress=omegas)
    assert p.duration == pytest.approx(total, rel=1e-15, abs=0)  # the shaped sum's order
    assert p.suppression.windows == member and len(p.suppression.shapers) == shaped


def test_mode_tables_in_the_fmus_move_parameters_and_the_plan_file():
    from cosim.trajectory.planfile import move_from_parameters, plan_text

    move = move_from_parameters({
        "distance_x": 2.0, "velocity_limit_x": 0.5, "acceleration_limit_x": 0.5,
        "jerk_limit_x": 2.0, "period": 0.1,
        "suppress": [{"omega": OMEGA0, "zeta": 0.05, "band": 0.02, "residual": 2e-3}],
    })  # fmt: skip
    p = move.profile
    assert dense_worst(p, Mode(OMEGA0, zeta=0.05, band=0.02)) <= 2e-3
    text = plan_text(move)
    assert ("shaper" in text) == isinstance(p, ShapedProfile)
    with pytest.raises(ValueError, match="zeta"):
        move_from_parameters({"distance_x": 1.0, "suppress": [{"omega": 3.0, "zeta": 2.0}]})


@settings(max_examples=10, deadline=None)
@given(
    distance=st.floats(0.2, 20.0),
    velocity=st.floats(0.3, 3.0),
    acceleration=st.floats(0.3, 3.0),
    jerk=st.floats(0.5, 10.0),
    swing=st.floats(0.6, 3.0),
    zeta=st.sampled_from([0.0, 0.03]),
    band=st.sampled_from([0.0, 0.02, 0.05]),
    target=st.sampled_from([1e-3, 1e-2]),
)
def test_robust_choice_meets_its_target_and_beats_the_shapers_that_do(
    distance, velocity, acceleration, jerk, swing, zeta, band, target
):
    lim = Limits(velocity=velocity, acceleration=acceleration, jerk=jerk)
    mode = Mode(2 * math.pi / swing, zeta=zeta, band=band, residual=target * distance)
    base = plan(distance, lim, period=0.05)
    try:
        p = plan(distance, lim, period=0.05, suppress=[mode])
    except ValueError as err:  # only when nothing meets the target, in one line
        assert "cannot be met" in str(err) and "\n" not in str(err)
        for shaper in (zv(mode.omega, zeta), zvd(mode.omega, zeta)):
            assert dense_worst(ShapedProfile(base, shaper), mode) > mode.residual
        return
    worst = dense_worst(p, mode) if band else residual(p, mode.omega, zeta)
    assert worst <= mode.residual * (1 + 1e-6)
    for shaper in (zv(mode.omega, zeta), zvd(mode.omega, zeta)):
        shaped = ShapedProfile(base, shaper)
        if dense_worst(shaped, mode) <= mode.residual * (1 - 1e-6):
            assert p.duration <= shaped.duration * (1 + 1e-12)


def test_move_parameters_give_every_frequency_a_band_and_target():
    from cosim.trajectory.planfile import move_from_parameters

    common = {"distance_x": 2.0, "velocity_limit_x": 0.5, "acceleration_limit_x": 0.5,
              "jerk_limit_x": 2.0, "period": 0.1, "suppress": [OMEGA0]}  # fmt: skip
    move = move_from_parameters({**common, "suppress_band": 0.02, "suppress_residual": 1e-3})
    assert move.profile.suppression.modes == (Mode(OMEGA0, band=0.02, residual=1e-3),)
    assert dense_worst(move.profile, Mode(OMEGA0, band=0.02)) <= 1e-3
    exact = move_from_parameters({**common, "suppress_band": 0.0, "suppress_residual": 0.0})
    assert exact.profile.suppression.modes == (Mode(OMEGA0),)
    with pytest.raises(ValueError, match="suppress_residual must be a number > 0"):
        move_from_parameters({**common, "suppress_residual": -1.0})
