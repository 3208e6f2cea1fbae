"""``flightstack hil --scenario-events`` without PX4: the events file and its refusals, the
derived scenario, a bring-up without events unchanged, the co-simulation with a motor fault
against the stand-in PX4 (tests/fake_px4.py: bitwise the same as without events until the
event fires), PX4's GCS link recorded from the fake autopilot
(flightstack/testing/fakepilot.py), the ULog reader, the report's before/after split. The
PX4 flight itself is the marked sitl test at the end."""

from __future__ import annotations

import argparse
import json
import math
import os
import pathlib
import socket
import struct
import subprocess
import sys
import time

import numpy as np
import pytest

os.environ.setdefault("MAVLINK20", "1")

from flightstack.px4.hil import (  # noqa: E402
    events_scenario,
    read_scenario_events,
    scenario_events,
)

FAULT = """
[[events]]
name = "propeller 3 damaged"
at = {at}
set = {{ "motor_3.efficiency" = 0.6 }}
"""
WIND = """
[wind]
mean_speed = 3.0
mean_heading = 45.0
turbulence = "light"
altitude = 30.0
seed = 1
gust_amplitude = 4.0
gust_start = 20.0
gust_length = 2.0
"""


def _args(source, offset=0.0, scenario="px4_cube"):
    return argparse.Namespace(scenario=scenario, scenario_events=source, events_offset=offset)


def test_no_events_is_no_change():
    assert scenario_events(_args(None), 60.0) is None


def test_events_file_wind_and_offset(tmp_path):
    f = tmp_path / "ev.toml"
    f.write_text(WIND + FAULT.format(at=17.0))
    extra = scenario_events(_args(str(f), offset=40.0), 120.0)
    [e] = extra.events
    assert e.at == 57.0 and e.set == {("motor_3", "efficiency"): 0.6}
    assert extra.wind["gust_start"] == 60.0 and extra.wind["turbulence"] == "light"
    # a shipped scenario's wind and events: the same as the cube's own
    fault = scenario_events(_args("quad_cube_motor_fault", offset=40.0), 120.0)
    assert fault.wind is None and fault.events[0].at == 57.0
    wind = scenario_events(_args("quad_cube_wind"), 120.0)
    assert wind.wind["turbulence"] == "moderate" and wind.events == ()


@pytest.mark.parametrize(
    "text, offset, message",
    [
        ('[[events]]\nat = 1.0\nset = { "rotor_9.efficiency" = 0.5 }\n', 0.0, "rotor_9"),
        ("[gusts]\nx = 1\n", 0.0, "gusts"),
        (FAULT.format(at=17.0), 100.0, "outside the co-simulation's 0 .. 60 s"),
        ("wind = 3\n", 0.0, "wind must be a table"),
        ("", 0.0, "neither [[events]] nor a wind"),
    ],
)
def test_bad_events_files_are_one_line(tmp_path, text, offset, message):
    f = tmp_path / "ev.toml"
    f.write_text(text)
    with pytest.raises(ValueError, match=None) as exc:
        scenario_events(_args(str(f), offset), 60.0)
    assert message in str(exc.value) and "\n" not in str(exc.value)


def test_a_missing_file_and_a_scenario_naming_what_px4_cube_lacks(tmp_path):
    with pytest.raises(ValueError, match="no such file or shipped scenario"):
        scenario_events(_args(str(tmp_path / "none.toml")), 60.0)
    with pytest.raises(ValueError, match="does not have"):
        read_scenario_events("crane_payload_change", {"body", "motor_3"}, 60.0)


def test_the_derived_scenario(tmp_path):
    from cosim.spec.scenario import load_scenario

    f = tmp_path / "ev.toml"
    f.write_text(WIND + FAULT.format(at=5.0))
    path = events_scenario("px4_cube", scenario_events(_args(str(f)), 60.0),
                           tmp_path / "scenario.toml")  # fmt: skip
    sc, base = load_scenario(path), load_scenario("px4_cube")

    def wiring(s):
        return {(c.source, c.output, c.target, c.input, c.delayed) for c in s.connections}

    ends = {w[:4] for w in wiring(sc) - wiring(base)}
    assert ends == {(f"motor_{k}", "thrust_efficiency", "body", f"thrust_efficiency_{k}")
                    for k in range(1, 5)} | {("wind", f"wind_{a}", "body", f"wind_{a}")
                                             for a in "xyz"}  # fmt: skip
    assert wiring(base) <= wiring(sc)
    [wind] = [c for c in sc.components if c.name == "wind"]
    assert wind.kind == "wind" and wind.parameters["mean_speed"] == 3.0
    assert [e.at for e in sc.events] == [5.0]
    assert ("motor_3", "thrust_efficiency") in sc.record and ("wind", "wind_x") in sc.record


