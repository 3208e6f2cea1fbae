"""The adapter against a MAVLink peer we control (flightstack.testing.fakepilot) on a loopback port.

Covers the whole flow through the CLI (outputs, frames, sampling rate, setpoint type masks,
zenoh publishing), the refusals before arming and the error paths (no vehicle, arming denied,
offboard denied, no local position, link loss).

What these tests say about tracking quality ("pva beats p", "the yaw-rate feed-forward removes
the yaw lag", "rates tracks within ...") holds for the fake autopilot's simple vehicle (a PD
point mass with a first-order yaw loop, an ideal rate loop): their names say so. Against PX4
they are measured by the SITL tests (tests/test_flightstack_sitl.py, tests/test_hil_sitl.py)
and in docs/flightstack.md and docs/hil.md.
"""

import csv
import json
import math
import os
import socket
import threading
import time

import numpy as np
import pytest

from flightstack.cli import main
from flightstack.exitcodes import EXIT_FLIGHT, EXIT_LINK, EXIT_OK, EXIT_REFUSED
from flightstack.testing.fakepilot import (
    IGNORE_ACCELERATION,
    IGNORE_VELOCITY,
    IGNORE_YAW_RATE,
    PX4_MAIN_OFFBOARD,
    FakeAutopilot,
)

ARM = 400  # MAV_CMD_COMPONENT_ARM_DISARM
LAND = 21  # MAV_CMD_NAV_LAND


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def waypoints(tmp_path):
    path = tmp_path / "square.toml"
    path.write_text(
        "waypoints = [[0, 0, 0, 0], [1.2, 0.6, 0.5, 1.0], [0, 0, 0, 0]]\nperiod = 0.1\n"
    )
    return path


def offboard_args(port, out, mission, *extra):
    return [
        "offboard",
        "--mission",
        str(mission),
        "--connection",
        f"udpin://127.0.0.1:{port}",
        "--out",
        str(out),
        "--hold",
        "0.5",
        "--prestream",
        "0.4",
        # generous bounds: a loaded machine can starve this process for a while (the tests
        # of the failures these bound set their own)
        "--connect-timeout",
        "30",
        "--ready-timeout",
        "30",
        "--link-timeout",
        "3.0",
        "--estimator-window",
        "0.5",
        "--anchor-window",  # the fake stops dead after its climb
        "0.3",
        *extra,
    ]


