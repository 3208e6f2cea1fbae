"""`cosim watch` receives the signals of a run (local mode publishes too), and only its own."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import numpy as np
from conftest import readline_within
from test_master_fixtures import fixture_fmus, loop_scenario_text  # noqa: F401

from cosim.bus import free_port
from cosim.results import load_run


def test_watch_prints_the_signals_of_one_run(fixture_fmus, tmp_path):  # noqa: F811
    ep = f"tcp/127.0.0.1:{free_port()}"
    text = loop_scenario_text(fixture_fmus["sine"].parent, tmp_path / "out", every=5)
    scenario = tmp_path / "loop.toml"
    scenario.write_text(text)
    env_w = dict(os.environ, COSIM_ZENOH_MODE="peer", COSIM_ZENOH_LISTEN=ep, COSIM_ZENOH_CONNECT="")
    env_r = dict(os.environ, COSIM_ZENOH_MODE="peer", COSIM_ZENOH_LISTEN="", COSIM_ZENOH_CONNECT=ep)
    watch = subprocess.Popen(
        [sys.executable, "-m", "cosim.cli", "watch", "--run", "watched", "--duration", "30"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env_w,
    )  # fmt: skip
    try:
        assert "watching cosim/watched/**" in readline_within(watch.stderr, 20)
        time.sleep(0.5)
        runs = {}
        for run_id in ("other", "watched"):  # a concurrent run on the same bus is not seen
            runs[run_id] = subprocess.Popen(
                [sys.executable, "-m", "cosim.cli", "run", str(scenario), "--run-id", run_id,
                 "--out", str(tmp_path / run_id), "--no-progress", "--no-plots"],
                stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env_r,
            )  # fmt: skip
        for p in runs.values():
            assert p.wait(timeout=60) == 0, p.stderr.read()
        time.sleep(1.0)
        watch.send_signal(2)
        out, _ = watch.communicate(timeout=10)
    finally:
        if watch.poll() is None:
            watch.kill()
    lines = [ln.split() for ln in out.splitlines() if ln.strip()]
    assert lines, "watch received nothing"
    keys = {ln[0] for ln in lines}
    assert keys == {"cosim/watched/src/y", "cosim/watched/amp/y", "cosim/watched/integ/y"}
    # every 5th step of 100 plus t = 0: 21 samples per signal (best effort: a sample sent
    # before the routes settle may be lost), values bit-equal to the CSV's
    rd = load_run(tmp_path / "watched")
    for key in keys:
        col = key.split("/", 2)[2].replace("/", ".")
        samples = sorted((float(t), float(v)) for k, t, v in lines if k == key)
        assert 15 <= len(samples) <= 21
        assert len({t for t, _ in samples}) == len(samples)
        assert samples[-1][0] == 1.0
        for t, v in samples:
            i = int(round(t / 0.01))
            assert np.isclose(rd.data[i, 0], t, atol=1e-6)
            assert v == rd.column(col)[i]


def test_the_documented_example_subscriber_reads_the_payload(tmp_path):
    """The subscriber of docs/cosim.md, run as written (Enter replaced by a timer)."""
    import re
    from pathlib import Path

    from cosim.bus import BusConfig, SignalPublisher, open_session

    doc = (Path(__file__).resolve().parent.parent / "docs" / "cosim.md").read_text()
    code = next(b for b in re.findall(r"```python\n(.*?)```", doc, re.S) if "unpack" in b)
    ep = f"tcp/127.0.0.1:{free_port()}"
    code = code.replace("tcp/127.0.0.1:7447", ep)
    code = code.replace('input("press Enter to stop\\n")', "__import__('time').sleep(3)")
    assert "sleep(3)" in code
    script = tmp_path / "example.py"
    script.write_text(code)
    session = open_session(BusConfig(listen=(ep,)))
    try:
        sub = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True)
        time.sleep(1.5)
        pub = SignalPublisher(session, "cosim/docrun/body")
        for k in range(3):
            pub.publish(0.5 * k, {"z": 10.0 + k})
        out, _ = sub.communicate(timeout=20)
    finally:
        session.close()
    assert out.split("\n")[:3] == [f"cosim/docrun/body/z {0.5 * k} {10.0 + k}" for k in range(3)]
