"""``flightstack hil ... -- offboard --follow KEY`` (issue 34, item 4): PX4 SITL flies the
co-simulated x500 and a target published mid-flight replans the reference
(flightstack/offboard/follow.py).

Without PX4 (here): the stand-in PX4 (tests/conftest.py) and the command line — ``--follow``
and ``--follow-period`` pass through ``hil -- offboard`` and bad ones are refused in one line
while the arguments are parsed, before anything starts; and the analysis the PX4 test puts on
the motor currents at the junction, on a synthetic record with and without a transient.

With PX4 (``PX4_SITL_BIN``, marked ``sitl`` and ``slow``; skipped otherwise, saying why):
the 0.15 cube with perfect sensors, a target published 15 s into the run on a unix-socket zenoh
endpoint in the run folder (the flight's own session, ``--no-zenoh --zenoh-config``); what the
fake-autopilot test (tests/test_flightstack_follow.py) asserts — the replan recorded, no jump
in any commanded column at its tick, the reference ending in the target — plus what only the
co-simulation can tell: the vehicle's truth at the target, and the rotor currents at the
junction against the steady flight. The two bounds on the currents (below) are first choices
written without a PX4 build on the machine: not yet checked against a PX4 flight.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from flightstack.mission.setpoints import NED_COLUMNS
from flightstack.report.hil import HANDOVER_WINDOW

KEY = "test/follow"
#: the target (mission frame as flown: m, z up; rad), as in the SITL test
TARGET = {"x": 2.0, "y": -1.0, "z": 1.0, "psi": 0.5}
#: s after the run's telemetry starts that the target is published: 15 s into the 34 s cube,
#: so that the steady flight before the junction gives the currents a scale
PUBLISH_AFTER = 15.0
#: the junction window's peak |dI/dt| within this many times the largest of the steady
#: flight's windows of the same length: a transient at the junction would be the flight's
#: largest (a 1 A step through a 10 ms lag peaks at 100 A/s)
TRANSIENT_BOUND = 1.5
#: the junction's peak |ω̇| over the steady part's median: the bound the suite puts on a
#: switch of setpoint stream (tests/test_hil_sitl.py, flightstack.report.hil.chatter)
CHATTER_BOUND = 8.0


def junction_transient(rec, tj: float, lo: float, hi: float,
                       window: float = HANDOVER_WINDOW) -> dict:  # fmt: skip
    """The motors' currents at a junction at co-simulated ``tj`` s against the steady flight
    ``lo`` .. ``hi`` s: the largest |dI/dt| (A/s, all four motors) in ``[tj, tj + window)``
    and in each whole window of that length in ``[lo, hi]`` clear of it; ``ratio``: the
    junction's over the largest of the others."""
    t = rec.rows[:, 0]

    def peak(a: float, b: float) -> float:
        w = (t >= a) & (t < b)
        if w.sum() < 3:
            return math.nan
        rates = [np.diff(rec.column(f"motor_{i}.current")[w]) / np.diff(t[w])
                 for i in range(1, 5)]  # fmt: skip
        return float(np.max(np.abs(np.concatenate(rates))))

    junction = peak(tj, tj + window)
    starts = np.arange(lo, hi - window + 1e-9, window)
    others = [peak(a, a + window) for a in starts if a + window <= tj or a >= tj + window]
    others = [v for v in others if math.isfinite(v)]
    largest = max(others) if others else math.nan
    ratio = junction / largest if largest > 0 else math.nan
    return {"junction_A_per_s": junction, "steady_largest_A_per_s": largest,
            "windows": len(others), "ratio": ratio}  # fmt: skip


# ------------------------------------------------------------------ without PX4


