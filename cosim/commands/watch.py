"""`cosim watch [KEYEXPR]`: subscribe to co-simulation signals on zenoh and print them
(``key  t  value``), or plot them live with --plot."""

from __future__ import annotations

import argparse
import sys
import threading
import time


def register(subparsers, name: str = "watch") -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        name, help="print or plot the signals flowing on zenoh", description=__doc__.splitlines()[0]
    )
    p.add_argument(
        "keyexpr", nargs="?", default="cosim/**", help="zenoh key expression (default cosim/**)"
    )
    p.add_argument("--run", help="shorthand for the key expression cosim/<RUN>/**")
    p.add_argument("--count", type=int, help="exit after this many samples")
    p.add_argument("--duration", type=float, help="exit after this many seconds")
    p.add_argument("--plot", action="store_true", help="live plot (one line per key)")
    p.add_argument("--mode", choices=("peer", "client"), help="zenoh mode (env COSIM_ZENOH_MODE)")
    p.add_argument("--connect", action="append", help="zenoh endpoint to connect to")
    p.add_argument("--listen", action="append", help="zenoh endpoint to listen on")
    p.set_defaults(func=main)
    return p


def bus_config(args):
    from dataclasses import replace

    from cosim.bus import BusConfig

    cfg = BusConfig.from_env()
    changes = {}
    if args.mode:
        changes["mode"] = args.mode
    if args.connect:
        changes["connect"] = tuple(args.connect)
    if args.listen:
        changes["listen"] = tuple(args.listen)
    return replace(cfg, **changes) if changes else cfg


def main(args) -> int:
    from cosim.bus import check_key_chunk, decode_sample, open_session

    if args.count is not None and args.count <= 0:
        raise ValueError(f"--count must be > 0, got {args.count}")
    if args.duration is not None and args.duration <= 0:
        raise ValueError(f"--duration must be > 0 s, got {args.duration}")
    keyexpr = args.keyexpr
    if args.run:
        keyexpr = f"cosim/{check_key_chunk(args.run, '--run')}/**"
    session = open_session(bus_config(args))
    done = threading.Event()
    lock = threading.Lock()
    count = [0]
    series: dict[str, tuple[list, list]] = {}
    out = sys.stdout

    def on_sample(sample):
        key = str(sample.key_expr)
        data = sample.payload.to_bytes()
        try:
            t, v = decode_sample(data)
            line = f"{key}  {t:.6f}  {v:.17g}"
        except ValueError:
            t = v = None
            line = f"{key}  ({len(data)} bytes)"
        with lock:
            if done.is_set():
                return
            if args.plot and t is not None:
                ts, vs = series.setdefault(key, ([], []))
                ts.append(t)
                vs.append(v)
            else:
                out.write(line + "\n")
                out.flush()
            count[0] += 1
            if args.count is not None and count[0] >= args.count:
                done.set()

    sub = session.declare_subscriber(keyexpr, on_sample)
    print(f"watching {keyexpr}", file=sys.stderr, flush=True)
    deadline = None if args.duration is None else time.monotonic() + args.duration
    try:
        if args.plot:
            _plot_loop(series, lock, done, deadline)
        else:
            while not done.wait(0.1):
                if deadline is not None and time.monotonic() > deadline:
                    break
    except KeyboardInterrupt:
        pass
    finally:
        done.set()
        sub.undeclare()
        session.close()
    return 0


def _plot_loop(series, lock, done, deadline) -> None:
    import matplotlib.pyplot as plt

    plt.ion()
    fig, ax = plt.subplots(figsize=(10, 5))
    lines = {}
    while not done.is_set() and plt.fignum_exists(fig.number):
        if deadline is not None and time.monotonic() > deadline:
            break
        with lock:
            snapshot = {k: (list(t[-5000:]), list(v[-5000:])) for k, (t, v) in series.items()}
        for key, (t, v) in snapshot.items():
            if key not in lines:
                (lines[key],) = ax.plot([], [], lw=1, label=key)
                ax.legend(fontsize=7, loc="upper left")
            lines[key].set_data(t, v)
        ax.relim()
        ax.autoscale_view()
        ax.set_xlabel("simulation time [s]")
        plt.pause(0.2)
