"""Replanning online in the trajectory FMU (fmus/trajectory/fmu.c, replan_at): the target
inputs and a rising edge of ``replan`` replan every axis from its reference state at the start
of the next step, synchronised by the function cosim.trajectory.plan_from_axes calls
(traj_plan_from_axes, fmus/trajectory/from_state.c). Checked on the FMU binary (FmuInstance)
and through the master (a scenario event): without a replan nothing changes bit for bit;
across the junction no derivative jumps (position .. pop on both sides); the end state is the
target exactly."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import session_fmus

import cosim
from cosim.fmi import FmuInstance
from cosim.spec import parse_scenario
from cosim.trajectory import Limits, State, plan_from, plan_from_axes

AXES = ("x", "y", "z", "psi")
ORDERS = ("", "v", "a", "j", "s", "c", "p")
COLUMNS = [o + a for a in AXES for o in ORDERS]
TARGETS = {"target_x": -1.0, "target_y": 2.0, "target_z": 0.5, "target_psi": 0.3,
           "target_vx": 0.2, "target_vy": 0.0, "target_vz": -0.1}  # fmt: skip
# a limited point-to-point move (per-axis limits: the replan plans within the same ones)
LIMITED = {"mission": "", "distance_x": 3.0, "distance_y": -1.0, "period": 0.3,
           **{f"{k}_limit_{a}": v for a in AXES
              for k, v in (("velocity", 1.5), ("acceleration", 2.0), ("jerk", 8.0),
                           ("snap", 60.0), ("crackle", 800.0), ("pop", 2e4))}}  # fmt: skip
LIMITS = Limits(velocity=1.5, acceleration=2.0, jerk=8.0, snap=60.0, crackle=800.0, pop=2e4)


@pytest.fixture(scope="module")
def traj():
    return session_fmus(["trajectory"])["trajectory"]


def _flight(path, params, steps, replan_at=None, targets=TARGETS, edges=1):
    """Step the FMU by `steps` (a list of step sizes); at the step starting at index
    `replan_at` the targets and a rising edge of replan (`edges` of them: false between)."""
    rows, times = [], []
    with FmuInstance(path, "traj", params) as fmu:
        rows.append(fmu.get(COLUMNS)), times.append(fmu.time)
        for i, h in enumerate(steps):
            inputs = {}
            if replan_at is not None and i == replan_at:
                inputs = {**targets, "replan": 1.0}
            elif replan_at is not None and edges > 1 and i == replan_at + 1:
                inputs = {"replan": 0.0}
            elif replan_at is not None and edges > 1 and i == replan_at + 2:
                inputs = {"replan": 1.0}
            fmu.step(h, inputs)
            rows.append(fmu.get(COLUMNS)), times.append(fmu.time)
        info = dict(
            zip(
                ("replans", "replans_refused", "motion_end"),
                fmu.get(["replans", "replans_refused", "motion_end"]),
                strict=True,
            )
        )
        log = list(fmu.log)
    return np.array(times), np.array(rows), info, log


def _jumps(rows, k):
    """|outputs after the step k - outputs before it| (the step spanning the junction)."""
    return np.abs(rows[k + 1] - rows[k - 1])


def test_targets_without_a_rising_edge_change_nothing_bit_for_bit(traj):
    steps = [0.05] * 40
    _, ref, info, _ = _flight(traj, LIMITED, steps)
    assert info["replans"] == 0.0
    with FmuInstance(traj, "traj", LIMITED) as fmu:
        got = [fmu.get(COLUMNS)]
        for h in steps:
            fmu.step(h, {**TARGETS, "replan": 0.0})
            got.append(fmu.get(COLUMNS))
    np.testing.assert_array_equal(np.array(got), ref)


@pytest.mark.parametrize(
    "params", [LIMITED, {"mission_scale": 0.05, "period": 0.25}], ids=["limited", "cube"]
)
def test_a_replan_is_continuous_up_to_pop_and_ends_exactly_in_the_target(traj, params):
    """A replan mid-motion: before it the rows are the plan's bit for bit; across the junction
    (steps of d and d/10 around it) every derivative's jump shrinks with the step (a jump in
    any order would stay); all axes arrive together in the target state."""
    t_r = 0.8
    jumps = {}
    for d in (1e-3, 1e-4):
        steps = [0.05] * 15 + [t_r - 0.75 - d, d, d] + [0.05] * 200
        k = 17  # the step starting at t_r
        times, rows, info, log = _flight(traj, params, steps, replan_at=k)
        _, ref, _, _ = _flight(traj, params, steps)
        assert info["replans"] == 1.0 and info["replans_refused"] == 0.0, log
        np.testing.assert_array_equal(rows[: k + 1], ref[: k + 1])
        assert math.isclose(times[k], t_r, abs_tol=1e-12)
        assert not np.array_equal(rows[k + 1], ref[k + 1])  # the replan is in play
        jumps[d] = _jumps(rows, k)
        # the end state, exact: positions at the targets, velocities the target velocities
        end = info["motion_end"]
        assert times[-1] > end
        last = rows[-1].reshape(4, 7)
        dt = times[-1] - end
        want_v = [TARGETS["target_vx"], TARGETS["target_vy"], TARGETS["target_vz"], 0.0]
        for a, name in enumerate(AXES):
            assert last[a, 0] == pytest.approx(TARGETS[f"target_{name}"] + want_v[a] * dt, abs=1e-9)
            assert last[a, 1] == pytest.approx(want_v[a], abs=1e-9)
            np.testing.assert_allclose(last[a, 2:], 0.0, atol=1e-9)
    scale = np.maximum(1.0, np.abs(rows).max(axis=0))
    # a continuous derivative: the jump over 2d is O(d) (ten times smaller at d/10); a
    # discontinuous one would keep its jump
    assert np.all(jumps[1e-4] <= 0.2 * jumps[1e-3] + 1e-9 * scale), (jumps[1e-3], jumps[1e-4])
    assert np.all(jumps[1e-4] <= 1e-2 * scale)


def test_the_replan_is_the_planners_synchronised_plan_from_the_reference_state(traj):
    """The FMU's replan is the Python planner's from the same state: both synchronise with
    one C function (traj_plan_from_axes, fmus/trajectory/from_state.c), so the FMU's rows
    are plan_from_axes' derivatives bit for bit."""
    from cosim import _csources
    from cosim._native import ffi
    from cosim._native import lib as core

    if _csources.digest() != ffi.string(core.cosim_core_digest()).decode():
        pytest.skip("cosim._core is older than fmus/ (rebuild: python cosim/_core_build.py)")
    steps = [0.05] * 16 + [0.05] * 60
    times, rows, info, log = _flight(traj, LIMITED, steps, replan_at=16)
    assert info["replans"] == 1.0, log
    t_r = times[16]
    start = rows[16].reshape(4, 7)
    vel = [TARGETS["target_vx"], TARGETS["target_vy"], TARGETS["target_vz"], 0.0]
    goals = [State(TARGETS[f"target_{a}"], vel[i]) for i, a in enumerate(AXES)]
    m = plan_from_axes([State(*s) for s in start], goals, LIMITS, period=0.3)
    assert info["motion_end"] == pytest.approx(t_r + m.duration, rel=1e-12)
    for j in (17, 30, 50, 70):
        want = np.concatenate([ax.derivatives(times[j] - t_r) for ax in m.axes])
        np.testing.assert_array_equal(rows[j], want)


