"""plan_from_axes (cosim/trajectory/from_state.py; the synchronisation in C,
traj_plan_from_axes in fmus/trajectory/from_state.c, shared with the trajectory FMU's replan):
every synchronised request whose axes are each plannable alone is planned — all axes lasting
one duration, each exact at both ends and within its limits — and a refusal names an axis
that is refused alone. Also the exact-duration constructions it relies on (cruises at the
end speeds, a dwell at rest) through plan_from(duration=)."""

from __future__ import annotations

import numpy as np
import pytest

from cosim.trajectory import Limits, State, plan_from, plan_from_axes

NAMES = ("velocity", "acceleration", "jerk", "snap", "crackle", "pop")
#: a multirotor-like axis (m, s), as tests/test_plan_from.py
LIMITS = Limits(2.0, 3.0, 4.0, 20.0, 50.0, 1000.0)


def _check_axis(pf, start: State, target: State, limits: Limits, samples: int) -> None:
    """Exact start and end (1e-9 of each order's scale), every limit on a grid and by peaks."""
    s = np.array(start.as_tuple())
    scale = np.array([max(1.0, abs(s[0]))] + [max(1.0, limits.bound(n)) for n in NAMES])
    assert np.all(np.abs(pf.derivatives(0.0) - s) <= 1e-9 * scale)
    end = pf.derivatives(pf.duration)
    want = np.array([target.position, target.velocity, 0, 0, 0, 0, 0])
    assert np.all(np.abs(end - want) <= 1e-9 * scale), (end, want)
    before = pf.derivatives(pf.duration * (1 - 1e-12))  # the pieces themselves arrive there
    assert np.all(np.abs(before[:2] - want[:2]) <= 1e-9 * scale[:2]), (before, want)
    d = np.abs(pf.derivatives(np.linspace(0.0, pf.duration, samples)))
    peaks = pf.peaks()
    for order, name in enumerate(NAMES, start=1):
        bound = limits.bound(name) * (1 + 1e-9)
        assert d[order].max() <= bound and peaks[name] <= bound, (name, d[order].max())


def _alone_refused(starts, targets, limits, period) -> list[int]:
    out = []
    for i, (s, t) in enumerate(zip(starts, targets, strict=True)):
        try:
            plan_from(s, t, limits, period=period)
        except ValueError:
            out.append(i)
    return out


@pytest.mark.parametrize("period", [0.5, 0.2])
def test_every_request_whose_axes_plan_alone_is_synchronised(period):
    """Seeded, 1500 requests of three axes per period: starts moving (velocity to ±0.6 V,
    acceleration ±0.4 A, jerk ±0.3 J, snap ±0.2 S: some axes cannot be braked alone), targets
    within ±3 m moving at up to ±0.5 V (a third at rest). Planned: one duration to 1e-12,
    each axis checked on every 25th request; refused: only with an axis refused alone, named."""
    rng = np.random.default_rng(34 + int(10 * period))
    planned = refused = 0
    frac = np.array([0.6, 0.4, 0.3, 0.2])
    lim = np.array([LIMITS.bound(n) for n in NAMES[:4]])
    for k in range(1500):
        starts = [
            State(rng.uniform(-3, 3), *(rng.uniform(-1, 1, 4) * frac * lim)) for _ in range(3)
        ]
        at_rest = k % 3 == 0
        targets = [
            State(rng.uniform(-3, 3), 0.0 if at_rest else rng.uniform(-0.5, 0.5) * LIMITS.velocity)
            for _ in range(3)
        ]
        try:
            m = plan_from_axes(starts, targets, LIMITS, period=period, names=("x", "y", "z"))
        except ValueError as exc:
            bad = _alone_refused(starts, targets, LIMITS, period)
            assert bad, f"request {k} refused with every axis plannable alone: {exc}"
            assert str(exc).startswith(("x: ", "y: ", "z: ")) and "\n" not in str(exc)
            assert "xyz".index(str(exc)[0]) in bad, (str(exc), bad)
            refused += 1
            continue
        planned += 1
        durations = [a.duration for a in m.axes if a.duration > 0.0]
        assert max(durations) - min(durations) <= 1e-12 * max(durations), durations
        slowest_alone = max(plan_from(s, t, LIMITS, period=period).duration
                            for s, t in zip(starts, targets, strict=True))  # fmt: skip
        assert m.duration >= slowest_alone * (1 - 1e-12)
        if k % 25 == 0:
            for a, s, t in zip(m.axes, starts, targets, strict=True):
                _check_axis(a, s, t, LIMITS, 801)
    assert planned > 1000 and refused > 0, (planned, refused)