class _Started(Exception):
    pass


def test_a_bring_up_without_events_runs_the_scenario_as_it_is(tmp_path, monkeypatch):
    import flightstack.px4.hil as hil

    seen = {}

    def child(name, cmd, log, env=None):
        seen["cmd"] = cmd
        raise _Started

    monkeypatch.setattr(hil, "Child", child)
    args = argparse.Namespace(binary=pathlib.Path("/nonexistent/bin/px4"), out=str(tmp_path),
                              sim_time=30.0, realtime_factor=1.0, seed=1, sensor=[],
                              output_interval=0.004, scenario="px4_cube", fmu_dir="f",
                              distributed=None, px4_params=[], nice=5, ready_timeout=1.0,
                              scenario_events=None, events_offset=0.0)  # fmt: skip
    with pytest.raises(_Started):
        hil.bring_up(args, [], "default", None)
    cmd = seen["cmd"]
    assert cmd[cmd.index("run") + 1] == "px4_cube"
    assert not (tmp_path / "scenario.toml").exists()
    f = tmp_path / "ev.toml"
    f.write_text(FAULT.format(at=10.0))
    args.scenario_events = str(f)
    with pytest.raises(_Started):
        hil.bring_up(args, [], "default", None)
    assert seen["cmd"][seen["cmd"].index("run") + 1] == str(tmp_path / "scenario.toml")
    without = [c for c in cmd if c != "px4_cube"]
    assert [c for c in seen["cmd"] if c != str(tmp_path / "scenario.toml")] == without


def test_the_command_line_refuses_in_one_line(tmp_path, capsys, stand_in_px4):
    from flightstack.cli import main

    px4 = stand_in_px4
    bad = tmp_path / "bad.toml"
    bad.write_text('[[events]]\nat = 1.0\nset = { "motor_3.efficiency" = 0.6 }\nlater = 2\n')
    for argv, message in (
        (["--scenario-events", str(tmp_path / "none.toml")], "no such file"),
        (["--scenario-events", str(bad)], f"{bad}:4"),
        (["--scenario-events", "quad_cube_motor_fault", "--distributed", "x"], "--distributed"),
        (["--events-offset", "nan"], "--events-offset must be a finite number"),
    ):
        assert main(["hil", "--px4", str(px4), "--out", str(tmp_path / "o"), *argv]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and message in err[0], err
    assert not (tmp_path / "o").exists()


# ----------------------------------------------------------------- the co-simulation's side


def _cosims(tmp, scenarios, stop):
    """Each of ``scenarios`` run against its own stand-in PX4, all at once; (names, rows,
    run.json) of each."""
    sys.path.insert(0, str(pathlib.Path(__file__).parent))
    from fake_px4 import FakePx4, free_port, hover

    from cosim.results import read_csv

    runs = []
    try:
        for scenario in scenarios:
            port = free_port()
            out = tmp / pathlib.Path(str(scenario)).stem
            fake = FakePx4(port, hover(0.8, arm_at=0.3), boot=5).start()
            cmd = [sys.executable, "-m", "cosim.cli", "run", str(scenario), "--stop-time",
                   repr(stop), "--out", str(out), "--no-progress", "--no-plots",
                   "--set", f"px4.port={port}", "--set", "px4.realtime_factor=0"]  # fmt: skip
            proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                    text=True)  # fmt: skip
            runs.append((out, fake, proc))
        results = []
        for out, _fake, proc in runs:
            _, err = proc.communicate(timeout=300)
            assert proc.returncode == 0, err[-2000:]
            names, data, _ = read_csv(out / "results.csv")
            results.append((names, data, json.loads((out / "run.json").read_text())))
        return results
    finally:
        for _out, fake, proc in runs:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
            fake.stop()


