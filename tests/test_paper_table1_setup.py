"""The Table 1 set-up search (`cosim paper`, section table1_setup): its score on results made
from the paper's own numbers, and its cases (unique, one per set-up and row)."""

from __future__ import annotations

import math

import pytest

from cosim.crane_table import CaseResult
from cosim.models.crane import CraneMetrics
from cosim.paper import paperdata, table1_setup
from cosim.paper.context import Context, CraneSetup, merge_cases


def results(factor):
    """Results whose three scored columns are the paper's times ``factor(row, column)``."""
    out = []
    for i, row in enumerate(paperdata.TABLE1):
        m = CraneMetrics(row.max_theta * factor(i, 0), row.max_error_x * factor(i, 1),
                         row.max_error_y * factor(i, 2), row.torque_cost, 0.0)  # fmt: skip
        out.append(CaseResult(row.name, 1.0, m, 0.0, 0.0, 0.0, 10))
    return out


SETUP = table1_setup.SetUp(0.5, 0.5, 30.0, "period")


def test_the_papers_own_numbers_reproduce_the_table():
    s = table1_setup.score(SETUP, results(lambda i, c: 1.0))
    assert s.spread == 0.0 and s.reproduces and s.up_to_scale
    assert s.medians == (1.0, 1.0, 1.0)


def test_a_constant_factor_per_column_is_a_scale_not_a_reproduction():
    s = table1_setup.score(SETUP, results(lambda i, c: (119.0, 3.0, 0.2)[c]))
    assert s.spread == pytest.approx(0.0, abs=1e-12)
    assert not s.reproduces and s.up_to_scale
    assert s.medians == pytest.approx((119.0, 3.0, 0.2))


def test_one_row_off_breaks_the_scale_and_raises_the_spread():
    n = len(paperdata.TABLE1)
    s = table1_setup.score(SETUP, results(lambda i, c: 10.0 if i == 6 else 1.0))
    assert not s.up_to_scale
    # one row of n at ln 10 from the others: std = ln 10 sqrt(n - 1) / n in every column
    assert s.spread == pytest.approx(math.log(10) * math.sqrt(n - 1) / n)
    assert s.spread_without == 0.0  # row 6 is the one scored apart (Vmax_Lightning)
    assert paperdata.TABLE1[6].name == table1_setup.EXCLUDED


def test_a_failed_run_leaves_the_setup_unscored():
    rs = results(lambda i, c: 1.0)
    rs[3] = CaseResult("x", 1.0, rs[3].metrics, 0.0, 0.0, 0.0, 10, None, "ValueError: singular")
    assert table1_setup.score(SETUP, rs) is None


def test_cases_are_one_per_setup_and_row_with_the_setups_move_and_cable():
    ctx = Context("/nonexistent", CraneSetup(), lambda c, n: None)
    cases = table1_setup.cases(ctx)
    assert len(merge_cases(cases)) == len(cases) == (
        len(table1_setup.setups()) * len(paperdata.TABLE1))
    s = table1_setup.setups()[-1]
    case = table1_setup._case(ctx, s, paperdata.TABLE1[0])
    assert case.params.length == s.length
    assert (case.dx, case.dy) == pytest.approx((s.dx, s.dy))
    assert math.hypot(case.dx, case.dy) == pytest.approx(s.distance)
    unit = 2 * math.pi / case.params.omega0 * table1_setup.READINGS[s.reading]
    assert case.profile.duration == pytest.approx(paperdata.TABLE1[0].multiplier * unit)