def test_full_flight_two_modes_frames_rate_and_zenoh_and_pva_beats_p_on_the_fake(
    tmp_path, waypoints, monkeypatch
):
    """The whole flow with pva then p; that pva tracks better than p is shown here on the fake
    autopilot's PD point mass only (PX4: docs/flightstack.md's SITL measurements)."""
    from cosim.bus import BusConfig, decode_sample, free_port, open_session

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    monkeypatch.setenv("COSIM_ZENOH_LISTEN", endpoint)
    monkeypatch.setenv("COSIM_ZENOH_CONNECT", "")
    monkeypatch.setenv("COSIM_ZENOH_MODE", "peer")
    received: dict[str, list] = {}
    lock = threading.Lock()

    port = free_udp_port()
    out = tmp_path / "out"
    yaw0 = 0.6
    with FakeAutopilot(port, start_yaw=yaw0) as fake:
        # the subscriber connects to the flight stack's session once it listens
        holder = {}

        def subscribe_when_listening():
            deadline = time.monotonic() + 20
            while time.monotonic() < deadline and "session" not in holder:
                try:
                    s = open_session(BusConfig(connect=(endpoint,)))
                except Exception:  # noqa: BLE001 - not listening yet
                    time.sleep(0.2)
                    continue

                def on_sample(sample):
                    with lock:
                        received.setdefault(str(sample.key_expr), []).append(
                            decode_sample(bytes(sample.payload.to_bytes()))
                        )

                holder["sub"] = s.declare_subscriber("flightstack/fake/**", on_sample)
                holder["session"] = s

        sub_thread = threading.Thread(target=subscribe_when_listening, daemon=True)
        sub_thread.start()
        code = main(
            offboard_args(port, out, waypoints, "--setpoints", "pva,p", "--vehicle", "fake")
        )
        setpoints = np.array([s[1:] for s in fake.setpoints])
        masks = setpoints[:, 0].astype(int)
        commands = list(fake.commands)
        disarmed = not fake.armed
    sub_thread.join(timeout=5)
    if "session" in holder:
        holder["session"].close()

    assert code == EXIT_OK
    assert ARM in commands and LAND in commands and disarmed
    for name in (
        "summary.md",
        "summary.json",
        "telemetry_pva.csv",
        "telemetry_p.csv",
        "tracking_pva.png",
        "tracking_p.png",
    ):
        assert (out / name).stat().st_size > 0
    summary = json.loads((out / "summary.json").read_text())
    runs = {r["mode"]: r for r in summary["runs"]}
    # the feed-forward stream tracks the same path much better than position setpoints alone
    # (by the median error over the mission: the stalls of a loaded machine move the RMS)
    median = {}
    for mode in ("pva", "p"):
        d = np.genfromtxt(out / f"telemetry_{mode}.csv", delimiter=",", names=True)
        median[mode] = np.nanmedian(d["error_est"][d["t"] <= summary["peaks"]["duration"]])
    assert median["pva"] < 0.5 * median["p"]  # on the fake: its PD point mass lags without ff
    assert runs["pva"]["final_error_est"] < 0.05 and runs["pva"]["settle_time"] is not None
    for r in runs.values():
        # every tick of the grid is either sent or counted as skipped (how many are skipped
        # depends on how loaded the machine is)
        assert r["ticks_sent"] + r["missed_ticks"] == r["ticks_planned"] == r["ticks_recorded"]
        assert r["ticks_sent"] > 0.25 * r["ticks_planned"]
    assert "| position only |" in (out / "summary.md").read_text()

    # sampling: the stream is on the 50 Hz grid of the trajectory, sent at ~50 Hz
    data = np.genfromtxt(out / "telemetry_pva.csv", delimiter=",", names=True)
    assert np.allclose(np.diff(data["t"]), 0.02)
    sent = data["send_time"][np.isfinite(data["send_time"])]
    assert np.median(np.diff(sent)) == pytest.approx(0.02, rel=0.1)

    # frames: what the vehicle received is the trajectory rotated into NED at the anchor;
    # the anchor keeps the vehicle's yaw, so mission +x points along the start yaw
    pva = setpoints[(masks & IGNORE_ACCELERATION) == 0]
    assert len(pva) > 0.8 * len(data)
    far = np.argmax(np.hypot(pva[:, 1] - pva[0, 1], pva[:, 2] - pva[0, 2]))
    dn, de, dd = pva[far, 1:4] - pva[0, 1:4]
    c, s = math.cos(yaw0), math.sin(yaw0)
    assert dn == pytest.approx(c * 1.2 + s * 0.6, abs=0.02)
    assert de == pytest.approx(s * 1.2 - c * 0.6, abs=0.02)
    assert dd == pytest.approx(-0.5, abs=0.02)
    assert pva[far, 10] == pytest.approx(yaw0 - 1.0, abs=0.02)  # PX4 yaw = heading - psi
    assert pva[0, 10] == pytest.approx(yaw0, abs=1e-3)  # no yaw jump at the start
    # position-only setpoints tell the vehicle to ignore velocity and acceleration
    pos_only = setpoints[(masks & IGNORE_VELOCITY) != 0]
    assert len(pos_only) > 0.5 * len(data)

    # zenoh: reference and estimate arrived under flightstack/fake/<signal>
    with lock:
        assert {
            "flightstack/fake/x_ref",
            "flightstack/fake/z",
            "flightstack/fake/error_est",
        } <= set(received)
        z_ref = np.array([v for _, v in received["flightstack/fake/z_ref"]])
    assert z_ref.max() == pytest.approx(0.5, abs=0.01) and z_ref.min() == pytest.approx(0, abs=0.01)


