"""The cube mission under wind and a motor fault: the paper's smooth crackle legs against
minimum snap and minimum jerk legs of equal duration (the table in docs/physics.md).

    .venv/bin/python docs/disturbances.py               # the table (about 2 min on one core)
    .venv/bin/python docs/disturbances.py --only wind   # its wind rows (about 1 min)
    .venv/bin/python docs/disturbances.py --only faults # its motor-fault rows (about 1 min)
    .venv/bin/python docs/disturbances.py --scale 0.25  # a 16 m cube (peak 3.5 m/s)
    .venv/bin/python docs/disturbances.py --quick       # 10 s of the mission, to try it

The closed loop is the one of the co-simulation's quad scenarios, stepped in process with the
project's models at 1 ms (``cosim.models``: the geometric controller, four BLDC motors under
their ESC speed loops, the x500 body with its air — rotor drag, rolling moments, body drag —
and the wind model of fmus/wind/wind.c), each component once per step in the order wind,
controller (the body's state at the step's start), motors, body. Three references over the same
path (0, 0, 0) -> (64, 64, 64) m and back, 16 s per leg, yaw 0 -> 2 pi -> 0
(``cosim.trajectory.missions.cube_mission``): smooth (P = 1 s), minimum snap, minimum jerk.

Disturbances (the shipped quad_cube_wind and quad_cube_motor_fault, fmus/wind and
fmus/bldc_motor): calm air; a 3 m/s mean wind towards +x +y with light, moderate or severe
Dryden turbulence (MIL-F-8785C at 30 m, seed 1, the same field for every reference) and a 4 m/s
1-cos gust towards -x from t = 20 s for 2 s; in calm air, motor 3's propeller losing 20, 40 or
60 % of its efficiency (thrust and drag torque) at t = 17 s, mid-mission (the fault set between
two steps, as a scenario event sets a tunable parameter).

Measured per run: the position error's RMS and maximum [m] against the reference, the peak
tilt [deg] (the angle between the body's z axis and the vertical), the rotor accelerations'
RMS and peak over the four motors [rad/s^2] (the motors' omega_dot), the current roughness
(the RMS over the four motors of di/dt [A/s], from the 1 ms samples) and, for a fault, the
recovery time [s]: from the fault until the error stays below 0.5 m ("never" when it does not,
0 when it never left).
The mixer's saturated steps (the controller's ``saturated`` output: a rotor speed command at
its limit, priorities roll/pitch > thrust > yaw) are counted beside them: where they are many,
the rotor accelerations and currents are those of the saturation, not of the reference.
"""

from __future__ import annotations

import argparse
import datetime
import math
import time

import numpy as np

from cosim.models.bldc import BldcMotor, BldcParams
from cosim.models.closed_loop import reference_inputs
from cosim.models.controller import GeometricController
from cosim.models.multirotor import Aerodynamics, MultirotorBody, x500
from cosim.models.wind import Wind
from cosim.trajectory.missions import cube_mission

DT = 1e-3
REFERENCES = {"smooth": "smooth crackle", "min_snap": "minimum snap", "min_jerk": "minimum jerk"}
#: the wind of cosim/scenarios/quad_cube_wind.toml (its turbulence level varied)
WIND = dict(mean_speed=3.0, mean_heading=45.0, altitude=30.0, seed=1, gust_amplitude=4.0,
            gust_heading=180.0, gust_start=20.0, gust_length=2.0)  # fmt: skip
FAULT_TIME, FAULT_MOTOR = 17.0, 3
TOLERANCE = 0.5  # m