def test_a_replan_the_cruise_alone_could_not_synchronise(traj):
    """x, moving at -0.47 m/s, is sent to -3 m at -0.2 m/s while y travels 9 m (8.5 s alone at
    P = 0.5 s): x cannot last exactly 8.5 s within the construction (each velocity ramp lasts
    at least 8 P), which the former synchronisation (the cruise slowed) refused; now every
    axis arrives together at the least common duration above it, exactly in its target."""
    lim = Limits(2.0, 3.0, 4.0, 20.0, 50.0, 1000.0)
    kinds = ("velocity", "acceleration", "jerk", "snap", "crackle", "pop")
    params = {"mission": "", "distance_x": -2.0, "period": 0.5,
              **{f"{k}_limit_{a}": lim.bound(k) for a in AXES for k in kinds}}  # fmt: skip
    steps = [0.25] * 12 + [0.25] * 80
    targets = {"target_x": -3.0, "target_y": 9.0, "target_z": 0.0, "target_psi": 0.0,
               "target_vx": -0.2, "target_vy": 0.0, "target_vz": 0.0}  # fmt: skip
    times, rows, info, log = _flight(traj, params, steps, replan_at=12, targets=targets)
    assert info["replans"] == 1.0 and info["replans_refused"] == 0.0, log
    start = [State(*s) for s in rows[12].reshape(4, 7)]
    assert start[0].velocity < -0.4  # x is mid-motion
    goals = [State(-3.0, -0.2), State(9.0), State(0.0), State(0.0)]
    m = plan_from_axes(start, goals, lim, period=0.5)
    alone = [plan_from(s, g, lim, period=0.5).duration for s, g in zip(start, goals, strict=True)]
    with pytest.raises(ValueError, match="is not reachable by this brake"):
        plan_from(start[0], goals[0], lim, period=0.5, duration=max(alone))
    assert m.duration > max(alone) * (1 + 1e-6)  # above the slowest alone: the gap
    assert m.axes[0].duration == pytest.approx(m.axes[1].duration, rel=1e-12)
    assert info["motion_end"] == pytest.approx(times[12] + m.duration, rel=1e-12)
    end = rows[-1].reshape(4, 7)
    after = times[-1] - times[12] - m.duration  # x moves on at its target velocity
    assert after > 0 and end[0, 0] == pytest.approx(-3.0 - 0.2 * after, abs=1e-9)
    assert end[0, 1] == pytest.approx(-0.2, abs=1e-12) and np.all(end[0, 2:] == 0.0)
    assert end[1, 0] == pytest.approx(9.0, abs=1e-9) and np.all(end[1, 1:] == 0.0)