def test_the_common_duration_above_a_gap_is_the_least_reached():
    """An axis that cannot last exactly the slowest's duration at this period (every velocity
    ramp lasts at least 8 P = 4 s: from -0.36 m/s to -0.05 m/s over -1 m after a 2 s brake,
    10 s lies in a gap of the durations this construction reaches) makes every axis last the
    least duration it reaches above it; that exact duration is refused in one line naming
    the axis."""
    starts = [State(1.2495287654878302, -0.3833620989288389, 0.02424208188784438), State(0.0)]
    targets = [State(-0.47756456867075814, -0.05450404294368916), State(12.0)]
    assert plan_from(starts[1], targets[1], LIMITS, period=0.5).duration == pytest.approx(10.0)
    with pytest.raises(ValueError, match=r"^duration \S+ s is not reachable by this"):
        plan_from(starts[0], targets[0], LIMITS, period=0.5, duration=10.0)
    m = plan_from_axes(starts, targets, LIMITS, period=0.5, names=("x", "y"))
    assert m.axes[0].duration == pytest.approx(m.axes[1].duration, rel=1e-12)
    assert m.duration > 10.0 + 0.05
    for a, s, t in zip(m.axes, starts, targets, strict=True):
        _check_axis(a, s, t, LIMITS, 2001)
    # just below the common duration found, the axis is refused (the least one is found)
    with pytest.raises(ValueError, match=r"^duration .* s is not reachable by this"):
        plan_from(starts[0], targets[0], LIMITS, period=0.5, duration=m.duration - 0.05)
    with pytest.raises(ValueError, match=r"^x: duration \S+ s is not reachable by this const"):
        plan_from_axes(starts, targets, LIMITS, period=0.5, duration=10.0, names=("x", "y"))


@pytest.mark.parametrize(
    "start, target, duration, where",
    [
        # finish, then wait at the target (v1 = 0)
        (State(0.51780608, -0.35912002), State(-0.47756456867075814), 8.0, "end"),
        # from rest (no brake): wait, then go; the ramp to 0.5 m/s alone covers the 1 m
        (State(0.0), State(1.0, 0.5), 9.0, "start"),
        # neither end at rest: part of the time cruising at the target velocity
        (State(2.7, -0.61, -0.33), State(-1.7, -0.2256), 7.0, "end"),
    ],
)
def test_exact_durations_with_cruises_or_a_dwell(start, target, duration, where):
    """Durations the slowed cruise does not reach: a cruise at an end speed (at rest: a
    dwell) before the first ramp or after the last, exact, within the limits."""
    pf = plan_from(start, target, LIMITS, period=0.5, duration=duration)
    assert pf.duration == pytest.approx(duration, rel=1e-12)
    _check_axis(pf, start, target, LIMITS, 4001)
    t0 = pf.brake_duration if where == "start" else duration - 0.3
    part = pf.derivatives(t0 + np.linspace(0.0, 0.3, 7))
    speed = start.velocity if where == "start" else target.velocity
    assert np.all(np.abs(part[1] - speed) <= 1e-12) and np.all(part[2:] == 0.0), part[:3]


def test_exact_durations_are_exact_or_refused_in_one_line():
    """Seeded, 400 starts on family motions (pop included) to targets moving at up to ±V, each
    asked for a duration between its minimum and three times it: planned exactly that long
    (1e-12), exact at both ends and within the limits, or refused with the one line of a
    duration the construction does not reach at this period (never built wrong)."""
    from cosim.trajectory import plan

    rng = np.random.default_rng(7)
    exact = refused = 0
    for k in range(400):
        base = plan(rng.uniform(-6, 6), LIMITS, period=0.2)
        start = State(*base.derivatives(rng.uniform(0, base.duration)))
        target = State(rng.uniform(-6, 6), rng.uniform(-1, 1) * LIMITS.velocity)
        fastest = plan_from(start, target, LIMITS, period=0.2).duration
        want = fastest * rng.uniform(1.0, 3.0)
        try:
            pf = plan_from(start, target, LIMITS, period=0.2, duration=want)
        except ValueError as exc:
            text = str(exc)
            assert text.startswith("duration ") and "is not reachable by this brake" in text
            assert "\n" not in text
            refused += 1
            continue
        exact += 1
        assert pf.duration == pytest.approx(want, rel=1e-12)
        if k % 4 == 0:
            _check_axis(pf, start, target, LIMITS, 801)
    assert exact > 300, (exact, refused)
