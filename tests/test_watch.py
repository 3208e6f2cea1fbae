"""`cosim watch` receives the signals of a run (local mode publishes too), and only its own."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time

import numpy as np
from conftest import readline_within
from test_master import wait_for_file
from test_master_fixtures import fixture_fmus, loop_scenario_text  # noqa: F401

from cosim.bus import free_port
from cosim.results import load_run


def test_watch_prints_the_signals_of_one_run(fixture_fmus, tmp_path):  # noqa: F811
    """Started before the runs, it misses none of the first samples (the publishers' history
    covers the time the routes take to settle) and sees only its own run."""
    ep = f"tcp/127.0.0.1:{free_port()}"
    text = loop_scenario_text(fixture_fmus["sine"].parent, tmp_path / "out", every=5)
    scenario = tmp_path / "loop.toml"
    scenario.write_text(text)
    env_w = dict(os.environ, COSIM_ZENOH_MODE="peer", COSIM_ZENOH_LISTEN=ep, COSIM_ZENOH_CONNECT="")
    env_r = dict(os.environ, COSIM_ZENOH_MODE="peer", COSIM_ZENOH_LISTEN="", COSIM_ZENOH_CONNECT=ep)
    # every 5th step of 100 plus t = 0: 21 samples for each of the 3 signals
    watch = subprocess.Popen(
        [sys.executable, "-m", "cosim.cli", "watch", "--run", "watched", "--count", "63",
         "--duration", "120"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env_w,
    )  # fmt: skip
    try:
        assert "watching cosim/watched/**" in readline_within(watch.stderr, 20)
        runs = {}
        for run_id in ("other", "watched"):  # a concurrent run on the same bus is not seen
            runs[run_id] = subprocess.Popen(
                [sys.executable, "-m", "cosim.cli", "run", str(scenario), "--run-id", run_id,
                 "--out", str(tmp_path / run_id), "--no-progress", "--no-plots"],
                stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env_r,
            )  # fmt: skip
        for p in runs.values():
            assert p.wait(timeout=60) == 0, p.stderr.read()
        out, _ = watch.communicate(timeout=120)  # it ends by itself after 63 samples
    finally:
        if watch.poll() is None:
            watch.kill()
    lines = [ln.split() for ln in out.splitlines() if ln.strip()]
    keys = {ln[0] for ln in lines}
    assert keys == {"cosim/watched/src/y", "cosim/watched/amp/y", "cosim/watched/integ/y"}
    rd = load_run(tmp_path / "watched")
    for key in keys:
        col = key.split("/", 2)[2].replace("/", ".")
        samples = sorted((float(t), float(v)) for k, t, v in lines if k == key)
        assert [round(t / 0.05) for t, _ in samples] == list(range(21))  # none lost, no twice
        for t, v in samples:
            i = int(round(t / 0.01))
            assert np.isclose(rd.data[i, 0], t, atol=1e-6)
            assert v == rd.column(col)[i]  # bit-equal to the CSV's


def test_a_late_watcher_gets_the_history_then_plots_live(fixture_fmus, tmp_path):  # noqa: F811
    """A watcher that joins once the run has published for a while still gets every sample
    from t = 0 (and a --plot watcher draws them, headless)."""
    from cosim.bus import BusConfig, decode_samples, open_session

    ep = f"tcp/127.0.0.1:{free_port()}"
    text = loop_scenario_text(fixture_fmus["sine"].parent, tmp_path / "out", every=500,
                              stop=400.0, step=0.001)  # fmt: skip
    scenario = tmp_path / "loop.toml"
    scenario.write_text(text)
    env_r = dict(os.environ, COSIM_ZENOH_MODE="peer", COSIM_ZENOH_LISTEN=ep, COSIM_ZENOH_CONNECT="")
    env_w = dict(os.environ, COSIM_ZENOH_MODE="peer", COSIM_ZENOH_LISTEN="", COSIM_ZENOH_CONNECT=ep,
                 MPLBACKEND="Agg")  # fmt: skip
    ready = tmp_path / "stepping"
    run = subprocess.Popen(
        [sys.executable, "-m", "cosim.cli", "run", str(scenario), "--run-id", "late",
         "--out", str(tmp_path / "late"), "--no-progress", "--no-plots",
         "--ready-file", str(ready)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env_r,
    )  # fmt: skip
    probe = None
    try:
        wait_for_file(ready, run, timeout=120)
        # a plain subscriber sees live samples only: wait until one is past t = 2 s
        probe = open_session(BusConfig(connect=(ep,)))
        seen = threading.Event()
        sub = probe.declare_subscriber(
            "cosim/late/src/y",
            lambda s: decode_samples(s.payload)[-1][0] >= 2.0 and seen.set(),  # a batch's last
        )
        assert seen.wait(120), "the run published nothing past t = 2 s"
        sub.undeclare()
        watch = subprocess.run(
            [sys.executable, "-m", "cosim.cli", "watch", "cosim/late/src/y", "--count", "5",
             "--duration", "120"],
            capture_output=True, text=True, timeout=180, env=env_w,
        )  # fmt: skip
        png = tmp_path / "live.png"
        plot = subprocess.run(
            [sys.executable, "-m", "cosim.cli", "watch", "--run", "late", "--plot",
             "--plot-file", str(png), "--count", "12", "--duration", "120"],
            capture_output=True, text=True, timeout=180, env=env_w,
        )  # fmt: skip
    finally:
        if probe is not None:
            probe.close()
        run.send_signal(2)
        try:
            run.wait(timeout=60)
        except subprocess.TimeoutExpired:
            run.kill()
    assert watch.returncode == 0, watch.stderr
    times = [float(ln.split()[1]) for ln in watch.stdout.splitlines() if ln.strip()]
    assert times == [0.0, 0.5, 1.0, 1.5, 2.0]  # the history, from the start, in order
    assert plot.returncode == 0, plot.stderr
    assert png.is_file() and png.stat().st_size > 10_000


def test_live_plot_draws_one_line_per_signal_in_time_order(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    from cosim.commands.watch import LivePlot, Series

    series = Series(window=100)
    for k in (3, 1, 2, 0):  # history and live samples may interleave
        series.add("cosim/r/a/x", k * 0.1, float(k * k))
    series.add("cosim/r/b/y", 0.0, -1.0)
    plot = LivePlot("cosim/r/**", tmp_path / "p.png")
    plot.update(series.snapshot())
    lines = {ln.get_label(): ln for ln in plot.ax.lines}
    assert set(lines) == {"cosim/r/a/x", "cosim/r/b/y"}
    t, v = lines["cosim/r/a/x"].get_data()
    assert list(t) == [0.0, 0.1, 0.2, 0.30000000000000004] and list(v) == [0.0, 1.0, 4.0, 9.0]
    assert plot.ax.get_xlabel() == "simulation time [s]"
    assert (tmp_path / "p.png").is_file()
    for k in range(300):  # the window keeps the latest samples
        series.add("cosim/r/b/y", 1.0 + k, float(k))
    t, _ = series.snapshot()["cosim/r/b/y"]
    assert len(t) == 100 and t[-1] == 300.0


def test_the_documented_example_subscriber_reads_the_payload(tmp_path):
    """The plain subscriber of docs/cosim.md, run as written (it stops on Enter). A plain
    subscriber gets live samples only: publish until it has printed three."""
    import queue
    import re
    from pathlib import Path

    from cosim.bus import BusConfig, SignalPublisher, open_session

    doc = (Path(__file__).resolve().parent.parent / "docs" / "cosim.md").read_text()
    code = next(b for b in re.findall(r"```python\n(.*?)```", doc, re.S) if "unpack" in b)
    ep = f"tcp/127.0.0.1:{free_port()}"
    default = 'f"unixsock-stream//tmp/cosim-bus-{os.getuid()}/bus.sock"'
    assert default in code and "input(" in code  # the user's default bus, as documented
    script = tmp_path / "example.py"
    script.write_text(code.replace(default, repr(ep)))
    session = open_session(BusConfig(listen=(ep,)))
    sub = subprocess.Popen([sys.executable, "-u", str(script)], stdin=subprocess.PIPE,
                           stdout=subprocess.PIPE, text=True)  # fmt: skip
    lines: queue.Queue = queue.Queue()
    reader = threading.Thread(target=lambda: [lines.put(x) for x in sub.stdout], daemon=True)
    reader.start()
    got = []
    try:
        pub = SignalPublisher(session, "cosim/docrun/body")
        deadline = time.monotonic() + 60
        k = 0
        while len(got) < 3 and time.monotonic() < deadline:
            pub.publish(0.5 * k, {"z": 10.0 + k})
            k += 1
            try:
                line = lines.get(timeout=0.1)
            except queue.Empty:
                continue
            if line.startswith("cosim/"):
                got.append(line.strip())
        sub.stdin.write("\n")
        sub.stdin.flush()
        sub.wait(timeout=30)
    finally:
        if sub.poll() is None:
            sub.kill()
        session.close()
    assert len(got) >= 3, got
    for line in got:
        key, t, v = line.split()
        assert key == "cosim/docrun/body/z" and float(v) == 10.0 + float(t) / 0.5
