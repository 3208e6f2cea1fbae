"""The flight stack watches the vehicle it commands (issue 38), against the fake autopilot
(flightstack.testing.fakepilot), which behaves as PX4 does where it matters here: a ground
station switching it to Hold, a disarm in the air, the offboard-loss failsafe, its geofence.

- PX4 leaving offboard or disarming ends the flight at once with its own status and exit code;
  nothing is commanded over PX4's choice (no LAND, no setpoint after the stream stopped);
- the fence is centred on home, uploaded to PX4 (GF_*), checked before arming over every run
  and in flight; a breach ends the flight in one line;
- PX4's limits are read, checked with the margin and recorded; the stream has no gap between
  runs; the mission frame is anchored once the vehicle has settled, one frame for every run;
- "ned"/"enu" missions are flown from home; errors are measured on PX4's clock and the yaw
  against the truth's attitude.
"""

import dataclasses
import json
import math
import threading
import time

import numpy as np
import pytest
from test_flightstack_fake import ARM, LAND, free_udp_port, offboard_args

from flightstack.cli import main
from flightstack.exitcodes import (
    EXIT_FENCE,
    EXIT_PX4,
    EXIT_REFUSED,
    EXIT_REFUSED_IN_AIR,
)
from flightstack.mission.frames import LocalFrame
from flightstack.mission.missions import Mission
from flightstack.mission.safety import Fence, check_fence
from flightstack.mission.setpoints import tabulate
from flightstack.mission.tracking import ESTIMATE_COLUMNS, derived
from flightstack.testing.fakepilot import (
    PX4_MAIN_AUTO,
    PX4_MAIN_OFFBOARD,
    PX4_SUB_AUTO_LOITER,
    FakeAutopilot,
)


def short_mission(tmp_path, name="legs.toml", points="[[0, 0, 0, 0], [1.0, 0.5, 0.3, 0.4]]",
                  period=0.1):  # fmt: skip
    path = tmp_path / name
    path.write_text(f"waypoints = {points}\nperiod = {period}\n")
    return path


def when_offboard(fake, after_setpoints, action):
    """Run ``action()`` in a thread once the fake has had ``after_setpoints`` setpoints in
    offboard; the thread's time of the action is returned in the dict."""
    done = {}

    def go():
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            n = sum(1 for s in list(fake.setpoints) if s[0] >= fake.offboard_since)
            if fake.main_mode == PX4_MAIN_OFFBOARD and n >= after_setpoints:
                break
            time.sleep(0.005)
        done["t"] = time.monotonic()
        action()

    thread = threading.Thread(target=go, daemon=True)
    thread.start()
    done["thread"] = thread
    return done


def test_a_ground_station_switching_to_hold_ends_the_flight_as_interrupted_by_px4(tmp_path, capsys):
    mission = short_mission(tmp_path, period=0.3)
    port = free_udp_port()
    out = tmp_path / "out"
    with FakeAutopilot(port) as fake:
        hold = when_offboard(fake, 40, lambda: fake.set_mode(PX4_MAIN_AUTO, PX4_SUB_AUTO_LOITER))
        code = main(offboard_args(port, out, mission, "--no-zenoh", "--setpoints", "pva"))
        hold["thread"].join(5)
        after = [s for s in fake.setpoints if s[0] > hold["t"] + 1.0]
        commands, mode, armed = list(fake.commands), fake.mode, fake.armed
    assert code == EXIT_PX4
    err = capsys.readouterr().err
    assert "offboard stream: interrupted by PX4 (HOLD at t = " in err
    meta = json.loads((out / "flight.json").read_text())
    assert meta["status"].startswith("interrupted by PX4 (HOLD at t = ")
    # nothing over PX4's choice: no landing commanded, PX4 still holds, still armed; the
    # stream (and MAVSDK's own re-sending) stopped within PX4's heartbeat period + a tick
    assert LAND not in commands and armed and (mode >> 16) & 0xFF == PX4_MAIN_AUTO
    assert after == []
    assert json.loads((out / "summary.json").read_text())["status"] == meta["status"]


