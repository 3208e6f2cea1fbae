"""The master publishes each signal's samples in batches (``cosim.bus``'s payload: n x 16-byte
``<dd`` samples, time ascending): every publishing point reaches a subscriber exactly once, in
order, bit for bit the recorded row, across batch boundaries, at an event and at the run's
end (a full end, a stop); a late joiner gets the history the scenario asks for, in seconds of
signal, not more batches than that."""

from __future__ import annotations

import math
import struct
import threading

import numpy as np
import pytest
from conftest import wait_for

from cosim.bus import BATCH, decode_sample, decode_samples, encode_samples, signal_subscriber
from cosim.run import RunSession
from cosim.run.master import SignalBatches
from cosim.spec import parse_scenario

# two gains in a ring (the project's `gain` FMU): y1 = 0.5 u1 + 1, y2 = -0.8 u2 + 0.25
RING = """
name = "batch_ring"
step = 0.01
stop_time = {stop}
connections = ["g1.y -> g2.u", "g2.y -> g1.u"]
record = ["g1.y", "g2.y"]
{events}
[bus]
publish_every = {every}
history = {history}
[components.g1]
kind = "gain"
parameters = {{ k = 0.5, offset = 1.0 }}
[components.g2]
kind = "gain"
parameters = {{ k = -0.8, offset = 0.25 }}
"""
OVERRIDE = """
[[events]]
at = 5.0
override = { "g1.u" = 2.0 }
duration = 1.0
"""
STOP = """
[[events]]
at = 7.777
stop = true
"""
KEYS = ("g1/y", "g2/y")


def _scenario(tmp_path, stop=20.0, every=1, history=100, events=""):
    path = tmp_path / "ring.toml"
    path.write_text(RING.format(stop=stop, every=every, history=history, events=events))
    return parse_scenario(path.read_text(), path)


class Collector:
    """Each key's samples in arrival order (a callback of zenoh's threads)."""

    def __init__(self):
        self.lock = threading.Lock()
        self.samples: dict[str, list[tuple[float, float]]] = {}
        self.puts: dict[str, list[tuple[float, float]]] = {}  # each put's first, last time
        self.events: list[str] = []

    def __call__(self, sample) -> None:
        key = str(sample.key_expr)
        with self.lock:
            if key.endswith("/@event"):
                self.events.append(sample.payload.to_bytes().decode())
                return
            got = decode_samples(sample.payload)
            self.samples.setdefault(key, []).extend(got)
            self.puts.setdefault(key, []).append((got[0][0], got[-1][0]))

    def count(self, key: str) -> int:
        with self.lock:
            return len(self.samples.get(key, ()))


def _bits(x: float) -> bytes:
    return struct.pack("<d", x)


def _check_points(record, run: str, got: Collector, points: list[int]) -> None:
    """Every key has exactly ``points``, in order, each the row's own float64 bits."""
    for key in KEYS:
        col = record.column(key.replace("/", "."))
        samples = got.samples[f"cosim/{run}/{key}"]
        assert [round(t / record.step) for t, _ in samples] == points  # once each, in order
        for (t, v), k in zip(samples, points, strict=True):
            assert _bits(t) == _bits(record.data[k, 0]) and _bits(v) == _bits(col[k])
        sizes = [round((b - a) / record.step) + 1 for a, b in got.puts[f"cosim/{run}/{key}"]]
        assert max(sizes) <= BATCH * (points[1] - points[0])