def test_unsafe_mission_is_refused_before_arming(tmp_path, capsys):
    port = free_udp_port()
    with FakeAutopilot(port) as fake:
        code = main(offboard_args(port, tmp_path, "cube", "--scale", "1", "--no-zenoh"))
        commands = list(fake.commands)
    assert code == EXIT_REFUSED
    assert "refused before arming" in capsys.readouterr().err
    assert ARM not in commands


def test_no_vehicle_times_out_clearly(tmp_path, capsys, waypoints):
    port = free_udp_port()
    args = offboard_args(port, tmp_path, waypoints, "--no-zenoh")
    args[args.index("--connect-timeout") + 1] = "1"
    t0 = time.monotonic()
    assert main(args) == EXIT_FLIGHT
    assert time.monotonic() - t0 < 10
    assert "no autopilot heard" in capsys.readouterr().err


def test_bad_connection_url(tmp_path, capsys, waypoints):
    args = offboard_args(0, tmp_path, waypoints, "--no-zenoh")
    args[args.index("--connection") + 1] = "bogus://nowhere"
    assert main(args) == EXIT_FLIGHT
    assert "connect: cannot open" in capsys.readouterr().err


def test_arming_denied(tmp_path, capsys, waypoints):
    port = free_udp_port()
    with FakeAutopilot(port, deny_arm=True):
        code = main(offboard_args(port, tmp_path, waypoints, "--no-zenoh"))
    assert code == EXIT_FLIGHT
    err = capsys.readouterr().err
    assert "arm:" in err and "DENIED" in err


def test_no_local_position_is_not_armed(tmp_path, capsys, waypoints):
    port = free_udp_port()
    with FakeAutopilot(port, no_local_position=True) as fake:
        args = offboard_args(port, tmp_path, waypoints, "--no-zenoh")
        args[args.index("--ready-timeout") + 1] = "2"
        code = main(args)
        commands = list(fake.commands)
    assert code == EXIT_FLIGHT
    assert "wait for vehicle" in capsys.readouterr().err and ARM not in commands


def test_offboard_denied_lands_the_vehicle(tmp_path, capsys, waypoints):
    port = free_udp_port()
    with FakeAutopilot(port, deny_offboard=True) as fake:
        code = main(offboard_args(port, tmp_path, waypoints, "--no-zenoh"))
        commands, armed = list(fake.commands), fake.armed
    assert code == EXIT_FLIGHT
    assert "offboard start" in capsys.readouterr().err
    assert LAND in commands and not armed


def _cut_link_in_offboard(fake, after_setpoints: int = 25) -> threading.Thread:
    """Make the fake go silent once it has received ``after_setpoints`` offboard setpoints."""

    def cut():
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            n = sum(1 for s in list(fake.setpoints) if s[0] >= fake.offboard_since)
            if n >= after_setpoints:
                break
            time.sleep(0.01)
        fake.go_silent()

    thread = threading.Thread(target=cut, daemon=True)
    thread.start()
    return thread


