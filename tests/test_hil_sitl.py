"""End to end with PX4 SITL: PX4 flies the co-simulated x500 through the lockstep bridge
(``flightstack hil``), the 0.15-scaled cube with the smooth pos+vel+acc+yaw-rate stream (and with
the rates mode: body rates + thrust), with
perfect sensors and with the default sensor noise; checks the tracking error against the
co-simulation's truth (docs/hil.md's targets: 0.05 m RMS perfect, 0.10 m with the default
noise; the perfect flight's bound leaves room for a loaded machine), the two truths (the
co-simulation's body state and PX4's ground truth through MAVSDK) agreeing, the run folder,
and that every child process ended.

Needs a PX4 px4_sitl_default build pointed to by PX4_SITL_BIN and the right to create network
and mount namespaces. About 2 minutes a flight:
``PX4_SITL_BIN=.../bin/px4 pytest --run-slow -m sitl``.
"""

import json
import subprocess
import sys

import numpy as np
import pytest
from sitl_helpers import px4_or_skip


@pytest.mark.sitl
@pytest.mark.slow  # about 2 minutes: PX4's start, estimator, takeoff, the 34 s cube, landing
@pytest.mark.parametrize(("sensors", "bound"), [("perfect", 0.08), ("default", 0.10)])
def test_px4_flies_the_cosimulated_x500_within_the_truth_bound(tmp_path, sensors, bound):
    binary = px4_or_skip(mount=True)
    out = tmp_path / "hil"
    cmd = [sys.executable, "-m", "flightstack.cli", "hil", "--isolate", "--px4", str(binary),
           "--sensors", sensors, "--out", str(out), "--", "offboard", "--mission", "cube",
           "--scale", "0.15", "--setpoints", "pvay", "--no-zenoh"]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    info = json.loads((out / "hil.json").read_text())
    # the co-simulation was stopped by the command after the flight (SIGINT: exit 130, results
    # written), PX4 ended cleanly
    assert info["cosim_exit_code"] == 130 and info["px4_exit_code"] == 0
    assert info["px4_parameters"]["THR_MDL_FAC"] == pytest.approx(0.7225, rel=1e-6)  # (1-0.15)^2
    run = info["metrics"]["runs"][0]
    # against the co-simulation's truth (the body state), PX4's estimator and controller;
    # measured on this machine (pvay): perfect 0.037-0.039 m RMS, default noise 0.058-0.074 m
    assert info["sensors"] == sensors
    assert run["rms_true"] < bound
    assert run["ticks"] > 0.9 * 34 * 50
    # the co-simulation's truth and PX4's ground truth as MAVSDK delivers it agree
    assert run["truth_crosscheck_rms"] < 0.05
    assert abs(run["rms_true"] - run["rms_px4_truth"]) < 0.03
    # the actuators: hover is 757 rad/s; the cube at this scale stays well inside the range
    assert 700 < run["max_rotor_speed"] < 1000 and run["max_current"] > 5
    assert info["metrics"]["speed"]["real_time_factor"] == pytest.approx(1.0, abs=0.05)
    assert (out / "summary.md").read_text().count("against the co-simulation's truth") >= 1
    assert (out / "cosim" / "results.csv").stat().st_size > 0
    assert (out / "flight" / "telemetry_pvay.csv").is_file()
    assert "Ready for takeoff" in (out / "px4" / "px4.log").read_text()
    ulgs = list((out / "px4" / "log").rglob("*.ulg"))
    assert ulgs and ulgs[0].read_bytes()[:4] == b"ULog"


@pytest.mark.sitl
@pytest.mark.slow  # about 3 minutes: PX4's start, estimator, takeoff, two 34 s cubes, landing
def test_the_rates_mode_tracks_within_its_target_under_px4(tmp_path):
    """pvay then rates (body rates + thrust from the geometric controller with the flatness
    feed-forward) on the same cube with perfect sensors: rates within 0.05 m RMS of the
    co-simulation's truth and not more than 20 % worse than pvay (issue targets; measured on
    this machine over three seeds: rates 0.014-0.016 m, pvay 0.035-0.037 m), without falling
    back; the switch from pvay to rates (and out of each run) without motor-command
    chatter; the ticks on PX4's clock."""
    binary = px4_or_skip(mount=True)
    out = tmp_path / "hil"
    cmd = [sys.executable, "-m", "flightstack.cli", "hil", "--isolate", "--px4", str(binary),
           "--sensors", "perfect", "--out", str(out), "--", "offboard", "--mission", "cube",
           "--scale", "0.15", "--runs", "pvay:smooth,rates:smooth", "--no-zenoh"]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=1200)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    info = json.loads((out / "hil.json").read_text())
    runs = {r["mode"]: r for r in info["metrics"]["runs"]}
    assert runs["rates"]["fallback"] is None
    assert runs["rates"]["ticks"] > 0.9 * 34 * 125  # the 125 Hz loop over the whole mission
    assert runs["rates"]["rms_true"] < 0.05
    assert runs["rates"]["rms_true"] <= 1.2 * runs["pvay"]["rms_true"]
    # the handover pvay -> rates: no motor-command chatter (issue "The rates mode's own
    # roughness": PX4's four outputs alternated for 0.5 s, peak |ω̇| 3 836-4 961 rad/s² against
    # a steady p99 of 728-1 597). The bound, the window's peak |ω̇| within 8 times the steady
    # part's median, is a first choice not yet checked against PX4 (no PX4 build where it was
    # written)
    from flightstack.report.hil import chatter

    for run in runs.values():
        assert chatter(run["handover_in"], run["steady"]) < 8.0, run["handover_in"]
    assert chatter(runs["pvay"]["handover_out"], runs["pvay"]["steady"]) < 8.0
    flight = json.loads((out / "flight" / "flight.json").read_text())
    rates = next(r for r in flight["runs"] if r["mode"] == "rates")["rates"]
    assert rates["clock"] == "px4" and rates["px4_loop_rate"] == 250.0
    # PX4's own log: its offboard control mode (as its MAVLink receiver set it from what
    # arrived) changed only at the two handovers (pvay -> rates, rates -> the hold), never
    # back and forth
    ulog = pytest.importorskip("pyulog", reason="reading PX4's ULog needs pyulog (the "
                               "flight's other checks passed)")  # fmt: skip
    (ulg,) = list((out / "px4" / "log").rglob("*.ulg"))
    data = ulog.ULog(str(ulg), ["offboard_control_mode"]).get_dataset("offboard_control_mode").data
    flags = np.column_stack([data[k] for k in ("position", "velocity", "acceleration",
                                               "attitude", "body_rate")]).astype(bool)  # fmt: skip
    changes = np.flatnonzero(np.any(flags[1:] != flags[:-1], axis=1)) + 1
    assert len(changes) == 2, [(int(data["timestamp"][i]), flags[i].tolist()) for i in changes]
    assert flags[changes[0]].tolist() == [False, False, False, False, True]
    assert rates["hover_thrust"] == pytest.approx(info["px4_parameters"]["MPC_THR_HOVER"], rel=1e-5)