def test_batches_keep_every_point_once_in_order_with_its_bits():
    """``SignalBatches`` alone: chunks of any length, points on and off batch boundaries,
    values with unusual bits (-0.0, NaN with a payload, inf, subnormal), flushes by batch,
    by wall time and at the end."""
    nan = struct.unpack("<d", struct.pack("<Q", 0x7FF8_0000_DEAD_BEEF))[0]
    rng = np.random.default_rng(7)
    n, every, batch = 1000, 3, 16
    data = np.empty((n + 1, 3))
    data[:, 0] = np.arange(n + 1) * 0.25
    data[:, 1:] = rng.normal(size=(n + 1, 2))
    data[10, 1], data[11, 1], data[12, 2], data[13, 2] = -0.0, nan, -math.inf, 5e-324
    for wall in (None, 0.0):  # a batch when full / every due() (a paced run's wall time)
        puts: list[list[bytes]] = [[], []]
        b = SignalBatches([puts[0].append, puts[1].append], [1, 2], data, every, batch, wall)
        b.reached(-1, 0)
        k = 0
        while k < n:
            m = int(min(rng.integers(1, 40), n - k))
            b.reached(k, k + m)
            k += m
            b.due(k == n)
            assert len(b.pending) < batch
            if wall == 0.0:
                assert b.pending == []
        assert b.pending == []
        points = list(range(0, n + 1, every))
        for j, payloads in enumerate(puts):
            assert all(0 < len(p) <= 16 * batch and len(p) % 16 == 0 for p in payloads)
            samples = [s for p in payloads for s in decode_samples(p)]
            assert len(samples) == len(points)
            for (t, v), k in zip(samples, points, strict=True):
                assert _bits(t) == _bits(data[k, 0]) and _bits(v) == _bits(data[k, 1 + j])
        if wall is None:  # full batches, the rest at the end
            assert [len(p) // 16 for p in puts[0]][:-1] == [batch] * (len(points) // batch)


def test_a_stall_puts_the_points_of_the_steps_done():
    """The watchdog's ``stalled(completed)``: the points noted and those of the hung chunk's
    completed steps go out, once; a chunk that ends after all notes nothing twice."""
    data = np.arange(200.0).reshape(100, 2)
    puts: list[bytes] = []
    b = SignalBatches([puts.append], [1], data, 5, 64)
    b.reached(-1, 0)
    b.reached(0, 42)  # points 0, 5, .., 40 pending
    b.stalled(57)  # the hung chunk from 42 completed up to row 57
    assert [round(t) for t, _ in decode_samples(b"".join(puts))] == list(range(0, 111, 10))
    b.reached(42, 60)  # the stepping thread comes back: only 60 is new
    b.flush()
    assert [t for t, _ in decode_samples(puts[-1])] == [120.0]


def test_payload_is_a_batch_of_samples():
    samples = [(0.0, 1.5), (0.02, -0.0), (0.04, math.inf)]
    payload = encode_samples(samples)
    assert payload == b"".join(struct.pack("<dd", t, v) for t, v in samples)
    assert decode_samples(payload) == samples
    assert decode_samples(payload[:16]) == [(0.0, 1.5)] == [decode_sample(payload[:16])]
    for bad in (b"", b"\0" * 8, b"\0" * 24):
        with pytest.raises(ValueError, match=rf"multiple of 16 bytes .*got {len(bad)}$"):
            decode_samples(bad)
    with pytest.raises(ValueError, match="decode_samples"):
        decode_sample(payload)


@pytest.mark.parametrize("backend", ["native", "python"])
def test_a_run_publishes_every_point_once_and_a_late_joiner_gets_its_history(tmp_path, backend):
    """2 001 points (not a multiple of the batch), an override from point 500 to 600: a
    subscriber from the start gets each point once, in order, bit-equal to the rows, a batch
    ending at each event; one that joins while the run is held at a point >= 1 200 gets at
    least the scenario's 100 samples of history (the last whole batches), not the run from
    t = 0, then the rest, each once."""
    sc = _scenario(tmp_path, events=OVERRIDE)
    run = f"batch-{backend}"
    early, late = Collector(), Collector()
    held, release = threading.Event(), threading.Event()
    at_hold: list[int] = []

    class Hold:  # a row sink that holds the run once at a point >= 1 200 (the stepping thread)
        def open(self, record):
            pass

        def rows(self, record, start, stop):
            if stop - 1 >= 1200 and not held.is_set():
                at_hold.append(stop - 1)
                held.set()
                assert release.wait(60), "the late joiner did not join"

        def close(self, record):
            release.set()

    out: dict = {}
    with RunSession(sc) as s:
        bus = s.bus()
        subs = [signal_subscriber(bus, f"cosim/{run}/**", early),
                bus.declare_subscriber(f"cosim/{run}/@event", early)]  # fmt: skip
        th = threading.Thread(target=lambda: out.update(record=s.run(
            backend=backend, run_id=run, sinks=[Hold()])), daemon=True)  # fmt: skip
        th.start()
        try:
            assert held.wait(60), "the run never reached point 1 200"
            # what the early subscriber has when the run is held: the batches put so far
            # (the events flushed the points up to 500 and to 600, whole batches after)
            flushed = 600 + (at_hold[0] - 600) // BATCH * BATCH  # the last point put
            for key in KEYS:
                wait_for(lambda k=key: early.count(f"cosim/{run}/{k}") >= flushed + 1, 30,
                         f"the batches up to point {flushed}")  # fmt: skip
            subs.append(signal_subscriber(bus, f"cosim/{run}/**", late))
            for key in KEYS:  # its history arrives (a query of each publisher's cache)
                wait_for(lambda k=key: late.count(f"cosim/{run}/{k}") >= 100, 30,
                         "the late joiner's history")  # fmt: skip
        finally:
            release.set()
            th.join(60)
        record = out["record"]
        assert record.ok and record.steps_done == 2000
        for key in KEYS:
            for c in (early, late):
                wait_for(lambda c=c, k=key: c.samples[f"cosim/{run}/{k}"][-1][0] == 20.0, 30,
                         "the run's last point")  # fmt: skip
        for sub in subs:
            sub.undeclare()
    _check_points(record, run, early, list(range(2001)))
    # the override's start (point 500) and end (600) each ended a batch: the samples up to
    # an event are put before it (zenoh may deliver keys in another order)
    assert len(early.events) == 2
    for key in KEYS:
        ends = [round(b / 0.01) for _, b in early.puts[f"cosim/{run}/{key}"]]
        assert 500 in ends and 600 in ends
    for key in KEYS:
        times = [round(t / 0.01) for t, _ in late.samples[f"cosim/{run}/{key}"]]
        first = times[0]
        assert times == list(range(first, 2001))  # contiguous to the end, none twice
        # at least 100 samples of history before the hold, not the run from t = 0
        assert 0 < first <= flushed - 99, (first, flushed)
        assert flushed + 1 - first <= 100 + 2 * BATCH  # whole batches, one more


@pytest.mark.parametrize("every", [1, 7])
def test_a_stopped_run_publishes_up_to_its_last_point(tmp_path, every):
    """A stop event at t = 7.777 s (point 778, inside a batch): every point up to it, once;
    with publishing every 7th step too (points off the batch grid)."""
    sc = _scenario(tmp_path, stop=10.0, every=every, events=STOP)
    run = f"batch-stop-{every}"
    got = Collector()
    points = list(range(0, 779, every))
    with RunSession(sc) as s:
        sub = signal_subscriber(s.bus(), f"cosim/{run}/**", got)
        record = s.run(backend="native", run_id=run)
        assert record.status == "stopped-by-event" and record.steps_done == 778
        for key in KEYS:
            wait_for(lambda k=key: got.count(f"cosim/{run}/{k}") >= len(points), 30,
                     "every point up to the stop")  # fmt: skip
        sub.undeclare()
    _check_points(record, run, got, points)
