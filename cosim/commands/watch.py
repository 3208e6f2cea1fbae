"""`cosim watch [KEYEXPR]`: subscribe to co-simulation signals on zenoh and print them
(``key  t  value``), or plot them live with --plot.

A watcher started in the middle of a run first gets the run's history so far (the master's
zenoh advanced publishers keep it), then the live samples; one started before the run misses
none of its first samples. With the certificates of `cosim bus certs`, the watch identity
reads only its own runs: `--run RUN` (docs/multihost.md)."""

from __future__ import annotations

import argparse
import sys
import threading
import time
from pathlib import Path

from cosim.commands import about
from cosim.spec.bus import add_config_argument

#: samples kept per plotted signal
PLOT_WINDOW = 20000


def register(subparsers, name: str = "watch") -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        name, help="print or plot the signals flowing on zenoh", description=about(__doc__)
    )
    p.add_argument(
        "keyexpr", nargs="?", default="cosim/**", help="zenoh key expression (default cosim/**)"
    )
    p.add_argument("--run", help="shorthand for the key expression cosim/<RUN>/**")
    p.add_argument("--count", type=int, help="exit after this many samples")
    p.add_argument("--duration", type=float, help="exit after this many seconds")
    p.add_argument("--plot", action="store_true", help="live plot (one line per key)")
    p.add_argument(
        "--plot-file",
        type=Path,
        metavar="PNG",
        help="with --plot: also save the figure to PNG at every redraw and at the end "
        "(works without a display, e.g. MPLBACKEND=Agg)",
    )
    p.add_argument("--mode", choices=("peer", "client"), help="zenoh mode (env COSIM_ZENOH_MODE)")
    p.add_argument("--connect", action="append", help="zenoh endpoint to connect to")
    p.add_argument("--listen", action="append", help="zenoh endpoint to listen on")
    add_config_argument(p)
    from cosim.viewers.live import add_arguments as add_foxglove_arguments

    add_foxglove_arguments(p)  # --foxglove, --port, --host, --topics (docs/mcap.md)
    p.set_defaults(func=main)
    return p


def bus_config(args):
    from dataclasses import replace

    from cosim.bus import BusConfig

    cfg = BusConfig.from_env(BusConfig().with_config_file(args.zenoh_config, "--zenoh-config"))
    changes = {}
    origins = dict(cfg.origins)
    for name in ("mode", "connect", "listen"):
        value = getattr(args, name)
        if value:
            changes[name] = value if name == "mode" else tuple(value)
            origins[name] = f"--{name}"
    return replace(cfg, origins=origins, **changes) if changes else cfg


class Series:
    """The samples received per key (thread-safe), for printing or plotting."""

    def __init__(self, window: int = PLOT_WINDOW):
        self.lock = threading.Lock()
        self.window = window
        self.data: dict[str, tuple[list[float], list[float]]] = {}

    def add(self, key: str, t: float, v: float) -> None:
        with self.lock:
            ts, vs = self.data.setdefault(key, ([], []))
            ts.append(t)
            vs.append(v)
            if len(ts) > 2 * self.window:
                del ts[: -self.window], vs[: -self.window]

    def snapshot(self) -> dict[str, tuple[list[float], list[float]]]:
        with self.lock:
            return {k: (t[-self.window :], v[-self.window :]) for k, (t, v) in self.data.items()}


class LivePlot:
    """One matplotlib line per key against simulation time; ``update`` redraws."""

    def __init__(self, title: str = "", plot_file: Path | None = None):
        import matplotlib.pyplot as plt

        self.plt = plt
        self.fig, self.ax = plt.subplots(figsize=(10, 5))
        self.ax.set_xlabel("simulation time [s]")
        self.ax.set_ylabel("value [signal units]")
        self.ax.set_title(title)
        self.ax.grid(alpha=0.3)
        self.lines: dict = {}
        self.plot_file = plot_file

    def update(self, series: dict[str, tuple[list[float], list[float]]]) -> None:
        for key, (t, v) in series.items():
            order = sorted(range(len(t)), key=t.__getitem__)  # history may arrive late
            if key not in self.lines:
                (self.lines[key],) = self.ax.plot([], [], lw=1, label=key)
                self.ax.legend(fontsize=7, loc="upper left")
            self.lines[key].set_data([t[i] for i in order], [v[i] for i in order])
        self.ax.relim()
        self.ax.autoscale_view()
        self.fig.canvas.draw_idle()
        if self.plot_file is not None:
            self.fig.savefig(self.plot_file, dpi=100)

    @property
    def open(self) -> bool:
        return self.plt.fignum_exists(self.fig.number)

    def pause(self, seconds: float) -> None:
        if self.plt.get_backend().lower() == "agg":
            time.sleep(seconds)  # no window to serve
        else:
            self.plt.pause(seconds)


def main(args) -> int:
    from cosim.bus import check_key_chunk, decode_samples, open_session, signal_subscriber

    if args.count is not None and args.count <= 0:
        raise ValueError(f"--count must be > 0, got {args.count}")
    if args.duration is not None and args.duration <= 0:
        raise ValueError(f"--duration must be > 0 s, got {args.duration}")
    if args.plot_file is not None and not args.plot:
        raise ValueError("--plot-file needs --plot")
    keyexpr = args.keyexpr
    if args.run:
        keyexpr = f"cosim/{check_key_chunk(args.run, '--run')}/**"
    cfg = bus_config(args)
    if args.foxglove:  # the bus bridged to a Foxglove WebSocket server (cosim.viewers.live)
        from cosim.viewers.live import main as foxglove_main

        return foxglove_main(args, cfg, keyexpr)
    session = open_session(cfg)
    if cfg.config and not args.run and keyexpr == "cosim/**":  # (said once the session is up)
        print("cosim watch: note: the watch identity of `cosim bus certs` reads only its runs' "
              "signals (cosim/<run>/**): give --run RUN", file=sys.stderr)  # fmt: skip
    done = threading.Event()
    lock = threading.Lock()
    count = [0]
    series = Series()
    out = sys.stdout

    def on_sample(sample):
        key = str(sample.key_expr)
        data = sample.payload.to_bytes()
        try:  # a batch of samples, time ascending (cosim.bus): one line each
            samples = decode_samples(data)
        except ValueError:
            samples = None
        with lock:
            for t, v in samples if samples is not None else [(None, None)]:
                if done.is_set():
                    return
                if args.plot and t is not None:
                    series.add(key, t, v)
                else:
                    out.write(f"{key}  {t:.6f}  {v:.17g}\n" if t is not None
                              else f"{key}  ({len(data)} bytes)\n")  # fmt: skip
                count[0] += 1
                if args.count is not None and count[0] >= args.count:
                    done.set()
            if not args.plot:
                out.flush()

    sub = signal_subscriber(session, keyexpr, on_sample)
    print(f"watching {keyexpr}", file=sys.stderr, flush=True)
    deadline = None if args.duration is None else time.monotonic() + args.duration
    try:
        if args.plot:
            plot_loop(LivePlot(keyexpr, args.plot_file), series, done, deadline)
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


def plot_loop(plot: LivePlot, series: Series, done: threading.Event, deadline) -> None:
    """Redraw every 0.2 s until ``done``, the deadline or the window is closed."""
    plot.plt.ion()
    try:
        while not done.is_set() and plot.open:
            if deadline is not None and time.monotonic() > deadline:
                break
            plot.update(series.snapshot())
            plot.pause(0.2)
    finally:
        plot.update(series.snapshot())
