"""The run folder without a vehicle: the recorder's flush rules, torn lines, the report of an
unfinished record, staleness, estimator settling, the geodetic map, PX4's logs kept by
``flightstack sitl`` (with a stand-in px4 program)."""

import json
import math
import os
import pathlib
import stat
import sys
import tempfile
import time

import numpy as np
import pytest
from conftest import data_lines, wait_for

from cosim.trajectory.multiaxis import point_to_point
from flightstack.cli import main
from flightstack.exitcodes import EXIT_OK
from flightstack.mission.frames import GeodeticOrigin, LocalFrame
from flightstack.mission.missions import Mission
from flightstack.mission.setpoints import tabulate
from flightstack.mission.tracking import ESTIMATE_COLUMNS, derived
from flightstack.offboard.telemetry import (
    ESTIMATOR_GPS_GLITCH,
    ESTIMATOR_REQUIRED,
    estimator_settled,
)
from flightstack.record import CSV_COLUMNS, FolderRecorder, read_flight, read_rows
from flightstack.report.flight import report_folder

RATE = 50.0


def short_table(hold=1.0):
    m = Mission("move", point_to_point((0, 0, 0, 0), (1.0, 0.5, 0.5, 1.0), period=0.15))
    frame = LocalFrame.anchored(3.0, -4.0, -2.5, 0.7, m.start())
    return frame, tabulate(m, frame, RATE, "pva", hold)


def snapshot(table, frame, k, offset=(0.0, 0.0, 0.0), age=0.01, truth_offset=None):
    """What a vehicle exactly on the setpoint (plus ``offset``) would report at tick k."""
    est = [np.nan] * len(ESTIMATE_COLUMNS)
    est[0:3] = table.ned[k, 0:3] + np.asarray(offset)
    est[3:6] = table.ned[k, 4:7]
    est[8] = table.ned[k, 3]
    est[9] = age
    if truth_offset is None:
        est[13] = math.inf
    else:
        est[10:13] = table.ned[k, 0:3] + np.asarray(truth_offset)
        est[13] = age
    return tuple(float(v) for v in est)


def begun(tmp_path, **kw) -> FolderRecorder:
    rec = FolderRecorder(tmp_path / "run", **kw)
    rec.begin({"mission": "move", "config": {"stale_after": 0.1, "settle_tolerance": 0.15}})
    return rec


def test_rows_are_written_after_flush_rows_without_waiting_for_the_interval(tmp_path):
    frame, table = short_table()
    rec = begun(tmp_path, flush_interval=3600.0, flush_rows=10)
    assert read_flight(rec.out)["status"] == "running"  # before the first setpoint
    rec.begin_run("pva", "pva", frame, table, 0.1)
    csv = rec.out / "telemetry_pva.csv"
    assert csv.read_text().split("\n")[0].split(",") == list(CSV_COLUMNS)  # header at once
    for k in range(9):
        rec.tick(k, k / RATE, snapshot(table, frame, k))
    # the lower side: 9 rows (of 10) and an hour's interval are not due: nothing is written
    deadline = time.monotonic() + 0.5
    while time.monotonic() < deadline:
        assert data_lines(csv) == 0
        time.sleep(0.01)
    for k in range(9, 25):
        rec.tick(k, k / RATE, snapshot(table, frame, k))
    wait_for(lambda: data_lines(csv) >= 20, what="20 rows on disk")
    assert data_lines(csv) <= 25
    rec.end_run(last_k=len(table) - 1)  # a run that reached its end: skipped ticks as NaN
    rec.finish("completed")
    rows, torn, _ = read_rows(csv)
    assert torn == 0 and len(rows) == len(table)
    assert np.allclose(rows[:, 0], table.t)
    assert np.all(np.isfinite(rows[:25, -1])) and np.all(np.isnan(rows[25:, -1]))
    assert read_flight(rec.out)["status"] == "completed"


def test_rows_are_written_after_the_interval_without_reaching_flush_rows(tmp_path):
    """Both sides of the interval rule: nothing on disk at half the interval after the first
    row was handed over, all of it there within a few intervals."""
    interval = 2.0
    frame, table = short_table()
    rec = begun(tmp_path, flush_interval=interval, flush_rows=10_000)
    rec.begin_run("pva", "pva", frame, table, 0.1)
    csv = rec.out / "telemetry_pva.csv"
    t0 = time.monotonic()  # before the first row: its interval ends no earlier than t0 + 2 s
    for k in range(7):
        rec.tick(k, k / RATE, snapshot(table, frame, k))
    wait_for(lambda: time.monotonic() >= t0 + 0.5 * interval, what="half the interval")
    early = data_lines(csv)
    seen = time.monotonic()
    # rows on disk before the interval ran out break the rule (a stall of this process past
    # the interval only leaves the lower side unobserved)
    assert early == 0 or seen >= t0 + interval, f"{early} rows written {seen - t0:.2f} s in"
    wait_for(lambda: data_lines(csv) == 7, timeout=4 * interval, what="7 rows on disk")
    rec.finish("completed")