def test_a_motor_fault_under_the_stand_in_px4_changes_nothing_before_it(tmp_path):
    f = tmp_path / "ev.toml"
    f.write_text(FAULT.format(at=0.8))
    derived = events_scenario("px4_cube", scenario_events(_args(str(f)), 1.2),
                              tmp_path / "scenario.toml")  # fmt: skip
    # the FMUs from the user's cache, as cosim run (built there once)
    (names0, base, _), (names1, fault, meta) = _cosims(tmp_path, ["px4_cube", derived], 1.2)
    assert [e["event"] for e in meta["events"]] == ["propeller 3 damaged"]
    t_event = meta["events"][0]["time"]
    assert t_event == pytest.approx(0.8)
    col = {n: i + 1 for i, n in enumerate(names1)}
    # every signal but the bridge's bookkeeping of the wall clock (when the stand-in
    # connected, how long each exchange waited, which reply came last while PX4 boots:
    # different between any two runs)
    clock = {"px4.connected", "px4.exchanges", "px4.replies", "px4.wait_time", "px4.lag",
             "px4.wall_clock", "px4.px4_time"}  # fmt: skip
    shared = [n for n in names0 if n in col and n not in clock]
    assert "body.z" in shared and "motor_3.current" in shared
    before = base[:, 0] < t_event
    assert before.sum() > 500
    a = base[before][:, [names0.index(n) + 1 for n in shared]]
    b = fault[before][:, [col[n] for n in shared]]
    differ = [(n, int(np.argmax(a[:, i] != b[:, i]))) for i, n in enumerate(shared)
              if not np.array_equal(a[:, i], b[:, i])]  # fmt: skip
    assert not differ, differ  # bitwise: the efficiency wiring carries 1 until the event
    eff = fault[:, col["motor_3.thrust_efficiency"]]
    assert np.all(eff[before] == 1.0) and np.all(eff[fault[:, 0] > t_event + 0.01] == 0.6)
    # after it the weak propeller's side drops: the vehicle rolls/pitches away from level
    after = base[:, 0] > t_event + 0.2
    tilt = names0.index("body.roll") + 1
    assert not np.array_equal(base[after, tilt], fault[after, col["body.roll"]])


# ----------------------------------------------------------------- PX4's side: the GCS link


def _free_udp() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _until(predicate, timeout=20.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.02)
    return False


def test_the_estimators_flags_and_failure_messages_are_recorded(tmp_path):
    from pymavlink.dialects.v20 import common as mav

    from flightstack.px4.hil_status import StatusListener
    from flightstack.report.hil_events import px4_account, read_status
    from flightstack.testing.fakepilot import FakeAutopilot

    port = _free_udp()
    path = tmp_path / "px4_status.jsonl"
    listener = StatusListener(path, port).start()
    pilot = FakeAutopilot(port).start()
    try:
        est = lambda: [r for r in read_status(path) if r["type"] == "ESTIMATOR_STATUS"]  # noqa: E731
        assert _until(lambda: len(est()) >= 3)
        t_fault = time.monotonic()
        pilot.estimator_fault(gained=mav.ESTIMATOR_ACCEL_ERROR, lost=mav.ESTIMATOR_POS_HORIZ_ABS,
                              text="Failure detector: motor 3 failure")  # fmt: skip
        assert _until(lambda: any(r["type"] == "STATUSTEXT" for r in read_status(path))
                      and any(r["flags"] & mav.ESTIMATOR_ACCEL_ERROR for r in est()))  # fmt: skip
    finally:
        pilot.stop()
        assert listener.stop() is None
    rows = read_status(path)
    assert listener.count == len(rows)
    account = px4_account(rows, lambda t: t - t_fault + 10.0, 10.0)
    [change] = account["flag_changes"]
    assert change["gained"] == ["accel_error"] and change["lost"] == ["pos_horiz_abs"]
    assert change["t"] >= 10.0 and account["estimator_degraded_after_event"]
    assert "accel_error" in account["flags_at_end"]
    [fail] = account["failure_messages_after_event"]
    assert fail["text"] == "Failure detector: motor 3 failure"
    assert account["estimator_samples"] == len([r for r in rows
                                                 if r["type"] == "ESTIMATOR_STATUS"])  # fmt: skip
    # the HEARTBEAT only when it changes: the fake's mode and status stay the same
    assert len([r for r in rows if r["type"] == "HEARTBEAT"]) <= 2