@pytest.mark.parametrize(
    "flight, option, message",
    [
        (["--follow", ""], "--follow", "not empty"),
        (["--follow", "test/*"], "--follow", "none of * $ ? #"),
        (["--follow", "test//follow"], "--follow", "no empty chunk between /"),
        (["--follow", KEY, "--follow-period", "0"], "--follow-period", "a finite number > 0"),
        (["--follow", KEY, "--follow-period", "nan"], "--follow-period", "a finite number > 0"),
        (["--follow", KEY, "--follow-period", "-0.5"], "--follow-period", "a finite number > 0"),
    ],
)
def test_hil_refuses_bad_follow_arguments_in_one_line(stand_in_px4, capsys, flight, option,
                                                      message):  # fmt: skip
    from flightstack.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["hil", "--px4", str(stand_in_px4), "--", "offboard", *flight])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith(f"flightstack offboard: error: argument {option}: ")
    assert message in err[0] and repr(flight[-1]) in err[0]


def test_hil_takes_follow_and_its_period(stand_in_px4, capsys):
    """Good --follow arguments pass the flight's parse (which comes first): what refuses
    the command is then hil's own --sim-time, the next check."""
    from flightstack.cli import build_parser, main

    code = main(["hil", "--px4", str(stand_in_px4), "--sim-time", "0", "--", "offboard",
                 "--follow", KEY, "--follow-period", "0.2"])  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "--sim-time must be a finite number > 0" in err[0]
    args = build_parser().parse_args(["offboard", "--follow", KEY, "--follow-period", "0.2"])
    assert (args.follow, args.follow_period) == (KEY, 0.2)
    assert build_parser().parse_args(["offboard"]).follow is None


def test_the_junction_analysis_sees_a_step_and_not_a_smooth_motion():
    """A synthetic record: four motors' currents following a slow motion (1 A at 0.3 Hz, a
    ramp) with the same small ripple everywhere (0.02 A per row); with a 1 A step through a
    first-order lag of 10 ms (the rotor's time constant is 12.5-25 ms: DESIGN's x500) at the
    junction the ratio is far above the bound, without it at most 1."""
    from cosim.results import RunRecord

    dt = 0.004  # the hil record's interval (flightstack hil --output-interval)
    t = np.arange(0.0, 40.0, dt)
    rng = np.random.default_rng(7)
    tj = 17.3

    def record(step: float):
        cols, data = [], [t]
        for i in range(1, 5):
            ripple = 0.02 * rng.standard_normal(t.size)
            lag = 1.0 - np.exp(-np.maximum(t - tj, 0.0) / 0.01)
            cols.append(f"motor_{i}.current")
            data.append(8.0 + np.sin(2 * np.pi * 0.3 * t) + 0.05 * t + ripple + step * lag)
        return RunRecord.from_meta(cols, np.column_stack(data), {})

    smooth = junction_transient(record(0.0), tj, 2.0, 38.0)
    stepped = junction_transient(record(1.0), tj, 2.0, 38.0)
    assert smooth["windows"] == 34  # 36 whole windows in 2 .. 38 s, two overlap the junction
    assert smooth["ratio"] <= 1.0 < TRANSIENT_BOUND < 2.0 < stepped["ratio"], (smooth, stepped)
    assert stepped["steady_largest_A_per_s"] == pytest.approx(smooth["steady_largest_A_per_s"],
                                                              rel=0.3)  # fmt: skip


# ------------------------------------------------------------------ PX4 SITL


