"""The crane feed-forward table: the simulated crane against small-angle theory, and the
paper's claims about smooth trajectories."""

from __future__ import annotations

import math
import subprocess
import sys

import pytest

from cosim.crane_table import TRAJECTORIES, crane_table, linear_residual
from cosim.models.crane import CraneParams
from cosim.trajectory import plan

PARAMS = CraneParams(length=0.5)
DX, DY = 0.5, 0.3


@pytest.fixture(scope="module")
def rows():
    return crane_table(PARAMS, DX, DY, multipliers=(2.0, 8.0), dt=0.002, settle=2.0)


def by(rows, name, m):
    (row,) = [r for r in rows if r.trajectory == name and r.multiplier == m]
    return row


@pytest.mark.parametrize("name", ["min_jerk", "min_snap", "min_crackle", "min_torque"])
def test_residual_swing_matches_small_angle_theory(rows, name):
    """Small swing (< 0.5°): the nonlinear crane leaves the residual of a linear pendulum."""
    m = 8.0
    row = by(rows, name, m)
    assert row.max_theta < 0.01
    profile = TRAJECTORIES[name](1.0, m * 2 * math.pi / PARAMS.omega0)
    theory = linear_residual(profile, math.hypot(DX, DY), PARAMS)
    assert row.residual_swing == pytest.approx(theory, rel=0.02)


def test_suppressed_smooth_move_leaves_no_swing(rows):
    row = by(rows, "smooth_suppressed", 8.0)
    assert row.residual_swing < 1e-10
    assert row.max_theta > 1e-3  # it did swing during the move


@pytest.mark.parametrize("m", [2.0, 8.0])
def test_smooth_beats_classical_residual_from_two_periods(rows, m):
    """The paper: from about 2π/ω0 on, the smooth trajectories leave (almost) no oscillation,
    unlike the polynomial ones (bang-bang has exact zeros at whole periods, so it is left out)."""
    smooth = by(rows, "smooth_suppressed", m).residual_swing
    for name in ("min_jerk", "min_snap", "min_crackle", "min_torque", "min_acceleration", "vmax"):
        assert smooth < 1e-3 * by(rows, name, m).residual_swing, name


def test_longer_moves_swing_less(rows):
    for name in ("min_jerk", "min_crackle", "smooth", "min_torque"):
        assert by(rows, name, 8.0).max_theta < by(rows, name, 2.0).max_theta, name


def test_unsuppressed_smooth_profile_has_a_whole_period_window():
    """At T = 2 T0 the cruise window 8P = T0 is a whole pendulum period: already a zero."""
    t0 = 2 * math.pi / PARAMS.omega0
    profile = plan(1.0, period=2 * t0 / 16)
    assert linear_residual(profile, 1.0, PARAMS) < 1e-12


def test_cli_writes_the_table(tmp_path):
    md, csv_path = tmp_path / "t.md", tmp_path / "t.csv"
    r = subprocess.run(
        [sys.executable, "-m", "cosim.cli", "crane-table", "--multipliers", "4", "--dt", "0.004",
         "--no-progress", "--markdown", str(md), "--csv", str(csv_path)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "| smooth_suppressed | 4 |" in md.read_text()
    lines = csv_path.read_text().splitlines()
    assert lines[0].startswith("trajectory,multiplier,duration,max_theta")
    assert len(lines) == 1 + len(TRAJECTORIES) + 1


def test_bad_input():
    with pytest.raises(ValueError, match="multipliers"):
        crane_table(PARAMS, multipliers=(-1.0,), trajectories=["smooth"])
    with pytest.raises(ValueError, match="unknown trajectory"):
        crane_table(PARAMS, multipliers=(1.0,), trajectories=["zigzag"])
