"""The handovers between setpoint streams (issue "The rates mode's own roughness") against the
fake autopilot (flightstack/testing/fakepilot.py), which records every setpoint with the
offboard control mode PX4's MAVLink receiver would derive from it: one setpoint type reaches it
at any time over every switch (MAVSDK's offboard plugin → raw SET_ATTITUDE_TARGET → raw
position setpoints), a rates run starts from the reference's own rates and thrust (the
feedback ramped in), its ticks are on PX4's clock; the same flight served live to Foxglove
(``--foxglove``) and read back with a client speaking Foxglove's WebSocket protocol. The beat
of ``--rates-rate`` with PX4's loop is refused where the loop is known.

Against PX4 itself (ULog's offboard_control_mode over the switch, the motor commands' ω̇):
tests/test_hil_sitl.py, which needs PX4_SITL_BIN."""

import csv
import json
import math
import threading

import pytest
from conftest import wait_for
from test_flightstack_fake import free_udp_port, offboard_args

from flightstack.cli import main
from flightstack.exitcodes import EXIT_OK
from flightstack.mission.frames import GeodeticOrigin
from flightstack.mission.setpoints import TYPE_MASKS
from flightstack.offboard.config import HIL_LOOP_RATE, FlightConfig, beat_reason
from flightstack.testing.fakepilot import CONTROL_FLAGS, FakeAutopilot

HOVER = 0.42  # MPC_THR_HOVER
HOVER_EST = 0.45  # the fake PX4's hover-thrust estimate: its thrust at a hold
ORIGIN = (47.397742, 8.545594, 488.0)  # the fake's estimator origin
START, FAR = (1.5, 1.0), (1.9, 1.2)  # north, east (m) of the first and second waypoints
POSITION = dict.fromkeys(CONTROL_FLAGS, False) | {"position": True, "velocity": True,
                                                  "acceleration": True}  # fmt: skip
RATES = dict.fromkeys(CONTROL_FLAGS, False) | {"body_rate": True}


def _flags(fake, kind):
    got = {f for t, k, f in fake.stream if k == kind}
    assert len(got) == 1, f"{kind}: {got}"
    return dict(zip(CONTROL_FLAGS, got.pop(), strict=True))


def _csv_rows(path):
    with open(path, newline="") as f:
        rows = [r for r in csv.DictReader(line for line in f if not line.startswith("#"))]
    return [r for r in rows if r["send_time"] not in ("", "nan") and
            math.isfinite(float(r["send_time"]))]  # fmt: skip