def test_link_loss_stops_the_stream_and_stale_ticks_are_not_tracking(tmp_path, capsys, waypoints):
    port = free_udp_port()
    out = tmp_path / "out"
    with FakeAutopilot(port) as fake:
        cutter = _cut_link_in_offboard(fake)
        t0 = time.monotonic()
        code = main(offboard_args(port, out, waypoints, "--no-zenoh", "--link-timeout", "1.0"))
        elapsed = time.monotonic() - t0
        cutter.join()
        n_at_exit = len(fake.setpoints)
    assert code == EXIT_LINK
    err = capsys.readouterr().err
    assert "link lost" in err and "no local position" in err
    assert elapsed < 20
    # the partial record shows the stream stopped about link_timeout after the cut
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"].startswith("link lost")
    assert summary["runs"][0]["ticks_sent"] < 0.5 * summary["peaks"]["duration"] * 50 + 60
    assert n_at_exit == len(fake.setpoints)
    # the ticks flown on an ageing estimate after the cut are recorded, not counted
    data = np.genfromtxt(out / "telemetry_pvay.csv", delimiter=",", names=True)
    sent = np.isfinite(data["send_time"])
    stale = data["stale"] == 1
    # the stream went on for about link_timeout (1 s) after the cut on an ageing estimate
    assert stale.sum() >= 10
    assert np.all(data["position_age"][stale] > 0.1)
    assert np.all(np.isnan(data["error_est"][stale]))
    assert np.all(np.isfinite(data["error_est"][sent & ~stale]))
    # the stream ended on stale ticks (the last ~link_timeout of it)
    assert np.all(stale[sent][-10:])
    fresh_idx = np.flatnonzero(sent & ~stale)
    run = json.loads((out / "summary.json").read_text())["runs"][0]
    assert run["stale_ticks"] == stale.sum()
    assert run["final_time_est"] == pytest.approx(data["t"][fresh_idx[-1]])
    assert run["final_error_est"] == pytest.approx(data["error_est"][fresh_idx[-1]], rel=1e-6)
    assert "(t = " in (out / "summary.md").read_text()