def test_skipped_ticks_are_nan_rows_on_the_grid(tmp_path):
    frame, table = short_table()
    rec = begun(tmp_path)
    rec.begin_run("pva", "pva", frame, table, 0.1)
    for k in (0, 1, 2, 6, 7):  # 3..5 skipped (the loop fell behind)
        rec.tick(k, k / RATE, snapshot(table, frame, k))
    rec.end_run(last_k=None)
    rows, _, _ = read_rows(rec.out / "telemetry_pva.csv")
    assert len(rows) == 8 and np.allclose(rows[:, 0], np.arange(8) / RATE)
    sent = np.isfinite(rows[:, -1])
    assert list(np.flatnonzero(~sent)) == [3, 4, 5]
    rec.finish("completed")


def test_torn_last_line_is_ignored_and_the_report_says_incomplete(tmp_path):
    frame, table = short_table()
    rec = begun(tmp_path)
    rec.begin_run("pva", "pva", frame, table, 0.1)
    for k in range(40):
        rec.tick(k, k / RATE, snapshot(table, frame, k, offset=(0.0, 0.3, 0.0)))
    rec.end_run(status="running")  # what a killed process leaves: no final status
    csv = rec.out / "telemetry_pva.csv"
    with open(csv, "a") as f:
        f.write("0.8,1.25,0.3")  # a row cut by the kill
    rows, torn, _ = read_rows(csv)
    assert torn == 1 and len(rows) == 40
    rep = report_folder(rec.out, plots=False)
    assert rep.status == "incomplete (process ended at t = 0.78 s of run pva)"
    assert rep.torn == 1
    m = rep.metrics[0]
    assert m.ticks_recorded == 40 and m.ticks_planned == len(table)
    assert m.rms_error_est == pytest.approx(0.3)
    md = (rec.out / "summary.md").read_text()
    assert "incomplete (process ended at t = 0.78 s" in md and "1 torn last line" in md
    assert json.loads((rec.out / "summary.json").read_text())["status"].startswith("incomplete")
    # the command line says the same and exits 0
    assert main(["report", str(rec.out), "--no-plots"]) == EXIT_OK


def test_bad_line_inside_the_file_names_file_and_line(tmp_path):
    frame, table = short_table()
    rec = begun(tmp_path)
    rec.begin_run("pva", "pva", frame, table, 0.1)
    for k in range(5):
        rec.tick(k, k / RATE, snapshot(table, frame, k))
    rec.finish("completed")
    csv = rec.out / "telemetry_pva.csv"
    lines = csv.read_text().split("\n")
    lines[3] = "garbage"
    csv.write_text("\n".join(lines))
    with pytest.raises(ValueError, match=r"telemetry_pva.csv:4: bad row"):
        read_rows(csv)


def test_report_of_a_folder_that_is_not_a_record(tmp_path, capsys):
    assert main(["report", str(tmp_path)]) == 2
    assert "flight.json not found" in capsys.readouterr().err


def test_a_write_failure_is_kept_not_raised(tmp_path):
    frame, table = short_table()
    rec = begun(tmp_path, flush_rows=1)
    csv = rec.out / "telemetry_pva.csv"
    csv.symlink_to("/dev/full")  # every write: ENOSPC
    with pytest.raises(OSError):  # the header cannot be written: refused before the run
        rec.begin_run("pva", "pva", frame, table, 0.1)
    csv.unlink()
    rec.begin_run("pva", "pva", frame, table, 0.1)
    full = os.open("/dev/full", os.O_WRONLY)  # the disk fills up during the run
    os.dup2(full, rec._stream._fd)
    os.close(full)
    rec.tick(0, 0.0, snapshot(table, frame, 0))
    wait_for(lambda: rec.failure is not None, what="the failure noted")
    assert "No space left on device" in rec.failure and "telemetry_pva.csv" in rec.failure
    rec.tick(1, 1 / RATE, snapshot(table, frame, 1))  # after a failure: kept, not raised
    rec.end_run()
    assert "No space left on device" in rec.failure


def test_stale_ticks_are_not_tracking():
    frame, table = short_table()
    est = np.array([snapshot(table, frame, k, offset=(0.2, 0, 0)) for k in range(len(table))])
    est[100:, 9] = np.linspace(0.2, 1.4, len(table) - 100)  # the link went quiet at tick 100
    est[100:, 0:3] = est[99, 0:3]  # the last estimate received, held
    d = derived(frame, table.reference, est, 0.1)
    assert np.allclose(d["error_est"][:100], 0.2)
    assert np.all(np.isnan(d["error_est"][100:])) and np.all(d["stale"][100:] == 1)
    assert np.all(d["stale"][:100] == 0)


