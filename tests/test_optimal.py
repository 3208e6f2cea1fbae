"""The true minimum time under the same limits (an LP), against Ruckig and the family."""

import math

import pytest

from cosim.trajectory import Limits, plan
from cosim.trajectory.optimal import family_gap, minimum_time

#: the issue's drone move limits (m/s .. m/s⁶)
DRONE = Limits(velocity=2.0, acceleration=3.0, jerk=10.0, snap=50.0, crackle=500.0, pop=5000.0)


def _ruckig(distance: float, v: float, a: float, j: float) -> float:
    ruckig = pytest.importorskip("ruckig", reason="ruckig (the reference planner) is absent")
    inp = ruckig.InputParameter(1)
    inp.current_position, inp.target_position = [0.0], [distance]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [v], [a], [j]
    traj = ruckig.Trajectory(1)
    assert ruckig.Ruckig(1).calculate(inp, traj) == ruckig.Result.Working
    return traj.duration


@pytest.mark.parametrize("distance", [0.5, -5.0])
def test_lp_reproduces_ruckig_jerk_limited_optimum(distance):
    # snap .. pop unbounded: the LP's input is the jerk, Ruckig's class of motions
    r = minimum_time(distance, Limits(velocity=2.0, acceleration=3.0, jerk=10.0),
                     intervals=100, rtol=1e-6)  # fmt: skip
    reference = _ruckig(abs(distance), 2.0, 3.0, 10.0)
    assert r.order == 3
    assert r.duration == pytest.approx(reference, rel=1.5e-3)
    assert r.excess < 1e-3  # the bounds hold between the grid points too, nearly
    assert r.grid_error < 2e-3


def test_family_gap_to_the_true_minimum_by_move_length():
    # the case: a 0.5 m drone move, 2.341 s against 1.643 s (+42.5 %) by its own LP
    short = family_gap(0.5, DRONE, intervals=100, coarse=False)
    assert short.family == plan(0.5, DRONE).duration
    assert short.reference.duration == pytest.approx(1.643, rel=2e-3)
    assert short.ratio == pytest.approx(0.425, abs=0.01)
    # a longer move: the cruise dominates and the family's fixed-shape ramps cost little
    long = family_gap(5.0, DRONE, intervals=100, coarse=False)
    assert 0.0 < long.ratio < 0.08
    # the family is one feasible motion: the minimum is never longer (up to the grid)
    for g in (short, long):
        assert g.reference.duration <= g.family * (1 + g.reference.excess + 1e-3)
    # lower bounds that hold for any motion: D/V, bang-bang acceleration, bang-bang jerk
    for g in (short, long):
        d = g.distance
        bounds = (d / 2.0, 2 * math.sqrt(d / 3.0), (32 * d / 10) ** (1 / 3))
        assert g.reference.duration >= max(bounds)


def test_lp_bound_only_at_the_family_peaks_is_close_to_the_family():
    # bounded at the family's own peaks, the minimum is close to the family's duration: the
    # gap comes from the limits the family's shape cannot reach, not from a slow member
    family = plan(0.5, DRONE)
    own = Limits(**{k: v for k, v in family.peaks().items() if k != "displacement"})
    r = minimum_time(0.5, own, intervals=100, upper=family.duration, coarse=False)
    assert 0.0 <= family.duration / r.duration - 1.0 < 0.03


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"distance": 0.0}, "distance"),
        ({"limits": Limits()}, "at least one finite limit"),
        ({"limits": 3.0}, "limits must be a Limits"),
        ({"intervals": 7}, "intervals must be an even integer in 8 .. 20000"),
        ({"intervals": 101}, "intervals"),
        ({"rtol": 0.0}, "rtol must be a number in 1e-9 .. 0.1"),
        ({"upper": -1.0}, "upper"),
    ],
)
def test_bad_input(kwargs, match):
    args = {"distance": 1.0, "limits": DRONE, **kwargs}
    with pytest.raises(ValueError, match=match):
        minimum_time(args.pop("distance"), args.pop("limits"), **args)


def test_cosim_paper_states_the_gap_from_its_numbers(monkeypatch):
    from cosim.paper import claims

    monkeypatch.setattr(claims, "GAP_DISTANCES", (0.5,))
    gaps = claims._gaps_to_minimum_time()
    assert len(gaps) == 1 and gaps[0].ratio > 0.3  # a short move: far from the minimum
    text = claims._gap_evidence(gaps)
    assert f"{gaps[0].family:.4g} s against {gaps[0].reference.duration:.4g} s" in text
    assert "jerk" in text and "cosim/trajectory/optimal.py" in text