def test_the_offboard_loss_failsafe_disarming_in_the_air_is_px4s_choice(tmp_path):
    """Setpoints lost on the way for longer than COM_OF_LOSS_T: PX4's failsafe (here
    COM_OBL_RC_ACT = 7, disarm) takes over; the flight stack yields to the disarm, commands
    no landing, and its record says it."""
    mission = short_mission(tmp_path, period=0.4)
    port = free_udp_port()
    out = tmp_path / "out"
    with FakeAutopilot(port, params={"COM_OBL_RC_ACT": 7, "COM_OF_LOSS_T": 0.5}) as fake:
        lose = when_offboard(fake, 30, lambda: fake.drop_setpoints(1.0))
        code = main(offboard_args(port, out, mission, "--no-zenoh", "--setpoints", "pvay"))
        lose["thread"].join(5)
        failsafes = list(fake.failsafes)
        commands = list(fake.commands)
    assert code == EXIT_PX4
    assert failsafes and "offboard lost" in failsafes[0][1]
    meta = json.loads((out / "flight.json").read_text())
    assert meta["status"].startswith("interrupted by PX4 (disarmed at t = ")
    assert "Failsafe activated: offboard lost" in meta["status"]  # PX4's own words
    assert LAND not in commands
    # PX4's parameters were read and recorded
    assert meta["vehicle"]["COM_OF_LOSS_T"] == pytest.approx(0.5)
    assert meta["vehicle"]["COM_OBL_RC_ACT"] == 7


def test_the_fence_is_uploaded_checked_in_flight_and_restored(tmp_path):
    """A gust pushes the vehicle out of the fence: the flight stack's own check ends the
    flight (hold, land) in one line; PX4 had the fence (GF_*) while flying, its previous
    values are back after the landing."""
    mission = short_mission(tmp_path, period=0.3)
    port = free_udp_port()
    out = tmp_path / "out"
    uploaded = {}
    with FakeAutopilot(port) as fake:

        def gust():
            uploaded.update({k: fake.params[k] for k in ("GF_MAX_HOR_DIST", "GF_MAX_VER_DIST",
                                                         "GF_ACTION")})  # fmt: skip
            with fake._lock:
                fake.pos[1] += 6.0  # 6 m east, out of the 4 m fence

        push = when_offboard(fake, 30, gust)
        code = main(offboard_args(port, out, mission, "--no-zenoh", "--geofence", "4",
                                  "--fence-action", "none"))  # fmt: skip
        push["thread"].join(5)
        commands, armed = list(fake.commands), fake.armed
        after = {k: fake.params[k] for k in uploaded}
    assert code == EXIT_FENCE
    assert uploaded == {"GF_MAX_HOR_DIST": 4.0, "GF_MAX_VER_DIST": 50.0, "GF_ACTION": 0}
    assert after == {"GF_MAX_HOR_DIST": 0.0, "GF_MAX_VER_DIST": 0.0, "GF_ACTION": 2}
    status = json.loads((out / "flight.json").read_text())["status"]
    assert status.startswith("fence breached") and "from home (fence radius 4 m)" in status
    assert LAND in commands and not armed


def test_fence_over_every_run_in_the_home_frame_and_px4_limits_refuse_before_arming(
    tmp_path, capsys
):
    # the fence: a 3.2 m move does not fit a 4 m fence less its 1 m margin; nothing armed
    far = short_mission(tmp_path, "far.toml", "[[0, 0, 0, 0], [3.2, 0, 0, 0]]", period=0.3)
    port = free_udp_port()
    with FakeAutopilot(port) as fake:
        code = main(offboard_args(port, tmp_path / "a", far, "--no-zenoh", "--geofence", "4"))
        armed_commands = [c for c in fake.commands if c == ARM]
    assert code == EXIT_REFUSED and not armed_commands
    assert "from home: the fence radius 4 m less its 1 m margin is 3 m" in capsys.readouterr().err
    # PX4's own descent limit, read from the vehicle, with the margin
    down = short_mission(tmp_path, "down.toml", "[[0, 0, 0, 0], [0, 0, -1.0, 0]]", period=0.2)
    with FakeAutopilot(port, params={"MPC_Z_VEL_MAX_DN": 0.5}) as fake:
        code = main(offboard_args(port, tmp_path / "b", down, "--no-zenoh"))
        armed_commands = [c for c in fake.commands if c == ARM]
    assert code == EXIT_REFUSED and not armed_commands
    err = capsys.readouterr().err
    assert "exceeds 0.9 x MPC_Z_VEL_MAX_DN = 0.45 m/s (PX4's MPC_Z_VEL_MAX_DN is 0.5)" in err
    meta = json.loads((tmp_path / "b" / "flight.json").read_text())
    assert meta["status"].startswith("refused before arming")
    assert meta["vehicle"]["MPC_Z_VEL_MAX_DN"] == pytest.approx(0.5)