def test_truth_and_estimate_errors_are_told_apart():
    frame, table = short_table()
    bias = np.array([0.3, -0.4, 0.0])  # the estimate is off the truth by this (NED, m)
    # the vehicle flies on its estimate: estimate on the setpoint, truth off by -bias
    est = np.array([snapshot(table, frame, k, truth_offset=-bias) for k in range(len(table))])
    d = derived(frame, table.reference, est, 0.1)
    assert np.allclose(d["error_est"], 0.0, atol=1e-9)
    assert np.allclose(d["error_true"], 0.5) and np.allclose(d["estimate_error"], 0.5)
    est[50:60, 13] = 0.5  # stale truth: not counted against the truth, still against estimate
    d = derived(frame, table.reference, est, 0.1)
    assert np.all(np.isnan(d["error_true"][50:60])) and np.all(np.isfinite(d["error_est"]))


def test_estimator_settled_waits_for_flags_and_for_the_accuracy_to_stop_improving():
    ok_flags = ESTIMATOR_REQUIRED
    # accuracy decaying 5 m -> 0.5 m with a 2 s time constant, reported at 1 Hz
    hist = [(t, ok_flags, 0.5 + 4.5 * math.exp(-t / 2), 1.0) for t in np.arange(0, 30, 1.0)]
    settled_at = None
    for i in range(1, len(hist) + 1):
        ok, why = estimator_settled(hist[:i], 5.0, 0.05)
        if ok:
            settled_at = hist[i - 1][0]
            break
        assert why
    assert settled_at is not None
    # by then the accuracy is within 5 % of its final value; it was 10 % above it at t = 9 s
    assert 0.5 + 4.5 * math.exp(-settled_at / 2) < 0.525 and settled_at > 9.0
    assert not estimator_settled(hist[:5], 5.0, 0.05)[0]
    flat = [(t, ok_flags, 0.5, 1.0) for t in np.arange(0, 8, 1.0)]
    assert estimator_settled(flat, 5.0, 0.05)[0]
    glitch = [*flat[:-1], (7.0, ok_flags | ESTIMATOR_GPS_GLITCH, 0.5, 1.0)]
    ok, why = estimator_settled(glitch, 5.0, 0.05)
    assert not ok and "flags" in why
    assert not estimator_settled([(t, 1, 0.5, 1.0) for t in range(8)], 5.0, 0.05)[0]


def test_geodetic_origin_round_trips_and_scales():
    o = GeodeticOrigin(47.397742, 8.545594, 488.0)
    rng = np.random.default_rng(3)
    n, e, d = rng.uniform(-2000, 2000, (3, 50))
    lat, lon, alt = o.from_ned(n, e, d)
    back = np.array(o.to_ned(lat, lon, alt))
    assert np.allclose(back, [n, e, d], atol=1e-6)
    # 1e-7 deg of latitude (MAVLink's resolution) is 1.1 cm on PX4's sphere
    dn, _, _ = o.to_ned(o.latitude + 1e-7, o.longitude, o.altitude)
    assert float(dn) == pytest.approx(math.radians(1e-7) * 6371000.0, rel=1e-6)
    with pytest.raises(ValueError, match="latitude"):
        GeodeticOrigin(95.0, 0.0, 0.0)


FAKE_PX4 = """#!{python}
import os, pathlib, signal, sys, time
workdir = pathlib.Path(sys.argv[sys.argv.index("-w") + 1])
print("INFO  [init] PX4 stand-in, working folder", workdir.resolve(), flush=True)
(workdir / "log").mkdir(exist_ok=True)  # PX4's logger: mkdir, EEXIST is fine
day = workdir / "log" / "2026-12-15"
day.mkdir(exist_ok=True)
(day / "01_02_03.ulg").write_bytes(b"ULog\\x01\\x12\\x35" + bytes(64))
marker = os.environ.get("STANDIN_MARKER")
if marker:  # where PX4 would take its instance lock
    pathlib.Path("/tmp", marker).write_text(str(os.getpid()))
print("Startup script returned successfully", flush=True)
print("INFO  [commander] Ready for takeoff!", flush=True)
signal.signal(signal.SIGINT, lambda *a: sys.exit(0))
while True:
    time.sleep(0.1)
"""


def standin_px4(tmp_path) -> pathlib.Path:
    build = tmp_path / "build"
    (build / "bin").mkdir(parents=True)
    (build / "etc" / "init.d-posix").mkdir(parents=True)
    (build / "etc" / "init.d-posix" / "rcS").write_text("# stand-in\n")
    px4 = build / "bin" / "px4"
    px4.write_text(FAKE_PX4.format(python=sys.executable))
    px4.chmod(px4.stat().st_mode | stat.S_IXUSR)
    return px4


