"""``cosim paper``'s disturbance section (cosim/paper/disturbances.py) at a reduced size: a
16 m cube flown for 6 s in calm air and in light and severe wind, and one weak-motor flight
past its fault. Its numbers are checked against the recorded 1 ms signals, recomputed here
independently of the section's own code."""

from __future__ import annotations

import argparse
import csv
import math

import numpy as np
import pytest

from cosim.paper.disturbances import (
    REFERENCES,
    DisturbanceSetup,
    Flight,
    flights,
    fly,
    recovery,
    render,
    shipped_fault,
)
from cosim.paper.document import Figure, Table, num
from cosim.paper.report import prepare
from cosim.trajectory.missions import cube_mission

SMALL = DisturbanceSetup(scale=0.25, duration=6.0, levels=("light", "severe"), losses=(),
                         series=True)  # fmt: skip


@pytest.fixture(scope="module")
def section(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    ctx = prepare(out, ["disturbances"], workers=1, disturbances=SMALL)
    data = ctx.data("disturbances")
    return out, data, render(ctx, data)


def _independent(series, reference: str, scale: float):
    """(error RMS, error max, di/dt RMS) from the recorded signals and the mission itself."""
    t = series["t"]
    ref = cube_mission(scale, reference=reference).derivatives(t)[0, :3, :]
    diff = series["position"] - ref
    err = np.sqrt(diff[0] ** 2 + diff[1] ** 2 + diff[2] ** 2)
    cur = series["current"]
    dt = t[1] - t[0]
    didt = (cur[:, 1:] - cur[:, :-1]) / dt
    return (
        math.sqrt(float(np.sum(err**2)) / err.size),
        float(err.max()),
        math.sqrt(float(np.sum(didt**2)) / didt.size),
    )


def test_a_row_matches_its_recorded_signals(section):
    out, data, blocks = section
    [table] = [b for b in blocks if isinstance(b, Table)]
    by_row = {(r.flight.row, r.flight.reference): r for r in data.results}
    r = by_row[("wind, severe", "min_snap")]
    rms, peak, didt = _independent(r.series, "min_snap", SMALL.scale)
    assert r.metrics["rms"] == pytest.approx(rms, rel=1e-12)
    assert r.metrics["max"] == pytest.approx(peak, rel=1e-12)
    assert r.metrics["didt_rms"] == pytest.approx(didt, rel=1e-9)
    # the rendered table and the CSV carry those numbers
    header = list(table.header)
    [row] = [row for row in table.rows if row[:2] == ("wind, severe", "minimum snap")]
    assert row[header.index("error RMS [m]")] == num(rms)
    assert row[header.index("di/dt RMS [A/s]")] == num(didt)
    with open(out / "disturbances.csv", newline="") as f:
        rows = {(x["disturbance"], x["reference"]): x for x in csv.DictReader(f)}
    assert float(rows[("wind, severe", "min_snap")]["rms"]) == pytest.approx(rms, rel=1e-12)
    assert len(rows) == 3 * len(REFERENCES)
    for block in blocks:
        if isinstance(block, Figure):
            assert (out / block.path).stat().st_size > 10_000


def test_calm_is_small_and_severe_wind_is_worse_than_light(section):
    _, data, _ = section
    rows = data.rows()
    assert set(rows) == {"calm", "wind, light", "wind, severe"}
    for ref in REFERENCES:
        calm = rows["calm"][ref].metrics
        assert all(math.isfinite(v) for v in calm.values())
        assert 0 < calm["rms"] <= calm["max"] < 0.1  # m, on a 16 m cube
        assert calm["saturated"] == 0
        light, severe = rows["wind, light"][ref].metrics, rows["wind, severe"][ref].metrics
        assert severe["rms"] > light["rms"] > calm["rms"]
        assert severe["wdot_rms"] > light["wdot_rms"]


def test_a_weak_motor_past_its_fault():
    fault_time, motor = shipped_fault()
    f = Flight("smooth", None, 0.6, 0.25, fault_time + 2.0, fault_time, motor, 0.05, True)
    r = fly(f)
    rms, _, _ = _independent(r.series, "smooth", 0.25)
    assert r.metrics["rms"] == pytest.approx(rms, rel=1e-12)
    t = r.series["t"]
    err = np.linalg.norm(r.series["position"]
                         - cube_mission(0.25).derivatives(t)[0, :3, :], axis=0)  # fmt: skip
    before = err[t < fault_time].max()
    after = err[t >= fault_time].max()
    assert after > before  # the fault pushes the vehicle off
    rec = r.metrics["recovery"]
    if math.isfinite(rec):  # from then on below the tolerance, just before not
        k = int(round((fault_time + rec) / 1e-3))
        assert err[k:].max() < f.tolerance <= err[k - 1]
    else:
        assert err[-1] >= f.tolerance


def _models_loop(f: Flight):
    """The flight's closed loop stepped in this process with the models (``cosim.models``, the
    C models' bindings) in the order wind, controller (the body's state at t_k), motors, body
    (the motors' new speeds): position (3, n) [m] at t_k, current (4, n) [A] at t_k+1."""
    from cosim.models.bldc import BldcMotor, BldcParams
    from cosim.models.closed_loop import reference_inputs
    from cosim.models.controller import GeometricController
    from cosim.models.multirotor import Aerodynamics, MultirotorBody, x500
    from cosim.models.wind import Wind
    from cosim.paper.disturbances import shipped_wind

    dt = 1e-3
    af = x500()
    body, ctl = MultirotorBody(af, aero=Aerodynamics()), GeometricController(None, af)
    motors = [BldcMotor(BldcParams(omega0=af.hover_omega())) for _ in range(4)]
    air = Wind(**{**shipped_wind(), "turbulence": f.level}) if f.level else None
    n = int(round(f.duration / dt))
    D = cube_mission(f.scale, reference=f.reference).derivatives(np.arange(n) * dt)
    pos, cur = np.empty((3, n)), np.empty((4, n))
    wind = {"wind_x": 0.0, "wind_y": 0.0, "wind_z": 0.0}
    for k in range(n):
        if f.loss and k == round(f.fault_time / dt):
            motors[f.motor - 1].set_fault(efficiency=1.0 - f.loss)
        o = body.outputs()
        pos[:, k] = o["x"], o["y"], o["z"]
        if air is not None:
            wind = {s: air.outputs()[s] for s in wind}
            air.step(dt)
        ctl.step(dt, **reference_inputs(D[:, :, k]), **{s: o[s] for s in ctl.state_names})
        inputs = dict(wind)
        for i, m in enumerate(motors):
            m.step(dt, omega_ref=ctl.outputs()[f"omega_ref_{i + 1}"])
            y = m.outputs()
            cur[i, k] = y["current"]
            inputs[f"omega_{i + 1}"] = y["omega"]
            inputs[f"thrust_efficiency_{i + 1}"] = y["thrust_efficiency"]
        body.step(dt, **inputs)
    return pos, cur


@pytest.mark.parametrize("reference, level, loss", [("smooth", "severe", 0.0),
                                                    ("min_snap", None, 0.6)])  # fmt: skip
def test_the_co_simulation_is_the_models_closed_loop(reference, level, loss):
    """The section's scenario (the FMUs through the native C loop) wired as the models' loop:
    with the same order (Gauss-Seidel, the controller's inputs and the wind one step late)
    the same flight to rounding; with the shipped Jacobi coupling close to it; the reference
    the controller received is the mission's at each step's start (the trajectory FMU's cube
    to rounding, the table FMU's samples exactly)."""
    common = dict(scale=0.25, duration=2.0, fault_time=1.0, series=True)
    pos, cur = _models_loop(Flight(reference, level, loss, **common))
    gs = fly(Flight(reference, level, loss, coupling="gauss-seidel", **common)).series
    jacobi = fly(Flight(reference, level, loss, **common)).series
    assert np.abs(gs["position"][:, :-1] - pos).max() < 1e-12  # m
    assert np.abs(gs["current"][:, 1:] - cur).max() < 1e-9  # A (omega0: 13 digits)
    off = np.abs(jacobi["position"][:, :-1] - pos).max()
    assert 1e-9 < off < 0.05  # m: two connections 1 ms late
    t = gs["t"]
    mission = cube_mission(0.25, reference=reference).derivatives(t)[0, :3, :]
    for s in (gs, jacobi):  # row k + 1: the input of the step from t_k
        assert np.abs(s["reference"][:, 1:] - mission[:, :-1]).max() < 1e-12


def test_recovery_time():
    t = np.arange(10) * 0.1
    assert recovery(t, np.zeros(10), 0.3, 0.5) == 0.0
    assert recovery(t, np.r_[np.zeros(5), np.ones(5)], 0.3, 0.5) == math.inf
    err = np.r_[np.zeros(4), np.ones(2), np.zeros(4)]
    assert recovery(t, err, 0.3, 0.5) == pytest.approx(0.3)  # back below at t = 0.6 s


def test_bad_setups_say_which_parameter():
    with pytest.raises(ValueError, match="scale must be a finite number > 0"):
        DisturbanceSetup(scale=-1.0)
    with pytest.raises(ValueError, match="turbulence level must be one of"):
        DisturbanceSetup(levels=("gale",))
    with pytest.raises(ValueError, match="efficiency loss must be in"):
        DisturbanceSetup(losses=(1.5,))
    with pytest.raises(ValueError, match="ends before the fault"):
        flights(DisturbanceSetup(duration=5.0))


def test_cli_off_refuses_its_own_section(tmp_path):
    from cosim.commands.paper import run

    args = argparse.Namespace(length=0.5, dx=0.5, dy=0.3, workers=None, hil=None,
                              no_progress=True, out=str(tmp_path), only=["disturbances"],
                              disturbances="off")  # fmt: skip
    with pytest.raises(ValueError, match="--disturbances off leaves out"):
        run(args)
    assert not any(tmp_path.iterdir())