def test_a_vehicle_that_never_settles_is_refused_in_the_air_and_lands(tmp_path):
    mission = short_mission(tmp_path)
    port = free_udp_port()
    out = tmp_path / "out"
    with FakeAutopilot(port, settle_speed=0.5, settle_tau=100.0) as fake:
        code = main(offboard_args(port, out, mission, "--no-zenoh", "--anchor-timeout", "1.5"))
        commands, armed = list(fake.commands), fake.armed
    assert code == EXIT_REFUSED_IN_AIR
    status = json.loads((out / "flight.json").read_text())["status"]
    assert status.startswith("refused in the air") and "did not settle" in status
    assert ARM in commands and LAND in commands and not armed


@dataclasses.dataclass(frozen=True)
class FramedMission(Mission):
    """A Mission with its frame (the waypoint file's ``frame``) for these tests."""

    frame: str = "anchor"


def test_ned_mission_from_home_settled_anchor_one_frame_transits_px4_clock_true_yaw(tmp_path):
    """One flight: a "ned" mission (m from home, z down, PX4's yaw) that does not end where it
    starts, flown twice (pvay, pva). The vehicle drifts after its climb: the frame waits for
    it to settle; the first run starts with a transit from the take-off point, the second
    with one from the first's end; both runs in the one frame at home. The fake's estimate
    yaw is 0.1 rad off its true yaw: the yaw error against the truth says so."""
    from cosim.trajectory.multiaxis import point_to_point
    from flightstack.offboard.config import FlightConfig
    from flightstack.offboard.flight import fly
    from flightstack.record import FolderRecorder
    from flightstack.report.flight import report_folder

    start, end = (0.6, 0.0, -2.5, 0.3), (1.4, 0.8, -3.0, 0.8)  # north, east, down, yaw
    mission = FramedMission("ned legs", point_to_point(start, end, axes=("x", "y", "z", "psi"),
                                                       period=0.1), frame="ned")  # fmt: skip
    port = free_udp_port()
    out = tmp_path / "out"
    config = FlightConfig(connection=f"udpin://127.0.0.1:{port}", modes=("pvay", "pva"),
                          hold=0.3, prestream=0.4, estimator_window=0.5, link_timeout=3.0,
                          fence=Fence(radius=10.0), land_timeout=10.0)  # fmt: skip
    import asyncio

    class NotingRecorder(FolderRecorder):
        """Notes the monotonic time the anchor is recorded (just after it was taken)."""

        anchored_at = math.nan

        def annotate(self, **fields) -> None:
            if "anchor" in fields:
                self.anchored_at = time.monotonic()
            super().annotate(**fields)

    with FakeAutopilot(port, settle_speed=0.4, settle_tau=0.3, ground_truth=True,
                       yaw_bias=0.1) as fake:  # fmt: skip
        recorder = NotingRecorder(out)
        result = asyncio.run(fly(mission, config, recorder=recorder))
        recorder.finish("completed")
        report_folder(out, plots=False)
        home = list(fake.home)
        climb_done, modes = fake.climb_done_at, list(fake.modes)
        sp = np.array([s for s in fake.setpoints])
        # the true drift when the anchor was taken: the drift decays in wall time from the
        # climb's end, and the anchor may start waiting late under load, so its own wait is
        # no measure; the truth at the moment it anchored is
        drift_at_anchor = fake.drift_speed(recorder.anchored_at)
    meta = json.loads((out / "flight.json").read_text())
    # settled: anchored only once the drift had slowed below the bound
    anchor = meta["anchor"]
    assert anchor["frame"] == "ned" and anchor["mean_speed"] <= config.anchor_speed
    assert climb_done < recorder.anchored_at  # the drift had started: there was one to wait for
    assert drift_at_anchor <= config.anchor_speed
    # one frame for both runs: home, heading 0 (NED itself)
    frames = [r["frame"] for r in meta["runs"]]
    assert frames[0] == frames[1]
    assert frames[0]["north"] == pytest.approx(home[0]) and frames[0]["heading"] == 0.0
    # what PX4 was sent is the file's NED from home
    for run in result.runs:
        end = int(np.searchsorted(run.table.t, run.table.duration + 1e-9)) - 1
        first, last = run.table.ned[0], run.table.ned[end]
        assert first[:4] == pytest.approx([home[0] + 0.6, home[1], home[2] - 2.5, 0.3], abs=1e-6)
        assert last[:4] == pytest.approx([home[0] + 1.4, home[1] + 0.8, home[2] - 3.0, 0.8],
                                         abs=1e-6)  # fmt: skip
    # offboard entered once; transits flown before each run (the setpoints between the
    # take-off point / the first run's end and each run's start)
    # offboard entered once and never left until the landing (Hold, then Land)
    first = next(i for i, m in enumerate(modes) if (m >> 16) & 0xFF == PX4_MAIN_OFFBOARD)
    assert {(m >> 16) & 0xFF for m in modes[first:-2]} == {PX4_MAIN_OFFBOARD}
    assert [m >> 24 for m in modes[-2:]] == [PX4_SUB_AUTO_LOITER, 6]  # AUTO.LOITER, AUTO.LAND
    assert np.min(np.abs(sp[:, 2] - (home[0] + 1.0))) < 0.05  # halfway back, north 1.0
    assert sp[0, 0] > climb_done
    # no gap between runs longer than PX4's offboard-loss timeout
    assert 0 < meta["stream"]["longest_gap_s"] < meta["stream"]["com_of_loss_t"]
    # the yaw: small against the estimate, the fake's 0.1 rad bias against the truth; the
    # errors on PX4's clock: the stamps are known at (nearly) every tick
    summary = {r["label"]: r for r in json.loads((out / "summary.json").read_text())["runs"]}
    for label in ("pvay", "pva"):  # the estimator's own yaw error is the bias, in both
        assert summary[label]["yaw_estimate_error_rms_deg"] == pytest.approx(5.73, abs=0.5)
    r = summary["pvay"]  # with the yaw-rate feed-forward the estimate follows closely, so
    assert r["yaw_rms_deg"] < 1.5  # against the truth the error is the bias
    assert r["yaw_rms_true_deg"] == pytest.approx(math.degrees(0.1), abs=1.5)
    d = np.genfromtxt(out / "telemetry_pvay.csv", delimiter=",", names=True)
    sent = np.isfinite(d["send_time"])
    assert np.mean(np.isfinite(d["position_px4_age"][sent])) > 0.9