# ----------------------------------------------------------------- the flight log


def _ulog(records) -> bytes:
    out = bytearray(b"ULog\x01\x12\x35" + b"\x01" + struct.pack("<Q", 0))
    for kind, body in records:
        out += struct.pack("<HB", len(body), ord(kind)) + body
    return bytes(out)


def test_the_ulog_failure_detector_and_messages(tmp_path):
    from flightstack.report.hil_ulog import failure_summary

    fmt = (
        b"failure_detector_status:uint64_t timestamp;bool fd_roll;bool fd_pitch;"
        b"bool fd_motor;uint8_t _padding0;uint16_t motor_failure_mask;uint8_t[2] _padding1;"
    )
    rec = struct.Struct("<Q???BH")  # the trailing padding left out, as PX4 may

    def data(t, roll, motor, mask):
        return struct.pack("<H", 7) + rec.pack(t, roll, False, motor, 0, mask)

    path = tmp_path / "log.ulg"
    path.write_bytes(_ulog([
        ("F", fmt), ("I", b"\x0echar[4] sys_namePX4_"),
        ("A", struct.pack("<BH", 0, 7) + b"failure_detector_status"),
        ("D", data(1_000_000, False, False, 0)),
        ("L", struct.pack("<BQ", ord("4"), 2_500_000) + b"Motor failure detected"),
        ("D", data(2_000_000, False, True, 0b100)),
        ("D", data(3_000_000, True, True, 0b100)),
    ]))  # fmt: skip
    s = failure_summary(path)
    assert s["samples"] == 3
    assert s["failure_flags"] == {"fd_motor": 2.0, "motor_failure_mask=0x4": 2.0, "fd_roll": 3.0}
    assert s["messages"] == [{"t": 2.5, "level": "4", "text": "Motor failure detected"}]
    (tmp_path / "bad.ulg").write_bytes(b"not a log")
    with pytest.raises(ValueError, match="not a ULog"):
        failure_summary(tmp_path / "bad.ulg")


# ----------------------------------------------------------------- the report


def test_before_and_after_the_event():
    from flightstack.report.hil_events import before_after, markdown

    t = np.arange(0.0, 10.0, 0.02)
    err = np.where(t < 4.0, 0.1, 0.3)
    err[-5:] = np.nan  # ticks without a truth
    mission = t <= 9.0
    s = before_after(t, err, mission, 4.0)
    assert s["before"]["ticks"] == 200 and s["before"]["rms"] == pytest.approx(0.1)
    assert s["after"]["ticks"] == int(((t >= 4.0) & (t <= 9.0)).sum())
    assert s["after"]["rms"] == pytest.approx(0.3) and s["after"]["max"] == pytest.approx(0.3)
    ev = {"fired": [{"time": 4.0, "event": "gust", "what": "wind.gust_amplitude = 6"}],
          "first_event": {"time": 4.0, "event": "gust"}, "runs": [{"label": "pvay", **s}],
          "px4": None, "ulog": None}  # fmt: skip
    text = "\n".join(markdown(ev, {"scenario_events": {"source": "ev.toml", "offset_s": 0,
                                                       "wind": None}}))  # fmt: skip
    assert "| 4.000 | gust | wind.gust_amplitude = 6 |" in text
    assert "| pvay | 200 | 0.1 | 0.1 |" in text
    assert markdown(None, {}) == []


# ----------------------------------------------------------------- PX4 SITL