def test_one_setpoint_type_at_a_time_over_every_switch_the_ramp_lla_and_foxglove(tmp_path):
    """pva (MAVSDK's plugin) → rates (raw SET_ATTITUDE_TARGET) → pvay (raw position): the
    fake sees exactly three blocks of one type each, with PX4's control flags switching once
    per handover; the rates run's first command is the reference's own rate (none) and PX4's
    own thrust (its hover estimate, not MPC_THR_HOVER) although the vehicle is not exactly on
    the reference; the ticks ran on PX4's clock. The
    mission is a waypoint file in latitude, longitude and altitude above home, flown where
    PX4's origin puts them (one flight serves all of this: the suite's time). A viewer on
    ``--foxglove`` gets the reference of every tick sent, in order, equal to the record."""
    pytest.importorskip("foxglove", reason="the [mcap] extra (foxglove-sdk) is not installed")
    pytest.importorskip("websockets.sync.client", reason="websockets is not installed")
    from test_mcap_live import Viewer

    from cosim.bus import free_port

    # the mission in absolute coordinates: latitude, longitude, altitude above home
    o = GeodeticOrigin(*ORIGIN)
    (lat0, lon0, _), (lat1, lon1, _) = o.from_ned(*START, 0.0), o.from_ned(*FAR, 0.0)
    path = tmp_path / "hop.toml"
    first, far = f"{lat0!r}, {lon0!r}", f"{lat1!r}, {lon1!r}"
    path.write_text(f'frame = "lla"\nperiod = 0.06\nwaypoints = [[{first}, 3.0, 0.0], '
                    f"[{far}, 3.3, 0.5], [{first}, 3.0, 0.0]]\n")  # fmt: skip
    port, ws_port, out = free_udp_port(), free_port(), tmp_path / "out"
    with FakeAutopilot(port, hover_thrust=HOVER, hover_estimate=HOVER_EST, ground_truth=True,
                       origin=ORIGIN) as fake:  # fmt: skip
        args = offboard_args(port, out, path, "--no-zenoh", "--setpoints", "pva,rates,pvay",
                             "--stale-after", "1.0", "--late-after", "1.0", "--foxglove",
                             "--port", str(ws_port))  # fmt: skip
        viewer, done = {}, threading.Event()

        def watch():  # the viewer (the flight runs in the main thread: its signal handlers)
            def connected():
                try:
                    viewer["v"] = Viewer(ws_port)
                except OSError:
                    return done.is_set()
                return True

            try:
                wait_for(connected, 60, "the Foxglove server")
                v = viewer["v"]
                v.subscribe("/reference", "/estimate")
                while not done.is_set():
                    v.read(0.2)
            except Exception as exc:  # noqa: BLE001 - the server closes with the flight
                viewer.setdefault("ended", exc)

        reader = threading.Thread(target=watch)
        reader.start()
        try:
            code = main(args)
        finally:
            done.set()
            reader.join(timeout=30)
        assert code == EXIT_OK
        blocks = fake.stream_blocks()
        first_rates = fake.attitude_targets[0]
        home_down = fake.home[2]
        pvay_sent = [sp for sp in fake.setpoints if sp[1] == TYPE_MASKS["pvay"]]
    v = viewer["v"]
    v.close()
    assert v.channels["/reference"]["encoding"] == "json"
    pva, pvay = f"position/{TYPE_MASKS['pva']}", f"position/{TYPE_MASKS['pvay']}"
    assert [b[0] for b in blocks] == [pva, "attitude/128", pvay], blocks
    assert all(b[3] >= 10 for b in blocks), blocks
    assert _flags(fake, pva) == POSITION and _flags(fake, pvay) == POSITION
    assert _flags(fake, "attitude/128") == RATES
    # the ramp: tick 0 asks for the reference's own rates (at rest: none) and PX4's own thrust
    # (its hover estimate, not MPC_THR_HOVER)
    _, mask, p, q, r, thrust = first_rates
    assert (p, q, r) == (0.0, 0.0, 0.0) and thrust == pytest.approx(HOVER_EST, abs=2e-3)
    meta = json.loads((out / "flight.json").read_text())
    # frame "lla": PX4's local NED of the waypoints through its origin, altitudes from home
    assert meta["anchor"]["frame"] == "lla"
    far = max(pvay_sent, key=lambda sp: sp[2])
    assert far[2:5] == pytest.approx((*FAR, home_down - 3.3), abs=1e-4)
    assert far[11] == pytest.approx(0.5, abs=1e-6)  # PX4 yaw (float32 on the wire)
    assert pvay_sent[-1][2:5] == pytest.approx((*START, home_down - 3.0), abs=1e-4)
    rates = next(run for run in meta["runs"] if run["mode"] == "rates")["rates"]
    assert rates["handover_ramp_s"] == 0.5 and rates["clock"] == "px4"
    assert rates["px4_thrust_at_start"] == pytest.approx(HOVER_EST, abs=2e-3)
    assert rates["fallback"] is None
    # Foxglove: every tick sent, in order, the record's reference
    sent = [row for run in meta["runs"] for row in _csv_rows(out / run["file"])]
    got = [json.loads(raw) for _, raw in v.got.get("/reference", [])]
    assert len(got) == len(sent) > 100
    for key in ("x", "y", "z", "psi"):  # the CSV keeps 9 significant digits
        assert [m[key] for m in got] == pytest.approx([float(r[f"{key}_ref"]) for r in sent],
                                                      rel=1e-8, abs=1e-12)  # fmt: skip
    times = [t for t, _ in v.got["/reference"]]
    assert times == sorted(times) and len(set(times)) == len(times)
    assert len(v.got.get("/estimate", [])) == len(sent)


def test_a_rates_rate_that_beats_with_px4s_loop_is_refused_with_the_reason():
    why = beat_reason(100.0, HIL_LOOP_RATE)
    assert "2.5 of its cycles" in why and "2 and 3 cycles" in why and "125" in why
    assert "repeating at 50 Hz" in why  # 2, 3, 2, 3 cycles: every 2 ticks (the measured line)
    assert "repeating at 10 Hz" in beat_reason(120.0, HIL_LOOP_RATE)  # n = 25/12: 12 ticks
    assert "faster than PX4's 125 Hz loop" in beat_reason(250.0, 125.0)
    for ok in (250.0, 125.0, 62.5, 50.0):
        assert beat_reason(ok, HIL_LOOP_RATE) is None
        FlightConfig(modes=("rates",), rates_rate=ok, px4_loop_rate=HIL_LOOP_RATE)
    assert beat_reason(100.0, None) is None
    with pytest.raises(ValueError, match=r"rates_rate 100 Hz beats with PX4's 250 Hz loop"):
        FlightConfig(modes=("rates",), rates_rate=100.0, px4_loop_rate=HIL_LOOP_RATE)
    FlightConfig(modes=("pvay",), rates_rate=100.0, px4_loop_rate=HIL_LOOP_RATE)  # not flown


def test_hil_and_sitl_refuse_a_beating_rates_rate_before_starting_anything(tmp_path, capsys):
    px4 = tmp_path / "build" / "bin" / "px4"
    px4.parent.mkdir(parents=True)
    px4.write_text("#!/bin/sh\nexit 1\n")
    px4.chmod(0o755)
    code = main(["hil", "--px4", str(px4), "--out", str(tmp_path / "hil"), "--",
                 "offboard", "--mission", "cube", "--setpoints", "rates",
                 "--rates-rate", "100"])  # fmt: skip
    err = capsys.readouterr().err
    assert code != 0 and "flightstack hil: --rates-rate 100 Hz beats" in err
    assert not (tmp_path / "hil").exists()
    code = main(["sitl", "--px4", str(px4), "--", "offboard", "--mission", "cube",
                 "--runs", "pvay:smooth,rates:smooth", "--rates-rate", "200"])  # fmt: skip
    err = capsys.readouterr().err
    assert code != 0 and "flightstack sitl: --rates-rate 200 Hz beats" in err
