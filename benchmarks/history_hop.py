"""What the history process (``cosim.run.history``) adds to a live viewer's latency: the
time from the master's put of a batch to a subscriber's receipt of it,

- ``direct``: the master's own advanced publisher on the public key (the layout without a
  history process), and
- ``history``: the master's plain publisher on ``cosim/<run>/@raw/...``, republished by the
  history process on the public key (the layout of ``cosim run``),

the master's session and the subscriber's each of their own in this process (one clock),
the history process a process of its own, on the user's default bus (Unix sockets, peers);
runs in the order A B B A ..., a 1 KiB payload (a batch of 64 samples) every ``--period`` s.
Prints the median and 99th percentile of each kind and their difference, with the load.

    .venv/bin/python benchmarks/history_hop.py [--rounds 4] [--puts 300] [--period 0.005]
"""

from __future__ import annotations

import argparse
import os
import statistics
import threading
import time


def measure(kind: str, run: str, puts: int, period: float) -> list[float]:
    from cosim.bus import SignalPublisher, close_session, open_session, signal_subscriber
    from cosim.run.history import HistoryBus, HistoryProcess
    from cosim.spec.bus import BusConfig

    cfg = BusConfig()
    master, viewer = open_session(cfg), open_session(cfg)
    sent: dict[int, float] = {}
    lat: list[float] = []
    lock = threading.Lock()
    done = threading.Event()

    def on_sample(sample) -> None:
        now = time.perf_counter()
        i = int.from_bytes(sample.payload.to_bytes()[:4], "little")
        with lock:
            t = sent.pop(i, None)
            if t is not None:
                lat.append(now - t)
                if len(lat) >= puts:
                    done.set()

    sub = signal_subscriber(viewer, f"cosim/{run}/**", on_sample)
    hp = None
    try:
        if kind == "history":
            hp = HistoryProcess(HistoryBus("peer", ()), run, 100)
            pub = SignalPublisher(master, f"cosim/{run}/@raw/body").publisher("x")
            if not hp.wait_ready(pub):
                raise RuntimeError(f"the history process did not start: {hp.reason()}")
        else:
            pub = SignalPublisher(master, f"cosim/{run}/body", history=100).publisher("x")
        # until the viewer hears the publisher (its subscription has reached it)
        warm = time.monotonic() + 10
        while not lat and time.monotonic() < warm:
            with lock:
                sent[0] = time.perf_counter()
            pub.put((0).to_bytes(4, "little") + bytes(1020))
            time.sleep(0.05)
        with lock:
            lat.clear()
            sent.clear()
        for i in range(1, puts + 1):
            with lock:
                sent[i] = time.perf_counter()
            pub.put(i.to_bytes(4, "little") + bytes(1020))
            time.sleep(period)
        done.wait(10)
    finally:
        sub.undeclare()
        if hp is not None:
            hp.end(master)
        close_session(viewer)
        close_session(master)
    return lat


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--puts", type=int, default=300)
    ap.add_argument("--period", type=float, default=0.005)
    args = ap.parse_args()
    if args.rounds < 1 or args.puts < 1 or args.period <= 0:
        ap.error("--rounds and --puts must be >= 1, --period > 0")
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    got: dict[str, list[float]] = {"direct": [], "history": []}
    kinds = ("direct", "history")
    for r in range(args.rounds):
        for kind in kinds if r % 2 == 0 else kinds[::-1]:
            lat = measure(kind, f"hop-{os.getpid()}-{r}-{kind}", args.puts, args.period)
            got[kind].extend(lat)
            print(f"  {kind:8s} {len(lat)} samples, median {statistics.median(lat) * 1e6:7.0f} us",
                  flush=True)  # fmt: skip
    q = {k: (statistics.median(v), statistics.quantiles(v, n=100)[98]) for k, v in got.items()}
    for k, (m, p99) in q.items():
        print(f"{k:8s}: median {m * 1e6:.0f} us, p99 {p99 * 1e6:.0f} us ({len(got[k])} samples)")
    print(f"the extra hop: median +{(q['history'][0] - q['direct'][0]) * 1e6:.0f} us, "
          f"p99 +{(q['history'][1] - q['direct'][1]) * 1e6:.0f} us; load average "
          f"{os.getloadavg()[0]:.2f}")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
