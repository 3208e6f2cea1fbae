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
