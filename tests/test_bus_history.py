"""The history process beside the master (``cosim.run.history``): it serves a late joiner the
run from t = 0; killed in the middle of the run, the run goes on (status ok, the same rows),
says so once and notes it in run.json, and its signals keep reaching a live subscriber from
the master itself; a history process that cannot start changes nothing but the note. The same
against a slowed router, a flood of history queries and every step published, across network
namespaces: tests/test_multihost.py."""

from __future__ import annotations

import contextlib
import os
import signal
import threading
from pathlib import Path

import pytest
from conftest import wait_for
from test_publish_batch import Collector, _scenario

from cosim.bus import free_port, open_session, signal_subscriber
from cosim.run import RunSession
from cosim.run.history import PROCESS_NAME, HistoryBus
from cosim.spec.bus import BusConfig

KEY = "g1/y"


@pytest.fixture
def connected(monkeypatch):
    """Something for the run's session to connect to (a peer listening on loopback, as a
    router would): a master whose session connected somewhere has a history process
    (``RunSession._history_bus``)."""
    ep = f"tcp/127.0.0.1:{free_port()}"
    peer = open_session(BusConfig(listen=(ep,)))
    monkeypatch.setenv("COSIM_ZENOH_CONNECT", ep)
    yield ep
    peer.close()


def _history_children() -> list[int]:
    """The history processes this process spawned (``cosim.run.history.PROCESS_NAME`` in their
    command line)."""
    pids = []
    for task in Path(f"/proc/{os.getpid()}/task").iterdir():
        try:
            children = (task / "children").read_text().split()
        except OSError:
            continue
        for pid in children:
            try:
                cmd = Path(f"/proc/{pid}/cmdline").read_bytes()
            except OSError:
                continue
            if PROCESS_NAME.encode() in cmd:
                pids.append(int(pid))
    return pids


class Hold:
    """A row sink that holds the run once at a point >= ``at`` (the stepping thread)."""

    def __init__(self, at: int):
        self.at, self.held, self.release = at, threading.Event(), threading.Event()
        self.point = -1

    def open(self, record):
        pass

    def rows(self, record, start, stop):
        if stop - 1 >= self.at and not self.held.is_set():
            self.point = stop - 1
            self.held.set()
            assert self.release.wait(60), "the test did not release the run"

    def close(self, record):
        self.release.set()


@contextlib.contextmanager
def held_run(session, run: str, hold: Hold):
    """``session`` steps run ``run`` in a thread with ``hold`` as its sink; yields, once the run
    is held, the dict its record lands in (key ``record``, when the run ends); on the way out
    releases the run and waits for the thread."""
    out: dict = {}
    th = threading.Thread(target=lambda: out.update(record=session.run(run_id=run,
                                                                        sinks=[hold])),
                          daemon=True)  # fmt: skip
    th.start()
    try:
        assert hold.held.wait(60), f"the run never reached point {hold.at}"
        yield out
    finally:
        hold.release.set()
        th.join(60)


def _points(got: Collector, key: str, step: float) -> list[int]:
    return [round(t / step) for t, _ in got.samples.get(key, [])]


def test_a_late_joiner_gets_t0_from_the_history_process_and_its_death_changes_no_result(
    tmp_path, capsys, connected
):
    sc = _scenario(tmp_path, stop=20.0, every=1, history=5000)  # 2 001 points, all kept
    run = f"hist-{os.getpid()}"
    key = f"cosim/{run}/{KEY}"
    early, late = Collector(), Collector()
    hold = Hold(1200)
    err: list[str] = []

    def stderr_has(text: str) -> bool:
        err.append(capsys.readouterr().err)
        return text in "".join(err)

    with RunSession(sc) as s:
        bus = s.bus()
        subs = [signal_subscriber(bus, f"cosim/{run}/**", early)]
        other = None
        try:
            with held_run(s, run, hold) as out:
                [pid] = _history_children()
                # a late joiner in a session of its own: the run so far, from t = 0
                other = open_session(s.bus_config)
                subs.append(signal_subscriber(other, f"cosim/{run}/**", late))
                wait_for(lambda: late.count(key) and late.count(key) == early.count(key),
                         what="the late joiner's history")  # fmt: skip
                assert _points(late, key, sc.step)[0] == 0
                assert late.samples[key] == early.samples[key]
                before = early.count(key)
                os.kill(pid, signal.SIGKILL)
                wait_for(lambda: stderr_has("stopped at t ="), what="the master's warning")
        finally:
            for sub in subs:
                sub.undeclare()
            if other is not None:
                other.close()
    record = out["record"]
    assert record.status == "ok", record.error
    history = record.stats["history"]
    assert history["stopped"] == "killed by SIGKILL", history
    assert history["stopped_at_s"] == sc.point(hold.point)
    text = "".join(err) + capsys.readouterr().err
    lines = [ln for ln in text.splitlines() if "the history of run" in ln]
    assert len(lines) == 1 and "the run goes on" in lines[0] and str(pid) in lines[0], text
    # the same rows as a run that does not publish
    with RunSession(sc) as s:
        quiet = s.run(run_id=f"{run}-quiet", publish_every=0)
    assert quiet.data.tobytes() == record.data.tobytes()
    # after the kill the master published live itself: every point after the hold, once, in
    # order, to the last one, each the row's own bits
    got = _points(early, key, sc.step)
    assert got == sorted(set(got)) and got[-1] == sc.n_steps
    assert set(range(hold.point + 1, sc.n_steps + 1)) <= set(got)
    assert len(got) > before
    col = record.column("g1.y")
    assert all(v == col[k] for k, (_, v) in zip(got, early.samples[key], strict=True))
    wait_for(lambda: _history_children() == [], what="the history process gone")