def fly(
    reference: str,
    wind: dict | None,
    loss: float = 0.0,
    duration: float | None = None,
    scale: float = 1.0,
):
    """One closed-loop cube flight (``scale``: of the cube's edge); the metrics of the
    module's docstring."""
    traj = cube_mission(scale, reference=reference)
    af = x500()
    body = MultirotorBody(af, aero=Aerodynamics())
    ctl = GeometricController(None, af)
    hover = af.hover_omega()
    motors = [BldcMotor(BldcParams(omega0=hover)) for _ in range(4)]
    air = Wind(**wind) if wind is not None else None
    T = traj.duration + 1.0 if duration is None else duration
    n = int(round(T / DT))
    t = np.arange(n) * DT
    D = traj.derivatives(t)
    err, tilt = np.empty(n), np.empty(n)
    wdot, cur = np.empty((4, n)), np.empty((4, n))
    names = ctl.state_names
    saturated = 0
    gust = {"wind_x": 0.0, "wind_y": 0.0, "wind_z": 0.0}
    for k in range(n):
        if loss and abs(t[k] - FAULT_TIME) < 0.5 * DT:
            motors[FAULT_MOTOR - 1].set_fault(efficiency=1.0 - loss)
        o = body.outputs()
        err[k] = math.dist((o["x"], o["y"], o["z"]), D[0, :3, k])
        tilt[k] = math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (o["qx"] ** 2 + o["qy"] ** 2))))
        if air is not None:
            y = air.outputs()
            gust = {"wind_x": y["wind_x"], "wind_y": y["wind_y"], "wind_z": y["wind_z"]}
            air.step(DT)
        ctl.step(DT, **reference_inputs(D[:, :, k]), **{s: o[s] for s in names})
        co = ctl.outputs()
        saturated += co["saturated"] > 0.5
        inputs = dict(gust)
        for i, m in enumerate(motors):
            m.step(DT, omega_ref=co[f"omega_ref_{i + 1}"])
            y = m.outputs()
            wdot[i, k], cur[i, k] = y["omega_dot"], y["current"]
            inputs[f"omega_{i + 1}"] = y["omega"]
            inputs[f"thrust_efficiency_{i + 1}"] = y["thrust_efficiency"]
        body.step(DT, **inputs)
    didt = np.diff(cur, axis=1) / DT
    out = {
        "rms": float(np.sqrt(np.mean(err**2))), "max": float(np.max(err)),
        "tilt": math.degrees(float(np.max(tilt))),
        "wdot_rms": float(np.sqrt(np.mean(wdot**2))), "wdot_max": float(np.max(np.abs(wdot))),
        "didt_rms": float(np.sqrt(np.mean(didt**2))), "saturated": int(saturated),
    }  # fmt: skip
    if loss:
        after = t >= FAULT_TIME
        bad = np.nonzero(after & (err >= TOLERANCE))[0]
        out["recovery"] = 0.0 if bad.size == 0 else (
            math.inf if bad[-1] == n - 1 else float(t[bad[-1] + 1] - FAULT_TIME))  # fmt: skip
    return out


def cases(quick: bool, only: str | None):
    if only != "faults":
        yield "calm", None, 0.0
        for level in ("light", "moderate", "severe"):
            yield f"wind, {level}", {**WIND, "turbulence": level}, 0.0
    if not quick and only != "wind":
        for loss in (0.2, 0.4, 0.6):
            yield f"motor 3 -{round(100 * loss)} % at 17 s", None, loss


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="10 s of the mission, no faults")
    ap.add_argument("--only", choices=("wind", "faults"), help="one half of the table")
    ap.add_argument(
        "--scale",
        type=float,
        default=1.0,
        help="of the cube's 64 m edge (default 1: the paper's mission)",
    )
    args = ap.parse_args(argv)
    duration = 10.0 if args.quick else None
    start = time.perf_counter()
    print(
        f"# measured {datetime.date.today().isoformat()}, docs/disturbances.py "
        f"({'10 s, quick' if args.quick else 'the whole 34 s mission'}, cube edge "
        f"{64 * args.scale:g} m, 1 ms steps)\n"
    )
    print(
        "| disturbance | reference | error RMS / max [m] | peak tilt [deg] | rotor accel. "
        "RMS / peak [rad/s²] | di/dt RMS [A/s] | mixer saturated [ms] | recovery [s] |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for label, wind, loss in cases(args.quick, args.only):
        for ref, name in REFERENCES.items():
            r = fly(ref, wind, loss, duration, args.scale)
            rec = "" if not loss else ("never" if math.isinf(r["recovery"])
                                       else f"{r['recovery']:.2f}")  # fmt: skip
            print(f"| {label} | {name} | {r['rms']:.3f} / {r['max']:.3f} | {r['tilt']:.1f} | "
                  f"{r['wdot_rms']:.0f} / {r['wdot_max']:.0f} | {r['didt_rms']:.0f} | "
                  f"{r['saturated']} | {rec} |",
                  flush=True)  # fmt: skip
    print(f"\n({time.perf_counter() - start:.0f} s)")


if __name__ == "__main__":
    main()
