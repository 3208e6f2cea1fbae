"""The PX4 SITL tests' precondition: a PX4 build and the namespaces it is flown in."""

import os
import shutil
import subprocess

import pytest

from flightstack.px4.sitl import find_px4


def px4_or_skip(*, mount: bool):
    """The PX4 binary of ``PX4_SITL_BIN``, or skip with the reason: no build, an unusable one,
    or no right to create a network namespace (and, with ``mount``, a mount namespace too)."""
    if not os.environ.get("PX4_SITL_BIN"):
        pytest.skip("PX4_SITL_BIN is not set: no PX4 SITL build to fly")
    try:
        binary = find_px4()
    except ValueError as exc:
        pytest.skip(f"PX4_SITL_BIN does not point to a usable build: {exc}")
    unshare = shutil.which("unshare")
    flags = ["-n", "-m"] if mount else ["-n"]
    if unshare is None or subprocess.call([unshare, *flags, "true"]) != 0:
        what = "network and mount namespaces" if mount else "a loopback-only network namespace"
        pytest.skip(f"cannot create {what} (needs unshare and root)")
    return binary


def switch_to_hold_when_offboard(gcs_port: int = 14550, timeout: float = 300.0,
                                 after: float = 5.0) -> dict:  # fmt: skip
    """A second ground station on PX4's GCS link (udp ``gcs_port`` on this host): wait until
    PX4's HEARTBEAT says OFFBOARD, ``after`` s more, then command Hold (MAV_CMD_DO_SET_MODE,
    custom main mode AUTO, sub mode LOITER) over the real MAVLink wire protocol and return
    what PX4 answered (its COMMAND_ACK result and the mode it reports next)."""
    import time

    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil

    auto, loiter, offboard = 4, 3, 6
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{gcs_port}", source_system=245,
                                      source_component=190)  # fmt: skip
    try:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            beat = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=1.0)
            px4 = beat is not None and beat.autopilot == 12  # MAV_AUTOPILOT_PX4
            if px4 and (beat.custom_mode >> 16) & 0xFF == offboard:
                break
        else:
            return {"error": f"PX4 not in offboard within {timeout:g} s"}
        time.sleep(after)
        conn.mav.command_long_send(conn.target_system or 1, 1, 176, 0, 1.0, float(auto),
                                   float(loiter), 0, 0, 0, 0)  # fmt: skip
        ack = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=5.0)
        mode = None
        for _ in range(5):
            beat = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=2.0)
            if beat is not None and beat.autopilot == 12:
                mode = ((beat.custom_mode >> 16) & 0xFF, (beat.custom_mode >> 24) & 0xFF)
                if mode == (auto, loiter):
                    break
        return {"ack": None if ack is None else int(ack.result), "mode": mode,
                "at": time.time()}  # fmt: skip
    finally:
        conn.close()


def _main(argv) -> int:
    """``python tests/sitl_helpers.py hold-test OUT PX4 -- FLIGHTSTACK-ARGS``: inside a
    loopback-only network namespace (the caller makes it), bring up loopback, start
    ``flightstack sitl --px4 PX4 -- offboard ...`` and switch PX4 to Hold from a second
    MAVLink client once it flies offboard; write what happened to OUT/hold.json, return the
    flight's exit code."""
    import json
    import subprocess
    import sys

    from flightstack.px4.sitl import bring_up_loopback

    _, out, px4, *rest = argv
    bring_up_loopback()
    flight = subprocess.Popen([sys.executable, "-m", "flightstack.cli", "sitl", "--px4", px4,
                               *rest])  # fmt: skip
    try:
        answer = switch_to_hold_when_offboard()
        code = flight.wait(timeout=300)
    finally:
        if flight.poll() is None:
            flight.kill()
    pathlib_out = __import__("pathlib").Path(out)
    pathlib_out.mkdir(parents=True, exist_ok=True)
    (pathlib_out / "hold.json").write_text(json.dumps({**answer, "exit": code}))
    return code


if __name__ == "__main__":
    import sys

    sys.exit(_main(sys.argv[1:]))