def test_the_edge_replans_once_and_a_second_edge_replans_from_the_replan(traj):
    steps = [0.05] * 10 + [1e-4] * 3 + [0.05] * 10
    targets = {**TARGETS, "target_vx": 0.0, "target_vz": 0.0}
    # held true: one replan
    _, _, info, _ = _flight(traj, LIMITED, steps, replan_at=10, targets=targets)
    assert info["replans"] == 1.0
    # true, false, true: a second replan, from the first one's state, as continuous
    _, rows, info, log = _flight(traj, LIMITED, steps, replan_at=10, targets=targets, edges=2)
    assert info["replans"] == 2.0 and info["replans_refused"] == 0.0, log
    scale = np.maximum(1.0, np.abs(rows).max(axis=0))
    assert np.all(_jumps(rows, 12) <= 1e-2 * scale)


def test_a_refused_replan_keeps_the_motion_and_says_why(traj):
    steps = [0.05] * 30
    _, ref, _, _ = _flight(traj, LIMITED, steps)
    fast = {**TARGETS, "target_vx": 5.0}  # beyond velocity_limit_x = 1.5
    _, rows, info, log = _flight(traj, LIMITED, steps, replan_at=10, targets=fast)
    assert info["replans"] == 0.0 and info["replans_refused"] == 1.0
    np.testing.assert_array_equal(rows, ref)
    notes = [m for _, _, m in log if "step from t = 0.5 s: replan refused" in m]
    assert len(notes) == 1, log
    assert "refused (the motion in progress continues): x: target velocity" in notes[0]


def test_a_replan_through_the_master(traj, tmp_path):
    """A scenario event holds the targets and replan = 1 from t = 1 s: the recorded reference
    replans there (Python and C loops alike), continuous through pop, and arrives."""
    record = ", ".join(f'"traj.{c}"' for c in COLUMNS + ["replans", "motion_end"])
    text = f"""
name = "replan"
step = 0.001
stop_time = 9.0
record = [{record}]
[components.traj]
fmu = "{traj}"
parameters = {{ mission = "", distance_x = 3.0, period = 0.3, velocity_limit_x = 1.5 }}
[[events]]
at = 1.0
override = {{ "traj.target_x" = 1.0, "traj.target_y" = -0.5, "traj.replan" = 1 }}
"""
    path = tmp_path / "replan.toml"
    path.write_text(text)
    sc = parse_scenario(text, path)
    got = {}
    for backend in ("python", "native"):
        r = cosim.simulate(sc, backend=backend)
        assert r.ok, r.error
        got[backend] = r.record.rows
        assert r["traj.replans"][-1] == 1.0
        y = np.array([r[f"traj.{c}"] for c in COLUMNS]).T
        k = int(np.argmin(np.abs(r.time - 1.0)))
        scale = np.maximum(1.0, np.abs(y).max(axis=0))
        # across the junction the rows change no more than over the same time just before or
        # just after it (O(h) for a continuous derivative; a jump would stand out)
        across = np.abs(y[k + 1] - y[k - 1])
        near = np.maximum(np.abs(y[k - 1] - y[k - 3]), np.abs(y[k + 3] - y[k + 1]))
        bad = [COLUMNS[i] for i in np.flatnonzero(across > 2.0 * near + 1e-6 * scale)]
        assert not bad, [(c, across[COLUMNS.index(c)], near[COLUMNS.index(c)]) for c in bad]
        assert r["traj.motion_end"][-1] < 9.0
        assert r["traj.x"][-1] == pytest.approx(1.0, abs=1e-9)
        assert r["traj.y"][-1] == pytest.approx(-0.5, abs=1e-9)
        assert r["traj.vx"][-1] == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_array_equal(got["python"], got["native"])