@pytest.mark.sitl
@pytest.mark.slow  # about 2 minutes: PX4's start, estimator, takeoff, the cube replanned, landing
def test_px4_flies_a_target_moved_mid_flight_without_a_jump_or_a_current_transient(tmp_path):
    from sitl_helpers import px4_or_skip
    from test_flightstack_follow import _publish_when

    from cosim.results import load_run as load_cosim
    from flightstack.record import read_flight
    from flightstack.report.hil import _sensor_origin, chatter, roughness, run_metrics

    binary = px4_or_skip(mount=True)
    out = tmp_path / "hil"
    out.mkdir()  # kept in the namespaces: the flight's zenoh socket is in it
    endpoint = f"unixsock-stream/{out / 'zenoh.sock'}"
    config = out / "follow.json5"
    config.write_text(json.dumps({"mode": "peer", "listen": {"endpoints": [endpoint]},
                                  "scouting": {"multicast": {"enabled": False},
                                               "gossip": {"enabled": False}}}))  # fmt: skip
    # the flight's session from the file alone; the co-simulation keeps its own default
    env = {k: v for k, v in os.environ.items() if not k.startswith("COSIM_ZENOH_")}
    cmd = [sys.executable, "-m", "flightstack.cli", "hil", "--isolate", "--px4", str(binary),
           "--sensors", "perfect", "--out", str(out), "--", "offboard", "--mission", "cube",
           "--scale", "0.15", "--setpoints", "pvay", "--no-zenoh", "--zenoh-config",
           str(config), "--follow", KEY]  # fmt: skip
    started = {}

    def ready():
        if (out / "flight" / "telemetry_pvay.csv").exists() and "t" not in started:
            started["t"] = time.monotonic()
        return "t" in started and time.monotonic() > started["t"] + PUBLISH_AFTER

    stop = threading.Event()
    pub = threading.Thread(target=_publish_when, args=(endpoint, KEY, json.dumps(TARGET), ready,
                                                       stop), daemon=True)  # fmt: skip
    pub.start()
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=900, env=env)
    finally:
        stop.set()
        pub.join(timeout=10)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    info = json.loads((out / "hil.json").read_text())
    assert info["cosim_exit_code"] == 130 and info["px4_exit_code"] == 0
    flight_dir = out / "flight"
    meta = read_flight(flight_dir)
    run = meta["runs"][0]
    # replanned once, at a tick well inside the run
    assert len(run["follow"]) == 1 and "refused" not in run["follow"][0], run.get("follow")
    k = run["follow"][0]["tick"]
    data = np.genfromtxt(flight_dir / "telemetry_pvay.csv", delimiter=",", names=True)
    assert 10 < k < len(data) - 10
    # no jump in anything commanded: the step into the replan's first tick is no larger than
    # the steps around it (the fake-autopilot test's check)
    for c in (f"sp_{c}" for c in NED_COLUMNS):
        step = np.abs(np.diff(data[c]))
        near = max(step[k - 3 : k - 1].max(), step[k : k + 2].max())
        assert step[k - 1] <= 2.0 * near + 1e-6, (c, step[k - 4 : k + 3])
    # the reference ends in the target, at rest
    last = data[-1]
    assert [last[f"{a}_ref"] for a in ("x", "y", "z", "psi")] == pytest.approx(
        [TARGET[a] for a in ("x", "y", "z", "psi")], abs=1e-6)  # fmt: skip
    assert [last["vx_ref"], last["vy_ref"], last["vz_ref"]] == pytest.approx([0, 0, 0], abs=1e-9)
    # the vehicle there: the co-simulation's truth at the end of the hold, against the
    # reference (perfect sensors: 0.037-0.039 m RMS over the whole cube, tests/test_hil_sitl.py)
    [metrics] = info["metrics"]["runs"]
    assert metrics["final_true"] < 0.1
    # the motors at the junction, on the co-simulation's clock (the report's own mapping of
    # the ticks to it)
    rec = load_cosim(out / "cosim")
    origin = _sensor_origin(rec.meta.get("components", {}))
    m, (_, _, _, _, t_sim) = run_metrics(rec, origin, flight_dir, meta, run, {})
    tj = float(t_sim[k])
    lo, hi = m.sim_window
    assert math.isfinite(tj) and lo + HANDOVER_WINDOW < tj < hi - HANDOVER_WINDOW
    at = roughness(rec, tj, tj + HANDOVER_WINDOW)
    assert chatter(at, m.steady) < CHATTER_BOUND, (at, m.steady)
    currents = junction_transient(rec, tj, lo + HANDOVER_WINDOW, hi)
    assert currents["windows"] >= 8  # the run's steady flight: most of PUBLISH_AFTER, the replan
    assert currents["ratio"] < TRANSIENT_BOUND, currents