def test_ctrl_c_stops_offboard_and_lands(tmp_path, waypoints):
    import signal
    import subprocess
    import sys

    port = free_udp_port()
    with FakeAutopilot(port) as fake:
        args = offboard_args(port, tmp_path / "out", waypoints, "--no-zenoh", "--hold", "20")
        proc = subprocess.Popen(
            [sys.executable, "-m", "flightstack.cli", *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        try:
            deadline = time.monotonic() + 30
            while fake.main_mode != PX4_MAIN_OFFBOARD and time.monotonic() < deadline:
                time.sleep(0.05)
            assert fake.main_mode == PX4_MAIN_OFFBOARD
            time.sleep(0.5)
            proc.send_signal(signal.SIGINT)
            _, err = proc.communicate(timeout=30)
        finally:
            if proc.poll() is None:
                proc.kill()
        commands, armed = list(fake.commands), fake.armed
    assert proc.returncode == 130, err
    assert "interrupted" in err
    assert LAND in commands and not armed


def test_yaw_rate_feed_forward_through_raw_mavlink_removes_the_fakes_yaw_lag(tmp_path):
    """pva through MAVSDK's offboard plugin, then pvay as raw SET_POSITION_TARGET_LOCAL_NED.
    That the feed-forward removes the yaw lag is shown on the fake autopilot's first-order yaw
    loop only; in PX4 SITL tests/test_flightstack_sitl.py checks the yaw error of pvay."""
    mission = tmp_path / "turn.toml"
    mission.write_text(
        "waypoints = [[0, 0, 0, 0], [0.6, 0.3, 0.3, 1.2], [0, 0, 0, 0]]\nperiod = 0.15\n"
    )
    port = free_udp_port()
    out = tmp_path / "out"
    yaw0 = -0.4
    with FakeAutopilot(port, start_yaw=yaw0, kyaw=4.0) as fake:
        code = main(offboard_args(port, out, mission, "--setpoints", "pva,pvay"))
        setpoints = np.array([s for s in fake.setpoints])
        modes = list(fake.modes)
    assert code == EXIT_OK
    masks = setpoints[:, 1].astype(int)
    # MAVSDK's pos+vel+acc call carries the yaw but tells PX4 to ignore the yaw rate
    assert set(masks) == {IGNORE_YAW_RATE, 0}
    raw = np.flatnonzero(masks == 0)
    assert len(raw) > 100
    # the plugin's own re-sending stopped before the raw stream began: nothing interleaved
    assert np.all(masks[raw[0] : raw[-1] + 1] == 0)
    # offboard entered once: the stream is handed from the plugin to raw MAVLink without
    # leaving offboard (the plugin destroyed, its re-sending ended) and without a gap PX4's
    # offboard-loss timeout (COM_OF_LOSS_T, 1 s) could see
    offboard = [i for i, m in enumerate(modes) if (m >> 16) & 0xFF == PX4_MAIN_OFFBOARD]
    assert len(offboard) == 1
    handover = setpoints[raw[0], 0] - setpoints[raw[0] - 1, 0]
    assert handover < 0.5
    stream = json.loads((out / "flight.json").read_text())["stream"]
    assert 0 < stream["longest_gap_s"] < 0.5 and stream["within_com_of_loss_t"] is True

    # NED yaw rate: the derivative of the NED yaw sent alongside (PX4 yaw clockwise about down),
    # checked on the stream's own time grid (the messages as received may be dropped/jittered)
    yaw, yaw_rate = np.unwrap(setpoints[raw, 11]), setpoints[raw, 12]
    assert np.abs(yaw_rate).max() > 0.3
    grid = np.genfromtxt(out / "telemetry_pvay.csv", delimiter=",", names=True)
    ok = np.isfinite(grid["sp_yaw"]) & np.isfinite(grid["sp_yaw_rate"])
    t_grid, yaw_grid = grid["t"][ok], np.unwrap(grid["sp_yaw"][ok])
    rate_grid = grid["sp_yaw_rate"][ok]
    numeric = np.gradient(yaw_grid, t_grid)
    scale = np.abs(rate_grid).max()
    assert np.abs(numeric - rate_grid)[2:-2].max() < 0.05 * scale
    assert yaw_rate[np.argmin(yaw - yaw[0])] == pytest.approx(0.0, abs=0.1)  # turning point
    # psi grows first (0 -> 1.2), so PX4's yaw falls first: negative rate before the turn
    assert yaw_rate[: np.argmin(yaw)].mean() < 0

    # the feed-forward removes the lag of the fake's yaw loop (r / kyaw without it)
    summary = json.loads((out / "summary.json").read_text())
    runs = {r["mode"]: r for r in summary["runs"]}
    assert runs["pva"]["yaw_rms_deg"] > 3.0
    assert runs["pvay"]["yaw_rms_deg"] < 0.4 * runs["pva"]["yaw_rms_deg"]
    # position tracking is the same feed-forward in both; compared by the median error, which
    # the stalls of a loaded machine (skipped ticks: the fake holds a setpoint) do not decide
    median = {}
    for mode in ("pva", "pvay"):
        d = np.genfromtxt(out / f"telemetry_{mode}.csv", delimiter=",", names=True)
        median[mode] = np.nanmedian(d["error_est"][d["t"] <= summary["peaks"]["duration"]])
    assert median["pvay"] < 1.5 * median["pva"] + 0.01
    data = np.genfromtxt(out / "telemetry_pvay.csv", delimiter=",", names=True)
    assert np.abs(data["sp_yaw_rate"]).max() > 0.3


def test_truth_and_estimate_are_told_apart_and_the_record_exists_before_the_first_setpoint(
    tmp_path, waypoints
):
    """The fake's estimate is off its true position by a known bias and PX4-like it flies on
    the estimate: the error against the estimate stays small, the one against the truth is
    the bias, and the estimate's own error is measured as the bias."""
    port = free_udp_port()
    out = tmp_path / "out"
    bias = (0.3, -0.4, 0.0)  # NED, m: |bias| = 0.5 m
    seen_at_first_setpoint = {}

    def first_setpoint(_msg):
        meta = json.loads((out / "flight.json").read_text())
        seen_at_first_setpoint.update(
            status=meta["status"], csv=(out / "telemetry_pvay.csv").is_file()
        )

    with FakeAutopilot(
        port,
        ground_truth=True,
        estimate_bias=bias,
        accuracy_initial=5.0,
        accuracy_final=0.5,
        accuracy_tau=0.5,
        on_first_setpoint=first_setpoint,
    ) as fake:
        args = offboard_args(port, out, waypoints, "--no-zenoh")
        args[args.index("--ready-timeout") + 1] = "60"  # the fake's estimator decides when
        code = main(args)
        arm_accuracy = fake.arm_accuracy
    assert code == EXIT_OK
    assert seen_at_first_setpoint == {"status": "running", "csv": True}
    # armed only once the estimator's reported accuracy had stopped improving (5 m -> 0.5 m)
    assert arm_accuracy < 0.55
    run = json.loads((out / "summary.json").read_text())["runs"][0]
    assert run["truth_ticks"] > 0
    assert run["rms_estimate_error"] == pytest.approx(0.5, abs=0.03)
    md = (out / "summary.md").read_text()
    assert "against PX4's estimate" in md and "against the simulator's true position" in md
    assert json.loads((out / "flight.json").read_text())["status"] == "completed"
    d = np.genfromtxt(out / "telemetry_pvay.csv", delimiter=",", names=True)
    ok = np.isfinite(d["error_true"]) & np.isfinite(d["error_est"])
    assert ok.sum() > 0.9 * np.isfinite(d["send_time"]).sum()  # truth at almost every tick
    # medians: a loaded machine's stalls (skipped ticks) move the RMS, not the typical tick
    assert np.median(d["error_est"][ok]) < 0.05
    assert np.median(d["error_true"][ok]) == pytest.approx(0.5, abs=0.05)
    # tick by tick, the truth sits -bias off the estimate (bias rotated into the mission frame)
    frame = json.loads((out / "flight.json").read_text())["runs"][0]["frame"]
    h = frame["heading"]
    bx = math.cos(h) * bias[0] + math.sin(h) * bias[1]
    by = math.sin(h) * bias[0] - math.cos(h) * bias[1]
    offset = np.column_stack(
        [d["x_true"] - d["x_est"], d["y_true"] - d["y_est"], d["z_true"] - d["z_est"]]
    )[ok]
    assert np.median(offset, axis=0) == pytest.approx([-bx, -by, bias[2]], abs=0.02)
    assert np.mean(np.abs(d["estimate_error"][ok] - 0.5) < 0.06) > 0.95


def test_sigkill_leaves_a_readable_prefix_and_the_report_says_incomplete(tmp_path, waypoints):
    """SIGKILL mid-flight: the rows on disk are a valid prefix of the stream (what the vehicle
    received, tick by tick), at most the flush bound behind, and the report reads them."""
    import signal
    import subprocess
    import sys

    from flightstack.record import FLUSH_INTERVAL, read_rows

    port = free_udp_port()
    out = tmp_path / "out"
    csv = out / "telemetry_pvay.csv"
    log = tmp_path / "stderr.txt"

    def rows_on_disk() -> int:
        try:
            return max(csv.read_bytes().count(b"\n") - 1, 0)
        except FileNotFoundError:
            return 0

    with FakeAutopilot(port) as fake, open(log, "w") as err:
        args = offboard_args(port, out, waypoints, "--no-zenoh", "--hold", "60")
        # a killed process removes nothing: what MAVSDK puts in its temporary folder stays
        # in this test's own folder
        child_tmp = tmp_path / "tmp"
        child_tmp.mkdir()
        proc = subprocess.Popen(
            [sys.executable, "-m", "flightstack.cli", *args],
            stdout=subprocess.DEVNULL,
            stderr=err,
            env={**os.environ, "TMPDIR": str(child_tmp)},
        )
        try:
            deadline = time.monotonic() + 90
            while rows_on_disk() < 150:  # observable progress: 3 s of the stream on disk
                assert proc.poll() is None, log.read_text()
                assert time.monotonic() < deadline, "the stream never reached 150 rows"
                time.sleep(0.02)
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait(timeout=30)
            received = np.array([s[2:5] for s in fake.setpoints if s[0] >= fake.offboard_since])
        finally:
            if proc.poll() is None:
                proc.kill()
    assert proc.returncode == -signal.SIGKILL

    rows, torn, header = read_rows(csv)
    col = {name: i for i, name in enumerate(header)}
    sent = rows[np.isfinite(rows[:, col["send_time"]])]
    assert len(rows) >= 150
    assert np.allclose(np.diff(rows[:, 0]), 0.02)  # the tick grid from t = 0, no gap
    # every recorded setpoint is one the vehicle received (MAVLink float32)
    sp = sent[:, [col["sp_north"], col["sp_east"], col["sp_down"]]]
    nearest = np.min(np.linalg.norm(sp[:, None, :] - received[None, :, :], axis=2), axis=1)
    assert nearest.max() < 1e-3
    # at most the flush bound (1 s of 50 Hz ticks) + 1 s of scheduling slack is missing
    assert len(received) - len(sent) <= 50 * (FLUSH_INTERVAL + 1.0)
    assert json.loads((out / "flight.json").read_text())["status"] == "running"

    assert main(["report", str(out), "--no-plots"]) == EXIT_OK
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"].startswith("incomplete (process ended at t = ")
    assert "incomplete (process ended at t = " in (out / "summary.md").read_text()
    assert summary["runs"][0]["ticks_recorded"] == len(rows)
    # a row torn by the kill is ignored, never an error
    with open(csv, "a") as f:
        f.write("3.1,0.25,1")
    assert main(["report", str(out), "--no-plots"]) == EXIT_OK
    summary = json.loads((out / "summary.json").read_text())
    assert summary["torn_lines"] == 1  # the kill's own torn line (if any) only grew
    assert summary["runs"][0]["ticks_recorded"] == len(rows)


def test_disk_full_stops_the_flight_cleanly(tmp_path, waypoints):
    """The run folder on a 64 kB tmpfs (a private mount namespace): it fills up a few seconds
    into the stream; the flight leaves offboard and lands, with one clear line."""
    import subprocess
    import sys

    from conftest import mount_namespace

    unshare = mount_namespace()
    if unshare is None:
        pytest.skip("cannot mount a tmpfs in a private mount namespace (needs unshare, root)")
    out = tmp_path / "small"
    out.mkdir()
    port = free_udp_port()
    with FakeAutopilot(port) as fake:
        args = offboard_args(port, out, waypoints, "--no-zenoh", "--hold", "60")
        script = 'mount -t tmpfs -o size=64k flightstack-full "$1" && shift && exec "$@"'
        proc = subprocess.run(
            [unshare, "-m", "sh", "-c", script, "sh", str(out), sys.executable, "-m"]
            + ["flightstack.cli", *args],
            capture_output=True,
            text=True,
            timeout=120,
        )
        commands, armed, n_sent = list(fake.commands), fake.armed, len(fake.setpoints)
    assert proc.returncode == EXIT_FLIGHT, proc.stderr
    assert "Traceback" not in proc.stderr
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("flightstack offboard: record: cannot write")
    assert "No space left on device" in last and "landing" in last
    assert LAND in commands and not armed
    assert n_sent > 50  # it flew until the disk was full, not refused at the start


def test_rates_mode_flies_the_fake_on_attitude_rate_setpoints(tmp_path, waypoints):
    """On the fake autopilot (an ideal rate loop under a rigid attitude, not PX4): the rates
    run goes out as SET_ATTITUDE_TARGET (attitude ignored, body rates + thrust) at the rates
    loop's rate, its thrust normalised with the hover thrust read from the vehicle
    (MPC_THR_HOVER), and the geometric controller closes the loop on the estimate."""
    port = free_udp_port()
    out = tmp_path / "out"
    with FakeAutopilot(port, start_yaw=0.4, hover_thrust=0.42) as fake:
        # generous staleness and lateness: the fallback is the next test's
        code = main(offboard_args(port, out, waypoints, "--no-zenoh", "--setpoints", "rates",
                                  "--rates-rate", "100", "--stale-after", "1.0",
                                  "--late-after", "1.0"))  # fmt: skip
        targets = np.array(fake.attitude_targets)
        masks = {s[1] for s in fake.setpoints}
        commands, armed = list(fake.commands), fake.armed
    assert code == EXIT_OK
    meta = json.loads((out / "flight.json").read_text())
    run = meta["runs"][0]
    assert run["mode"] == "rates" and run["rate"] == 100.0
    assert run["rates"]["hover_thrust"] == pytest.approx(0.42, rel=1e-6)
    assert run["rates"]["fallback"] is None
    # one attitude target per tick sent (ticks skipped under load are not sent: counted apart)
    with open(out / run["file"], newline="") as f:
        rows = csv.DictReader(line for line in f if not line.startswith("#"))
        sent = sum(1 for r in rows if math.isfinite(float(r["send_time"])))
    assert len(targets) == sent > 0.5 * run["ticks"]
    assert set(targets[:, 1].astype(int)) == {128}  # ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE
    thrust = targets[:, 5]
    assert np.all((thrust > 0) & (thrust <= 1))
    assert np.median(thrust) == pytest.approx(0.42, rel=0.1)  # about the hover thrust
    assert 0 in masks  # the prestream: the full setpoint of the start point
    summary = json.loads((out / "summary.json").read_text())["runs"][0]
    # the fake's estimate is its truth: ≈ 2 cm RMS measured on this 1.3 m move (0.1 s legs)
    assert summary["rms_error_est"] < 0.05 and summary["max_error_est"] < 0.12
    assert LAND in commands and not armed


def test_rates_mode_falls_back_to_a_position_hold_when_the_estimate_goes_stale(tmp_path):
    """On the fake autopilot: when the position estimate stops for longer than --stale-after
    (but less than --link-timeout), the rates run holds the reference point of that tick with
    position setpoints for the rest of the run, says so in flight.json, and lands normally."""
    mission = tmp_path / "long.toml"
    mission.write_text("waypoints = [[0, 0, 0, 0], [1.0, 0.5, 0.4, 0.5], [0, 0, 0, 0]]\n"
                       "period = 0.2\n")  # fmt: skip
    port = free_udp_port()
    out = tmp_path / "out"
    with FakeAutopilot(port) as fake:
        paused = {}

        def pause_after_some_ticks():
            deadline = time.monotonic() + 60
            while len(fake.attitude_targets) < 40 and time.monotonic() < deadline:
                time.sleep(0.01)
            paused["at"] = time.monotonic()
            fake.pause_position(0.8)

        thread = threading.Thread(target=pause_after_some_ticks, daemon=True)
        thread.start()
        code = main(offboard_args(port, out, mission, "--no-zenoh", "--setpoints", "rates",
                                  "--stale-after", "0.3", "--late-after", "1.0"))  # fmt: skip
        thread.join(5)
        targets = list(fake.attitude_targets)
        setpoints = list(fake.setpoints)
        commands, armed = list(fake.commands), fake.armed
    assert code == EXIT_OK
    fallback = json.loads((out / "flight.json").read_text())["runs"][0]["rates"]["fallback"]
    assert fallback is not None and "position estimate" in fallback["reason"]
    assert 40 <= fallback["tick"]
    # after the fallback: position-only holds (mask p), no attitude target any more
    hold_mask = 0b111 << 3 | 0b111 << 6 | 1 << 11
    t_fall = paused["at"]
    holds = [s for s in setpoints if s[0] > t_fall and s[1] == hold_mask]
    assert len(holds) > 10
    assert not [t for t in targets if t[0] > holds[0][0]]
    first = holds[0]
    assert all(s[2:5] == first[2:5] for s in holds)  # one point held
    assert LAND in commands and not armed