def test_errors_are_measured_at_px4s_stamp_not_at_arrival():
    """A vehicle exactly on a moving reference whose estimate arrives 0.05 s after PX4 stamped
    it: on PX4's clock the error is zero; timed by arrival it would be speed x 0.05 s."""
    traj_points = np.array([[0, 0, 0, 0], [2.0, 0, 0, 0]], dtype=float)
    from cosim.trajectory.multiaxis import point_to_point

    m = Mission("line", point_to_point(traj_points[0], traj_points[1],
                                       axes=("x", "y", "z", "psi"), period=0.2))  # fmt: skip
    frame = LocalFrame()
    table = tabulate(m, frame, 50.0, "pva")
    k = np.arange(len(table))
    send = table.t.copy()
    lag = 0.05
    est = np.full((len(k), len(ESTIMATE_COLUMNS)), np.nan)
    at = np.clip(table.t - lag, 0, None)
    d = m.derivatives(at)
    n, e, dn = frame.position_to_ned(d[0, 0], d[0, 1], d[0, 2])
    est[:, 0], est[:, 1], est[:, 2] = n, e, dn
    est[:, 8] = 0.0
    est[:, 9] = lag  # arrived 0.05 s after the stamp, read at the tick
    est[:, 13] = np.inf
    est[:, 14] = lag  # the stamp's age at the tick
    on_stamp = derived(frame, table.reference, est, 0.1, send_time=send, table_t=table.t,
                       table_reference=table.reference)  # fmt: skip
    est[:, 14] = np.nan  # stamp unknown: the tick's reference (arrival timing)
    on_arrival = derived(frame, table.reference, est, 0.1, send_time=send, table_t=table.t,
                         table_reference=table.reference)  # fmt: skip
    inside = table.t > lag
    speed = np.abs(table.reference[:, 4])
    assert np.nanmax(on_stamp["error_est"][inside]) < 2e-3  # linear interpolation at 50 Hz
    assert np.nanmax(on_arrival["error_est"]) == pytest.approx(lag * speed.max(), rel=0.05)


def test_check_fence_is_the_home_cylinder():
    from cosim.trajectory.multiaxis import point_to_point

    line = Mission("line", point_to_point((0, 0, 0, 0), (3.0, 4.0, 0.5, 0),
                                          axes=("x", "y", "z", "psi"), period=0.1))  # fmt: skip
    assert check_fence([line], Fence(radius=6.0, margin=1.0), 2.5) == []
    (why,) = check_fence([line], Fence(radius=5.5, margin=1.0), 2.5)
    assert "reaches 5 m from home" in why
    (why,) = check_fence([line], Fence(radius=10, max_altitude=3.5, margin=1.0), 2.5)
    assert "reaches 3 m above home" in why
    assert Fence(radius=4).breach(3.0, 3.0, 1.0).startswith("4.24 m from home")
    with pytest.raises(ValueError, match="fence action"):
        Fence(action="explode")