def test_sitl_keeps_px4_console_and_flight_logs_in_the_run_folder(tmp_path, capsys):
    px4 = standin_px4(tmp_path)
    out = tmp_path / "flight"
    code = main(
        [
            "sitl",
            "--px4",
            str(px4),
            "--",
            "offboard",
            "--check-only",
            "--scale",
            "0.1",
            "--out",
            str(out),
        ]
    )
    assert code == EXIT_OK
    text = capsys.readouterr().out
    assert "PX4 SITL stopped (exit code 0)" in text and "1 flight log(s) kept" in text
    assert "Ready for takeoff" in (out / "px4" / "px4.log").read_text()
    kept = list((out / "px4" / "log").rglob("*.ulg"))
    assert [p.name for p in kept] == ["01_02_03.ulg"] and kept[0].read_bytes()[:4] == b"ULog"
    # PX4's fresh working folder stood in the run folder (a killed run leaves nothing in the
    # temporary folder) and is gone; the logs are not
    work = [line for line in text.splitlines() if "starting PX4 SITL" in line]
    console = (out / "px4" / "px4.log").read_text()
    assert f"working folder {(out / 'px4' / 'rootfs').resolve()}" in console
    assert work and not (out / "px4" / "rootfs").exists()
    assert not any(pathlib.Path(tempfile.gettempdir()).glob("px4-sitl-*"))
    assert os.path.isfile(kept[0])


def test_a_run_folder_that_cannot_be_created_refuses_with_one_line(tmp_path, capsys):
    mission = tmp_path / "m.toml"
    mission.write_text("waypoints = [[0, 0, 0, 0], [1, 0, 0.5, 0]]\nperiod = 0.1\n")
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    args = ["offboard", "--mission", str(mission), "--out", str(blocker / "run"), "--no-zenoh"]
    assert main([*args, "--connect-timeout", "1"]) == 4
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("flightstack offboard: cannot create the run folder")
    assert err[-1].endswith("nothing was armed")


def test_sitl_isolate_gives_px4_a_private_tmp_and_keeps_the_run_folder(tmp_path, monkeypatch):
    """PX4 takes /tmp/px4_lock-<instance> (a second PX4 on the machine would refuse to start):
    with --isolate it sees a private /tmp, while the run folder under the real /tmp (this test's
    tmp_path) still gets PX4's logs."""
    import shutil
    import subprocess
    import uuid

    unshare = shutil.which("unshare")
    if unshare is None or subprocess.call(
        [unshare, "-n", "-m", "sh", "-c", "mount -t tmpfs none /tmp"],
        stderr=subprocess.DEVNULL,
    ):
        pytest.skip("cannot make network and mount namespaces (needs unshare and root)")
    px4 = standin_px4(tmp_path)
    marker = f"flightstack-standin-{uuid.uuid4().hex}"
    monkeypatch.setenv("STANDIN_MARKER", marker)
    out = tmp_path / "isolated"
    proc = subprocess.run(
        [sys.executable, "-m", "flightstack.cli", "sitl", "--isolate", "--px4", str(px4)]
        + ["--", "offboard", "--check-only", "--scale", "0.1", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert not (pathlib.Path("/tmp") / marker).exists()  # PX4's /tmp was not the real one
    assert "Ready for takeoff" in (out / "px4" / "px4.log").read_text()
    assert [p.name for p in (out / "px4" / "log").rglob("*.ulg")] == ["01_02_03.ulg"]


def test_px4_does_not_outlive_a_killed_launcher(tmp_path):
    """The process that started PX4 dies without stopping it (SIGKILL, or an abort inside a
    library): PX4 is killed with it instead of running on, orphaned."""
    import signal
    import subprocess

    px4 = standin_px4(tmp_path)
    script = (
        "import os, signal, sys\n"
        "from flightstack.px4.sitl import Px4Sitl\n"
        f"s = Px4Sitl({str(px4)!r}, keep={str(tmp_path / 'keep')!r}).start()\n"
        "s.wait_ready(30)\n"
        "print(s.proc.pid, flush=True)\n"
        "os.kill(os.getpid(), signal.SIGKILL)\n"
    )
    launcher = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                              timeout=60)  # fmt: skip
    assert launcher.returncode == -signal.SIGKILL, launcher.stderr
    pid = int(launcher.stdout.split()[0])

    def gone() -> bool:
        try:
            state = pathlib.Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except FileNotFoundError:
            return True
        return state in ("Z", "X")  # dead, waiting for init to reap it

    deadline = time.monotonic() + 30
    while not gone():
        if time.monotonic() > deadline:
            os.killpg(pid, signal.SIGKILL)
            raise AssertionError("the stand-in PX4 outlived its launcher by 30 s")
        time.sleep(0.05)
