"""``flightstack offboard --follow KEY`` (flightstack/offboard/follow.py): targets from a zenoh
key replan the reference in flight from its commanded state. Checked on the replanned
reference itself (every derivative, position .. pop, on both sides of the junction; the end
state exact), on the fake autopilot through the CLI (a target published mid-flight: no jump in
anything commanded, the reference ends at the target) and, when PX4_SITL_BIN is set, on PX4
SITL (skipped otherwise, saying why)."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from flightstack.mission.frames import as_flown
from flightstack.mission.missions import load_mission
from flightstack.mission.safety import SafetyLimits
from flightstack.mission.setpoints import NED_COLUMNS
from flightstack.offboard.follow import (
    Follower,
    Target,
    axis_limits,
    parse_target,
    replanned,
)

LIMITS = axis_limits(SafetyLimits().with_margin(0.9))


@pytest.fixture(scope="module")
def cube():
    return as_flown(load_mission("cube", 0.05))


@pytest.mark.parametrize("t0", [1.3, 9.0, 20.0])  # accelerating, cruising, at a corner
def test_the_replan_is_continuous_through_pop_and_ends_in_the_target(cube, t0):
    target = Target(1.0, -0.5, 0.8, 0.3, vx=0.2)
    m = replanned(cube, t0, target, LIMITS, 0.5)
    jumps = {}
    for e in (1e-4, 1e-5):
        before = m.derivatives(np.array([t0 - e]))[:, :, 0]
        after = m.derivatives(np.array([t0 + e]))[:, :, 0]
        jumps[e] = np.abs(after - before)  # (7 orders, 4 axes)
    scale = np.maximum(1.0, np.abs(m.derivatives(np.linspace(0, m.duration, 2001))).max(axis=2))
    # every order: a jump over 2e shrinks tenfold with e (a discontinuity would stay)
    assert np.all(jumps[1e-5] <= 0.15 * jumps[1e-4] + 1e-9 * scale), jumps
    # before t0 the reference is the mission's, bit for bit
    t = np.linspace(0.0, t0, 50, endpoint=False)
    np.testing.assert_array_equal(m.derivatives(t), cube.derivatives(t))
    end = m.derivatives(np.array([m.duration]))[:, :, 0]
    np.testing.assert_allclose(end[0], [1.0, -0.5, 0.8, 0.3], atol=1e-9)
    np.testing.assert_allclose(end[1], [0.2, 0.0, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(end[2:], 0.0, atol=1e-9)


def test_a_replan_the_limits_refuse_says_why(cube):
    with pytest.raises(ValueError, match="velocity"):
        replanned(cube, 5.0, Target(1.0, 0.0, 0.0, 0.0, vx=50.0), LIMITS, 0.5)


@pytest.mark.parametrize(
    "payload, message",
    [
        ("{", "target: not JSON"),
        ("[1, 2]", "target must be a JSON object"),
        ('{"x": 1, "y": 2, "z": 3}', "target: missing psi"),
        ('{"x": 1, "y": 2, "z": 3, "psi": 0, "w": 1}', "target: unknown field w"),
        ('{"x": "a", "y": 2, "z": 3, "psi": 0}', "target x must be a finite number, got 'a'"),
        ('{"x": 1, "y": 2, "z": 3, "psi": 0, "vz": NaN}', "target vz must be a finite"),
    ],
)
def test_a_bad_target_is_one_line_and_is_not_taken(payload, message):
    with pytest.raises(ValueError, match="^" + message.replace("(", r"\(")):
        parse_target(payload)
    f = Follower("follow/target")
    f.offer(payload)
    assert f.take() is None and f.rejected and f.rejected[0].startswith(message)
    f.offer('{"x": 1, "y": 2, "z": 3, "psi": 0.5, "vx": 0.1}')
    assert f.take() == Target(1.0, 2.0, 3.0, 0.5, vx=0.1) and f.take() is None


def test_bad_follow_settings():
    with pytest.raises(ValueError, match="follow key must be a zenoh key without wildcards"):
        Follower("follow/*")
    with pytest.raises(ValueError, match="follow period must be a finite number > 0 s"):
        Follower("follow/target", 0.0)


def _publish_when(endpoint: str, key: str, payload: str, ready, stop: threading.Event):
    """Connect to the flight's zenoh session at ``endpoint`` and put ``payload`` on ``key``
    once ``ready()`` (polled), repeated until it was taken (the subscriber may join late)."""
    from cosim.bus import BusConfig, open_session

    session = None
    try:
        while not stop.is_set() and not ready():
            time.sleep(0.05)
        while not stop.is_set() and session is None:
            try:
                session = open_session(BusConfig(mode="peer", connect=(endpoint,), listen=()))
            except Exception:  # noqa: BLE001 - not listening yet
                time.sleep(0.2)
        if session is not None and not stop.is_set():
            session.put(key, payload)
    finally:
        if session is not None:
            session.close()


def test_a_target_moved_mid_flight_on_the_fake_gives_no_jump(tmp_path, monkeypatch):
    """The whole flow: the flight listens on a unix socket, a target is published 1 s into
    the run; the run is replanned there (flight.json says when), what was sent has no jump at
    that tick, and the reference ends at the target."""
    from test_flightstack_fake import free_udp_port, offboard_args

    from flightstack.cli import main
    from flightstack.exitcodes import EXIT_OK
    from flightstack.testing.fakepilot import FakeAutopilot

    endpoint = f"unixsock-stream/{tmp_path / 'zenoh.sock'}"
    monkeypatch.setenv("COSIM_ZENOH_LISTEN", endpoint)
    monkeypatch.setenv("COSIM_ZENOH_CONNECT", "")
    monkeypatch.setenv("COSIM_ZENOH_MODE", "peer")
    mission = tmp_path / "line.toml"
    mission.write_text("waypoints = [[0, 0, 0, 0], [2.0, 0.0, 0.5, 0.0]]\nperiod = 0.2\n")
    target = {"x": 0.5, "y": 1.0, "z": 0.3, "psi": 0.4}
    port, out = free_udp_port(), tmp_path / "out"
    stop = threading.Event()
    with FakeAutopilot(port) as fake:
        pub = threading.Thread(
            target=_publish_when,
            args=(
                endpoint,
                "test/follow",
                json.dumps(target),
                lambda: time.monotonic() > fake.offboard_since + 1.0,
                stop,
            ),  # fmt: skip
            daemon=True,
        )
        pub.start()
        try:
            code = main(offboard_args(port, out, mission, "--setpoints", "pvay", "--vehicle",
                                      "fake", "--follow", "test/follow", "--follow-period",
                                      "0.2"))  # fmt: skip
        finally:
            stop.set()
            pub.join(timeout=10)
    assert code == EXIT_OK
    run = json.loads((out / "flight.json").read_text())["runs"][0]
    assert len(run["follow"]) == 1 and "refused" not in run["follow"][0], run.get("follow")
    k = run["follow"][0]["tick"]
    data = np.genfromtxt(out / "telemetry_pvay.csv", delimiter=",", names=True)
    assert len(data) == run["ticks"] and k > 10
    commanded = [f"sp_{c}" for c in NED_COLUMNS]
    reference = [f"{c}_ref" for c in ("x", "y", "z", "psi", "vx", "vy", "vz", "vpsi", "ax",
                                      "ay", "az")]  # fmt: skip
    for c in commanded + reference:
        y = data[c]
        step = np.abs(np.diff(y))
        # the step into the replan's first tick is no larger than the steps around it (a jump
        # in any commanded derivative would stand out by orders of magnitude)
        near = max(step[k - 3 : k - 1].max(), step[k : k + 2].max())
        assert step[k - 1] <= 2.0 * near + 1e-6, (c, step[k - 4 : k + 3])
    last = data[-1]
    assert [last["x_ref"], last["y_ref"], last["z_ref"], last["psi_ref"]] == pytest.approx(
        [0.5, 1.0, 0.3, 0.4], abs=1e-6)  # fmt: skip
    assert [last["vx_ref"], last["vy_ref"], last["vz_ref"]] == pytest.approx([0, 0, 0], abs=1e-9)


@pytest.mark.sitl
@pytest.mark.slow  # about 100 s: PX4 start, takeoff, a 0.1 cube replanned, landing
def test_a_target_moved_mid_flight_in_px4_sitl(tmp_path):
    """PX4 SITL (SIH) through ``flightstack sitl --isolate``: the flight's zenoh session
    listens on a unix socket in its run folder (bound into the namespace), the target is
    published from here 5 s after the run's telemetry starts."""
    from sitl_helpers import px4_or_skip

    binary = px4_or_skip(mount=True)
    out = tmp_path / "follow"
    out.mkdir()
    endpoint = f"unixsock-stream/{out / 'zenoh.sock'}"
    env = {**__import__("os").environ, "COSIM_ZENOH_LISTEN": endpoint,
           "COSIM_ZENOH_CONNECT": "", "COSIM_ZENOH_MODE": "peer"}  # fmt: skip
    cmd = [sys.executable, "-m", "flightstack.cli", "sitl", "--isolate", "--px4", str(binary),
           "--", "offboard", "--mission", "cube", "--scale", "0.1", "--setpoints", "pvay",
           "--hold", "5", "--out", str(out), "--follow", "test/follow"]  # fmt: skip
    started = {}

    def ready():
        csv = out / "telemetry_pvay.csv"
        if csv.exists() and "t" not in started:
            started["t"] = time.monotonic()
        return "t" in started and time.monotonic() > started["t"] + 5.0

    stop = threading.Event()
    pub = threading.Thread(target=_publish_when, args=(endpoint, "test/follow", json.dumps(
        {"x": 2.0, "y": -1.0, "z": 1.0, "psi": 0.5}), ready, stop), daemon=True)  # fmt: skip
    pub.start()
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=420, env=env)
    finally:
        stop.set()
        pub.join(timeout=10)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    run = json.loads((out / "flight.json").read_text())["runs"][0]
    assert len(run["follow"]) == 1 and "refused" not in run["follow"][0], run.get("follow")
    k = run["follow"][0]["tick"]
    data = np.genfromtxt(out / "telemetry_pvay.csv", delimiter=",", names=True)
    for c in (f"sp_{c}" for c in NED_COLUMNS):
        step = np.abs(np.diff(data[c]))
        near = max(step[k - 3 : k - 1].max(), step[k : k + 2].max())
        assert step[k - 1] <= 2.0 * near + 1e-6, (c, step[k - 4 : k + 3])
    assert data["x_ref"][-1] == pytest.approx(2.0, abs=1e-6)