@pytest.mark.sitl
@pytest.mark.slow  # about 2 minutes: PX4's start, takeoff, the 34 s cube, landing
def test_px4_flies_the_cosimulated_x500_through_wind_and_a_weak_motor(tmp_path):
    from sitl_helpers import px4_or_skip

    binary = px4_or_skip(mount=True)
    f = tmp_path / "ev.toml"
    # light wind all along; motor 3 loses 20 % halfway up the cube's first leg (takeoff at
    # 2.5 m, the 0.15 cube climbs 9.6 m)
    f.write_text(WIND.replace("gust_amplitude = 4.0", "gust_amplitude = 0.0")
                 + '[[events]]\nname = "propeller 3 damaged"\nwhen = "body.z > 7.3"\n'
                 'set = { "motor_3.efficiency" = 0.8 }\n')  # fmt: skip
    out = tmp_path / "hil"
    cmd = [sys.executable, "-m", "flightstack.cli", "hil", "--isolate", "--px4", str(binary),
           "--out", str(out), "--scenario-events", str(f), "--", "offboard", "--mission",
           "cube", "--scale", "0.15", "--setpoints", "pvay", "--no-zenoh"]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    info = json.loads((out / "hil.json").read_text())
    ev = info["metrics"]["events"]
    assert ev["first_event"]["event"] == "propeller 3 damaged"
    [run] = ev["runs"]
    assert run["before"]["ticks"] > 0 and run["after"]["ticks"] > 0
    assert math.isfinite(run["after"]["rms"]) and run["after"]["rms"] < 1.0
    assert ev["px4"] is not None and ev["px4"]["estimator_samples"] > 10
    assert "## Wind and events" in (out / "summary.md").read_text()


def test_the_events_report_from_a_run_folder(tmp_path):
    """events_report on a folder: the co-simulation's fired events, a run's ticks, the GCS
    link's record and a flight log, each found where the bring-up puts them."""
    from types import SimpleNamespace

    from flightstack.report.hil_events import events_report, markdown

    t = np.arange(0.0, 20.0, 0.001)
    rec = SimpleNamespace(
        rows=t[:, None],
        meta={
            "events": [
                {"time": 12.0, "event": "propeller 3 damaged", "what": "motor_3.efficiency = 0.6"}
            ]
        },  # fmt: skip
        column=lambda name: 1000.0 + t,  # px4.wall_clock: the monotonic clock 1000 s on
    )
    ticks = np.arange(0.0, 10.0, 0.02)
    table = SimpleNamespace(t=ticks, duration=9.0)
    t_sim = 5.0 + ticks
    err = np.where(t_sim < 12.0, 0.05, 0.2)
    run = SimpleNamespace(label="pvay")
    status = [{"t_wall": 1011.0, "type": "ESTIMATOR_STATUS", "flags": 63, "vel_ratio": 0.1,
               "pos_horiz_ratio": 0.2, "pos_vert_ratio": 0.1, "mag_ratio": 0.0,
               "hagl_ratio": 0.0},
              {"t_wall": 1013.0, "type": "ESTIMATOR_STATUS", "flags": 63 | 2048,
               "vel_ratio": 1.5, "pos_horiz_ratio": 0.4, "pos_vert_ratio": 0.1,
               "mag_ratio": 0.0, "hagl_ratio": 0.0},
              {"t_wall": 1013.5, "type": "STATUSTEXT", "severity": 2,
               "text": "Critical failure detected: lockdown"}]  # fmt: skip
    (tmp_path / "px4_status.jsonl").write_text("".join(json.dumps(r) + "\n" for r in status))
    (tmp_path / "px4" / "log").mkdir(parents=True)
    (tmp_path / "px4" / "log" / "a.ulg").write_bytes(_ulog([]))
    info = {"scenario_events": {"source": "ev.toml", "offset_s": 0.0, "wind": None},
            "px4_status": {"file": "px4_status.jsonl"}}  # fmt: skip
    ev = events_report(tmp_path, rec, [run], [(table, None, err, None, t_sim)], info)
    assert ev["first_event"]["time"] == 12.0
    [r] = ev["runs"]
    assert r["before"]["rms"] == pytest.approx(0.05) and r["after"]["rms"] == pytest.approx(0.2)
    assert r["before"]["ticks"] == 350 and r["after"]["ticks"] == 101
    px4 = ev["px4"]
    assert px4["flag_changes"][0]["t"] == pytest.approx(13.0)
    assert px4["test_ratio_peaks_before"]["vel_ratio"] == 0.1
    assert px4["test_ratio_peaks_after"]["vel_ratio"] == 1.5
    assert px4["failure_messages_after_event"][0]["t"] == pytest.approx(13.5)
    assert ev["ulog"]["samples"] == 0 and ev["ulog"]["failure_flags"] == {}
    text = "\n".join(markdown(ev, info))
    assert "Critical failure detected: lockdown" in text and "a degraded solution" in text
    assert events_report(tmp_path, rec, [], [], {}) is None  # a flight without events