def test_a_history_process_that_cannot_start_leaves_the_run_live(tmp_path, monkeypatch, capsys,
                                                                 connected):
    """Its bus refused (here: a zenoh config file that is not there): the master does not wait
    for it, publishes live itself and notes why."""
    sc = _scenario(tmp_path, stop=2.0, every=1, history=100)
    missing = tmp_path / "missing.json5"
    monkeypatch.setattr(HistoryBus, "of", classmethod(
        lambda cls, cfg, listen=(): cls("peer", (), str(missing))))  # fmt: skip
    run = f"hist-bad-{os.getpid()}"
    got = Collector()
    with RunSession(sc) as s:
        sub = signal_subscriber(s.bus(), f"cosim/{run}/**", got)
        record = s.run(run_id=run)
        wait_for(lambda: got.count(f"cosim/{run}/{KEY}") == sc.n_steps + 1,
                 what="every point, live")  # fmt: skip
        sub.undeclare()
    assert record.status == "ok"
    stopped = record.stats["history"]["stopped"]
    assert stopped.startswith("exit code 5: cosim history: error: ") and str(missing) in stopped
    # it never served; its end noted when the master saw it (the stepping does not wait)
    assert "ready_s" not in record.stats["history"]
    assert 0 <= record.stats["history"]["stopped_at_s"] <= sc.stop_time
    assert capsys.readouterr().err.count("the history of run") == 1


def test_raw_batches_round_trip_and_a_malformed_one_is_refused_in_one_line():
    """The master's puts for its history process (``cosim.bus.raw_header`` + the signals'
    batches): each signal's batch back with its name, bit for bit; a payload that is not one
    is refused in one line."""
    import struct

    from cosim.bus import raw_header, unpack_raw

    keys = ["body/x", "body/y", "motor_1/i"]
    batches = [struct.pack("<4d", 0.0, k + 0.1, 0.001, k - 0.2) for k in range(3)]
    assert unpack_raw(raw_header(keys) + b"".join(batches)) == list(zip(keys, batches,
                                                                        strict=True))  # fmt: skip
    for bad, why in ((b"\x01", "no header"), (struct.pack("<I", 3) + b"{x}", "not JSON"),
                     (raw_header(keys) + b"".join(batches)[:-8], "16-byte samples")):  # fmt: skip
        with pytest.raises(ValueError, match=why) as exc:
            unpack_raw(bad)
        assert "\n" not in str(exc.value)


def test_a_session_that_only_listens_keeps_the_history_in_the_master(tmp_path):
    """The default bus (the master's own socket, nothing connected): no history process; a
    late joiner gets the run from t = 0 from the master's own advanced publishers."""
    sc = _scenario(tmp_path, stop=2.0, every=1, history=500)
    run = f"hist-local-{os.getpid()}"
    key = f"cosim/{run}/{KEY}"
    late = Collector()
    hold = Hold(150)
    with RunSession(sc) as s:
        other = None
        try:
            with held_run(s, run, hold) as out:
                assert s.connected == () and _history_children() == []
                other = open_session(s.bus_config)
                sub = signal_subscriber(other, f"cosim/{run}/**", late)
                wait_for(lambda: late.count(key) >= 128, what="the late joiner's history")
                assert _points(late, key, sc.step)[:128] == list(range(128))
                sub.undeclare()
        finally:
            if other is not None:
                other.close()
    record = out["record"]
    assert record.status == "ok" and "history" not in record.stats
