"""End to end in PX4 SITL (SIH quadrotor): the scaled cube flown offboard, then landed.

Needs a PX4 px4_sitl_default build pointed to by PX4_SITL_BIN and the right to create a
network namespace (PX4 binds 0.0.0.0; it runs where only loopback exists). Checks the errors
against PX4's estimate and against SIH's true position, and that PX4's console output and
flight log are kept in the run folder. Takes ~2 minutes:
``PX4_SITL_BIN=.../bin/px4 pytest --run-slow -m sitl``.
"""

import json
import subprocess
import sys

import pytest
from sitl_helpers import px4_or_skip


@pytest.mark.sitl
@pytest.mark.slow  # about 110 s: PX4 start, takeoff, the 34 s cube, landing
def test_scaled_cube_in_px4_sitl(tmp_path):
    binary = px4_or_skip(mount=False)
    out = tmp_path / "cube"
    cmd = [
        sys.executable,
        "-m",
        "flightstack.cli",
        "sitl",
        "--isolate",
        "--px4",
        str(binary),
        "--",
        "offboard",
        "--mission",
        "cube",
        "--scale",
        "0.1",
        "--rate",
        "50",
        "--setpoints",
        "pvay",
        "--hold",
        "5",
        "--out",
        str(out),
        "--no-zenoh",
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=420)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    assert "PX4 SITL stopped" in proc.stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "completed"
    assert json.loads((out / "flight.json").read_text())["status"] == "completed"
    run = summary["runs"][0]
    # bounds about 2x what this test measured on this machine (PX4 1.15.2: RMS 0.59 m and final
    # 0.52 m against the estimate, 1.11 m against the truth, the estimate 0.67 m off the truth,
    # yaw 2.2 deg RMS, no tick skipped or stale; the final-error bound was 0.6 m, 1.15x that);
    # the error against the truth is mostly SIH's drifting height estimate, which varies from
    # flight to flight (0.88-1.15 m on the 0.15 cube, docs/flightstack.md)
    # against PX4's estimate: a 6.4 m cube at 0.8 m/s per axis, SIH's drag and sensor noise
    assert run["rms_error_est"] < 1.2
    assert run["final_error_est"] < 1.0
    assert run["missed_ticks"] < 0.05 * run["ticks_sent"]
    assert run["stale_ticks"] < 0.02 * run["ticks_sent"]
    # against the simulator's true position: PX4 streams its ground truth when asked, at
    # (nearly) every tick of the mission; the estimate is off the truth by SIH's sensor noise
    mission_ticks = summary["peaks"]["duration"] * 50
    assert run["truth_ticks"] > 0.9 * mission_ticks
    assert run["rms_error_true"] < 2.0
    assert 0.0 < run["rms_estimate_error"] < 1.3
    # with the yaw-rate feed-forward the yaw follows the turns closely (without it, PX4's yaw
    # P loop lags them by about 11-12 deg RMS)
    assert run["yaw_rms_deg"] < 4.5
    assert (out / "tracking_pvay.png").stat().st_size > 0
    # PX4's console output and its flight log are kept in the run folder
    assert "Ready for takeoff" in (out / "px4" / "px4.log").read_text()
    ulgs = list((out / "px4" / "log").rglob("*.ulg"))
    assert ulgs and ulgs[0].read_bytes()[:4] == b"ULog"


@pytest.mark.sitl
@pytest.mark.slow  # about 90 s: PX4 start, takeoff, a few seconds offboard
def test_a_second_mavlink_client_switching_px4_to_hold_is_yielded_to(tmp_path):
    """A second ground station commands Hold while the flight streams offboard: PX4 takes it
    (COMMAND_ACK accepted, AUTO.LOITER); the flight stops its stream at once, commands
    nothing over it (no landing), and ends 'interrupted by PX4 (HOLD at t = ...)', exit 6.
    PX4 and both clients run in one loopback-only network namespace."""
    import os
    import pathlib

    from flightstack.exitcodes import EXIT_PX4

    binary = px4_or_skip(mount=False)
    out = tmp_path / "hold"
    helper = pathlib.Path(__file__).with_name("sitl_helpers.py")
    cmd = ["unshare", "-n", sys.executable, str(helper), str(out), str(binary), "--",
           "offboard", "--mission", "cube", "--scale", "0.1", "--setpoints", "pvay",
           "--out", str(out), "--no-zenoh"]  # fmt: skip
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(helper.parent),
                                                         os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=420, env=env)
    answer = json.loads((out / "hold.json").read_text())
    assert answer.get("ack") == 0, answer  # MAV_RESULT_ACCEPTED
    assert answer["mode"] == [4, 3]  # AUTO.LOITER: PX4 holds
    assert proc.returncode == EXIT_PX4, proc.stderr[-3000:]
    status = json.loads((out / "flight.json").read_text())["status"]
    assert status.startswith("interrupted by PX4 (HOLD at t = ")
    # nothing commanded after: the flight stack never told PX4 to land (it logs each landing
    # it commands: "landing", "landing after the failure")
    assert " landing" not in proc.stderr
