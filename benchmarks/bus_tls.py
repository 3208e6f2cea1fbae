"""What mutual TLS and the router's access control cost the lockstep: the quad_cube mission
with its seven nodes (one process each), all of them and the master clients of one zenoh
router (``python -m cosim.bus router``) on loopback, alternately

- ``tcp``: plain TCP, no access control (the router of the compose file), and
- ``tls``: the identities of ``cosim bus certs`` (mTLS, the router's default-deny policy),
- ``tls-noacl``: the same certificates with the router's access control switched off (what
  TLS alone costs),

in the order A B C C B A ... so that a drift of the machine's load cancels out. Per run: the
lockstep rate (macro steps per second of stepping, ``run.json``'s metrics) and the start-up
time (launching router, nodes and master until the first step: the master's
``--ready-file``). Also, as the single-machine reference, the default deployment (``cosim run
--distributed``: peers on loopback, nodes spawned by the master). Then the ratios tls / tcp
and tls-noacl / tcp (median of the ratios of the runs of one round; the goal is >= 0.85 for
tls's lockstep rate). Results bitwise equal between all runs are checked too.

With ``--flood Q`` it compares instead

- ``tls``: as above, and
- ``tls-flood``: the same while a client with the read-only ``watch`` identity asks for the
  run's signal history Q times a second and puts 16 MiB on ``@ctl/done/motor_1`` every 0.1 s
  (tests/bus_intruder.py; the router holds history queries to its rate and drops the puts),

- ``tls-flood-capped``: the same flood with the flooder's CPU capped (``--flooder-cpu``
  cores, default 0.1: a cgroup's quota, v2 ``cpu.max`` or v1 ``cpu.cfs_quota_us``; needs
  root): a model of a flooder on another host, whose own CPU is not the run's; printed
  beside the uncapped figure, never instead of it, with the flood it still achieved;
- ``tls-bytes`` (``--bytes-control``): tls while a plain TCP pair on loopback moves 16 MiB
  every 0.1 s, no zenoh: what the puts' bytes alone cost the machine,

the goal being a lockstep rate (the real-time factor, steps per second of a fixed step) of
tls-flood within 20 % of tls (ratio >= 0.8) and results bitwise equal. Each flooded run also
reports, over its stepping, the CPU of the master, its history process (``cosim.run.history``:
it answers the history queries), the router and the flooder (cores, from /proc), the bytes
the router received (the kernel's per-connection counts) and the flood's achieved queries,
replies and puts per second.

    .venv/bin/python benchmarks/bus_tls.py [--pairs 3] [--stop-time 4] [--flood 100]
        [--no-flood-puts] [--flooder-cpu 0.1] [--bytes-control] [--publish-every 1]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SCENARIO = "quad_cube"
#: the flooder's CPU in the tls-flood-capped runs, cores (a cgroup's quota)
FLOODER_CPU = 0.1


def _cosim(*args: str) -> list[str]:
    return [sys.executable, "-m", "cosim.cli", *args]


def _tail(path: Path, lines: int = 6) -> str:
    text = path.read_text(errors="replace") if path.exists() else "(no log)"
    return " | ".join(text.strip().splitlines()[-lines:])


def _wait(pred, timeout: float, what: str, watched: dict[str, tuple] | None = None) -> None:
    """Until ``pred()``; fails naming ``what`` after ``timeout`` s, or at once naming a
    process of ``watched`` (name -> (process, its log)) that ended, with its log's end."""
    deadline = time.monotonic() + timeout
    while not pred():
        for name, (proc, log) in (watched or {}).items():
            if proc.poll() is not None:
                raise RuntimeError(f"{name} ended ({proc.returncode}) before {what}: "
                                   f"{_tail(log)}")  # fmt: skip
        if time.monotonic() > deadline:
            ends = "; ".join(f"{n}: {_tail(log, 2)}" for n, (_, log) in (watched or {}).items())
            raise RuntimeError(f"{what} not reached within {timeout:g} s ({ends})")
        time.sleep(0.01)


def _ready_line(log: Path, text: str):
    return lambda: log.exists() and text in log.read_text(errors="replace")


_TICK = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid: int) -> float | None:
    """CPU seconds (user + system, all threads, and its children it waited for: a compiler
    it ran, as ``wait4`` counts them) of process ``pid`` so far, from /proc; None once it is
    gone."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = stat[stat.rindex(")") + 2:].split()  # after "pid (comm) "
    return sum(int(f) for f in fields[11:15]) / _TICK  # utime, stime, cutime, cstime


def history_child(pid: int) -> int | None:
    """The history process (``cosim.run.history``) the master ``pid`` spawned."""
    from cosim.run.history import PROCESS_NAME

    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            children = (task / "children").read_text().split()
        except OSError:
            continue
        for child in children:
            try:
                cmd = Path(f"/proc/{child}/cmdline").read_bytes()
            except OSError:
                continue
            if PROCESS_NAME.encode() in cmd:
                return int(child)
    return None


def received(port: int, ns: Netns | None = None) -> dict[str, int] | None:
    """Bytes received so far on each established TCP connection of local port ``port`` (the
    router's: every client's traffic into it, the flood's included), by peer address, from
    the kernel's ``tcp_info`` (``ss``); None without ``ss``."""
    try:
        cmd = ["ss", "-tinH", f"( sport = :{port} )"]
        out = subprocess.run(ns.wrap(cmd) if ns else cmd, capture_output=True, text=True,
                             timeout=10).stdout  # fmt: skip
    except (OSError, subprocess.TimeoutExpired):
        return None
    got, peer = {}, None
    for line in out.splitlines():
        if not line[:1].isspace():  # "ESTAB 0 0 local peer"
            fields = line.split()
            peer = fields[4] if len(fields) > 4 else None
        m = re.search(r"bytes_received:(\d+)", line)
        if m and peer:
            got[peer] = int(m.group(1))
    return got


def wait_usage(proc: subprocess.Popen, timeout: float, sample=None) -> tuple[int, float]:
    """Wait for ``proc`` to end (calling ``sample()`` meanwhile); its exit code and CPU
    seconds (``wait4``'s resource use: its own and its children's it waited for)."""
    deadline = time.monotonic() + timeout
    while True:
        if sample is not None:
            sample()
        pid, status, ru = os.wait4(proc.pid, os.WNOHANG)
        if pid:
            proc.returncode = os.waitstatus_to_exitcode(status)
            return proc.returncode, ru.ru_utime + ru.ru_stime
        if time.monotonic() > deadline:
            raise RuntimeError(f"{proc.args[:4]} did not end within {timeout:g} s")
        time.sleep(0.01)


class CpuCap:
    """A cgroup whose processes get at most ``cores`` CPUs (cgroup v2 ``cpu.max``, else v1
    ``cpu.cfs_quota_us`` / ``cpu.cfs_period_us``): the flooder of the capped runs, a model of
    one on another host whose own CPU is not the run's. ``reason`` says why there is none
    (needs root and a cpu controller)."""

    PERIOD_US = 100_000

    def __init__(self, cores: float):
        self.cores, self.path, self.reason = cores, None, ""
        name = f"cosim-bench-flooder-{os.getpid()}"
        v2 = [Path("/sys/fs/cgroup"), Path("/sys/fs/cgroup/unified")]
        try:
            for root in v2:
                ctl = root / "cgroup.subtree_control"
                if ctl.exists() and "cpu" in ctl.read_text().split():
                    self.path = root / name
                    self.path.mkdir()
                    (self.path / "cpu.max").write_text(
                        f"{round(cores * self.PERIOD_US)} {self.PERIOD_US}")
                    self.kind = "cgroup v2 cpu.max"
                    return
            v1 = Path("/sys/fs/cgroup/cpu")
            if (v1 / "cpu.cfs_quota_us").exists():
                self.path = v1 / name
                self.path.mkdir()
                (self.path / "cpu.cfs_period_us").write_text(str(self.PERIOD_US))
                (self.path / "cpu.cfs_quota_us").write_text(str(round(cores * self.PERIOD_US)))
                self.kind = "cgroup v1 cpu.cfs_quota_us"
                return
            self.reason = "no cgroup cpu controller (v2 cpu.max or v1 cpu.cfs_quota_us)"
        except OSError as exc:
            self.close()
            self.reason = f"cannot make a cgroup ({exc.strerror}; needs root)"

    def add(self, pid: int) -> None:
        (self.path / "cgroup.procs").write_text(str(pid))

    def close(self) -> None:
        if self.path is not None and self.path.exists():
            self.path.rmdir()  # its processes have ended
        self.path = None


#: the control of ``--bytes-control``: a plain TCP pair on loopback moving 16 MiB every 0.1 s
#: (the puts' bytes without zenoh, TLS or the router), until SIGTERM
BYTES_FLOOD = """
import signal, socket, sys, threading, time
signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
srv = socket.socket(); srv.bind(("127.0.0.1", 0)); srv.listen(1)
def sink():
    c, _ = srv.accept()
    buf = bytearray(1 << 16)
    while c.recv_into(buf):
        pass
threading.Thread(target=sink, daemon=True).start()
out = socket.create_connection(srv.getsockname())
big, t0, n = bytes(16 << 20), time.monotonic(), 0
print("intruder ready", file=sys.stderr, flush=True)
while True:
    out.sendall(big)
    n += 1
    time.sleep(max(0.0, t0 + n * 0.1 - time.monotonic()))
"""


class Netns:
    """A network namespace of its own for one run (loopback only), so that the firewall rule
    of a limited run touches nothing else on the machine; ``close`` ends what is left in it
    and removes it."""

    def __init__(self):
        self.name = f"cosimbench{os.getpid()}-{time.monotonic_ns() % 10**6}"
        made = subprocess.run(["ip", "netns", "add", self.name], capture_output=True, text=True)
        if made.returncode != 0:
            raise RuntimeError(f"--rx-limit needs network namespaces (root, iproute2): ip netns "
                               f"add: {made.stderr.strip()}")  # fmt: skip
        subprocess.run(["ip", "-n", self.name, "link", "set", "lo", "up"], check=True)

    def wrap(self, cmd: list[str]) -> list[str]:
        return ["ip", "netns", "exec", self.name, *cmd]

    def close(self) -> None:
        pids = subprocess.run(["ip", "netns", "pids", self.name], capture_output=True,
                              text=True).stdout.split()  # fmt: skip
        for pid in pids:
            try:
                os.kill(int(pid), signal.SIGKILL)
            except (ProcessLookupError, ValueError):
                pass
        subprocess.run(["ip", "netns", "del", self.name], capture_output=True)


def rx_limit_rule(port: int, mib_per_s: float) -> list[str]:
    """The router host's firewall rule of the limited runs: every TCP connection into
    ``port`` (each source address and port) may bring at most ``mib_per_s`` MiB/s (bursts
    of twice that); what is above is dropped, and TCP slows that sender down (iptables
    ``hashlimit``; zenoh has no such limit)."""
    rate = max(1, round(mib_per_s * 1024))  # iptables' kb: KiB
    return ["iptables", "-A", "INPUT", "-p", "tcp", "--dport", str(port), "-m", "hashlimit",
            "--hashlimit-above", f"{rate}kb/s", "--hashlimit-burst", f"{2 * rate}kb",
            "--hashlimit-mode", "srcip,srcport", "--hashlimit-name", f"cosim{port}",
            "-j", "DROP"]  # fmt: skip


def deployment(kind: str, tmp: Path, stop: float, fmus: dict[str, Path], certs: Path | None,
               port: int, flood: float = 0.0, puts: bool = True,
               cap: CpuCap | None = None, netns: bool = False,
               rx_limit: float = 0.0, publish_every: int | None = None) -> dict:  # fmt: skip
    """One run of ``kind`` (tcp | tls | tls-noacl | tls-flood | tls-flood-capped |
    tls-flood-limited | tls-bytes | peer), in a network namespace of its own with ``netns``;
    returns steps/s, start-up time, the results file and, while the run stepped, the CPU
    (cores) and the bytes read and written (MB/s) of the router and the flooder."""
    from cosim.bus import free_port

    # (a run id the certificates' default scope allows: <scenario>-...)
    run_id = f"{SCENARIO}-bench-{kind}-{os.getpid()}-{time.monotonic_ns() % 10**9}"
    base = {k: v for k, v in os.environ.items() if not k.startswith("COSIM_ZENOH_")}
    out, ready = tmp / run_id, tmp / f"{run_id}.ready"
    common = ["--run-id", run_id, "--stop-time", repr(stop), "--out", str(out), "--ready-file",
              str(ready), "--no-progress", "--no-plots"]  # fmt: skip
    if publish_every is not None:  # (the scenario's own: every 20th step)
        common += ["--publish-every", str(publish_every)]
    procs: list[subprocess.Popen] = []
    watched: dict[str, tuple] = {}
    flooder = router = None

    ns = Netns() if netns else None

    def start(name: str, cmd: list[str], env: dict, stdout=None) -> subprocess.Popen:
        log = tmp / f"{run_id}-{name}.log"
        with open(log, "wb") as f:
            proc = subprocess.Popen(ns.wrap(cmd) if ns else cmd, env=env, stdout=stdout or f,
                                    stderr=f)  # fmt: skip
        procs.append(proc)
        watched[name] = (proc, log)
        return proc

    t0 = time.perf_counter()
    try:
        if kind == "tls-flood-limited":
            subprocess.run(ns.wrap(rx_limit_rule(port, rx_limit)), check=True,
                           capture_output=True)  # fmt: skip
        if kind == "peer":
            port = free_port()
            env = dict(base, COSIM_ZENOH_LISTEN=f"tcp/127.0.0.1:{port}")
            master = start("master", _cosim("run", SCENARIO, "--distributed", *common), env)
        else:
            if kind == "tcp":
                endpoint = f"tcp/127.0.0.1:{port}"
                router_cmd = [sys.executable, "-m", "cosim.bus", "router", "--listen", endpoint]

                def env_for(_identity: str) -> dict:
                    return dict(base, COSIM_ZENOH_MODE="client", COSIM_ZENOH_CONNECT=endpoint)
            else:
                router_conf = certs / "router.json5"
                if kind == "tls-noacl":
                    conf = json.loads(router_conf.read_text().split("\n", 1)[1])  # the comment
                    conf["access_control"]["enabled"] = False
                    router_conf = certs / "router-noacl.json5"
                    router_conf.write_text(json.dumps(conf))
                router_cmd = [sys.executable, "-m", "cosim.bus", "router", "--zenoh-config",
                              str(router_conf)]  # fmt: skip

                def env_for(identity: str) -> dict:
                    return dict(base, COSIM_ZENOH_CONFIG=str(certs / f"{identity}.json5"))

            router = start("router", router_cmd, base)
            _wait(_ready_line(watched["router"][1], "listening on"), 60, "the router", watched)
            for name, path in fmus.items():
                start(name, _cosim("node", "--scenario", SCENARIO, "--component", name,
                                   "--run-id", run_id, "--fmu", f"{name}={path}", "--stop-time",
                                   repr(stop)), env_for(name))  # fmt: skip
            if kind == "tls-bytes":
                flooder = start("flooder", [sys.executable, "-c", BYTES_FLOOD], base)
                _wait(_ready_line(watched["flooder"][1], "intruder ready"), 60, "the flooder",
                      watched)  # fmt: skip
            if kind.startswith("tls-flood"):
                intruder = Path(__file__).resolve().parent.parent / "tests" / "bus_intruder.py"
                counts = tmp / f"{run_id}-flood.json"
                with open(counts, "wb") as f:
                    flooder = start("flooder", [
                        sys.executable, str(intruder), "--run-id", run_id, "--queries",
                        repr(flood), *(["--big", "motor_1"] if puts else []),
                        "--zenoh-config", str(certs / "watch.json5")], base, stdout=f)  # fmt: skip
                _wait(_ready_line(watched["flooder"][1], "intruder ready"), 60, "the flooder",
                      watched)  # fmt: skip
                if kind == "tls-flood-capped":  # (all its threads; its start-up uncapped)
                    cap.add(flooder.pid)
            master = start("master", _cosim("run", SCENARIO, "--distributed", "--no-spawn",
                                            *common), env_for("master"))  # fmt: skip
        _wait(ready.exists, 120, "the first step", watched)
        startup = time.perf_counter() - t0
        tracked = {"router": router, "flooder": flooder}
        t_a = time.perf_counter()
        before = {n: cpu_seconds(p.pid) for n, p in tracked.items() if p}
        master_a, rx_a = cpu_seconds(master.pid), received(port, ns)
        # the master's history process (cosim.run.history): its CPU, last seen before it ends
        # with the run (the master's wait4 figure includes it once reaped)
        hist = history_child(master.pid)
        hist_cpu = [cpu_seconds(hist)] * 2 if hist else [None, None]

        def sample() -> None:
            if hist:
                now = cpu_seconds(hist)
                if now is not None:
                    hist_cpu[1] = now

        rc, master_cpu = wait_usage(master, 600, sample)
        t_b = time.perf_counter()
        after = {n: cpu_seconds(p.pid) for n, p in tracked.items() if p}
        rx_b = received(port, ns)
        if rc != 0:
            raise RuntimeError(f"{kind}: the master failed ({rc}): "
                               f"{_tail(watched['master'][1])}")  # fmt: skip
        meta = json.loads((out / "run.json").read_text())
        dt = t_b - t_a  # the stepping (and the end of the run)
        result = {"steps_per_s": meta["metrics"]["macro_steps_per_s"], "startup": startup,
                  "csv": out / "results.csv"}  # fmt: skip
        if master_a is not None and kind != "peer":  # (a peer master waits for its nodes)
            hist_s = hist_cpu[1] - hist_cpu[0] if hist_cpu[0] is not None else 0.0
            result["master"] = {"cores": (master_cpu - master_a - hist_s) / dt}
            if hist_cpu[0] is not None:
                result["history"] = {"cores": hist_s / dt}
        for name, a in before.items():
            if a is not None and after[name] is not None:
                result[name] = {"cores": (after[name] - a) / dt}
        if router is not None and rx_a is not None and rx_b is not None:
            # (the connections open at both ends of the stepping)
            read = sum(rx_b[c] - rx_a[c] for c in rx_a.keys() & rx_b.keys())
            result["router"]["read_MBps"] = read / dt / 1e6
        if flooder is not None and kind.startswith("tls-flood"):
            flooder.terminate()
            flooder.wait(timeout=30)
            got = json.loads(counts.read_text().strip().splitlines()[-1])
            span = got["flood_s"] or 1.0
            result["flood"] = {"queries_per_s": got["queries"] / span,
                               "puts_per_s": got["big_puts"] / span,
                               "replies_per_s": got["replies"] / span}  # fmt: skip
        return result
    finally:
        for p in procs:
            if p.poll() is None:
                p.terminate()
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        if ns is not None:
            ns.close()


def _flood_line(kind: str, r: dict) -> str:
    """What the master, the router and the flooder used while the run stepped, as printed."""
    parts = [f"{n} {r[n]['cores']:.2f} cores" for n in ("master", "history", "router", "flooder")
             if n in r]  # fmt: skip
    if "read_MBps" in r.get("router", {}):
        parts.append(f"router reads {r['router']['read_MBps']:.1f} MB/s")
    f = r.get("flood")
    if f:
        parts.append(f"flood {f['queries_per_s']:.0f} queries/s ({f['replies_per_s']:.0f} "
                     f"replies/s) {f['puts_per_s']:.1f} puts/s")  # fmt: skip
    return "\n      " + ", ".join(parts) if parts else ""


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--pairs", type=int, default=3, help="rounds (one run of each kind)")
    ap.add_argument("--stop-time", type=float, default=4.0, help="s of the mission per run")
    ap.add_argument("--flood", type=float, default=0.0, metavar="Q",
                    help="compare tls with tls under a watch-identity flood of Q history "
                    "queries/s and 16 MiB puts (default 0: tcp, tls, tls-noacl)")  # fmt: skip
    ap.add_argument("--no-flood-puts", action="store_true",
                    help="the flood without its 16 MiB puts (history queries only)")
    ap.add_argument("--bytes-control", action="store_true",
                    help="with --flood, also tls-bytes: tls while a plain TCP pair moves "
                    "16 MiB every 0.1 s on loopback (the puts' bytes without zenoh)")
    ap.add_argument("--rx-limit", type=float, default=0.0, metavar="MIB_PER_S",
                    help="with --flood, also tls-flood-limited: the router's host bounds the "
                    "bytes of every connection into it to MIB_PER_S (an iptables hashlimit "
                    "rule); every run then in a network namespace of its own (root)")
    ap.add_argument("--publish-every", type=int, default=None, metavar="N",
                    help="the master publishes every N steps (default: the scenario's, 20; "
                    "1: every step, the longest history answers)")
    ap.add_argument("--flooder-cpu", type=float, default=FLOODER_CPU, metavar="CORES",
                    help="the flooder's CPU cap in the tls-flood-capped runs, cores (default "
                    f"{FLOODER_CPU:g}; 0: no capped runs)")  # fmt: skip
    args = ap.parse_args()
    if min(args.flood, args.flooder_cpu, args.rx_limit) < 0 or args.pairs < 1 or (
            args.stop_time <= 0) or (args.publish_every is not None and args.publish_every < 1):
        ap.error("--flood, --flooder-cpu and --rx-limit must be >= 0, --pairs >= 1, "
                 "--stop-time > 0, --publish-every >= 1")  # fmt: skip

    from cosim.bus import free_port
    from cosim.buscerts import write_certs
    from cosim.fmi import DEFAULT_FMU_DIR, resolve_fmus
    from cosim.spec import load_scenario

    sc = load_scenario(SCENARIO)
    fmus = resolve_fmus(sc, DEFAULT_FMU_DIR)
    n = round(args.stop_time / sc.step)
    every = args.publish_every or sc.bus.publish_every
    print(f"{SCENARIO}: {len(fmus)} nodes, {n} macro steps per run, published every {every} "
          f"steps; load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")  # fmt: skip
    cap = None
    kinds: tuple[str, ...] = ("tcp", "tls", "tls-noacl")
    if args.flood > 0:
        kinds = ("tls", "tls-flood", *(["tls-bytes"] if args.bytes_control else []))
        if args.flooder_cpu > 0:
            cap = CpuCap(args.flooder_cpu)
            if cap.path is None:
                print(f"no capped runs: {cap.reason}")
                cap = None
            else:
                kinds = (*kinds, "tls-flood-capped")
                print(f"tls-flood-capped: the flooder's CPU capped at {args.flooder_cpu:g} "
                      f"cores ({cap.kind}), a model of a flooder on another host")  # fmt: skip
    netns = args.flood > 0 and args.rx_limit > 0
    if netns:
        kinds = (*kinds, "tls-flood-limited")
        print(f"tls-flood-limited: every connection into the router bounded to "
              f"{args.rx_limit:g} MiB/s ({' '.join(rx_limit_rule(7447, args.rx_limit))}); "
              "every run in a network namespace of its own")  # fmt: skip
    order = [k for i in range(args.pairs) for k in (kinds if i % 2 == 0 else kinds[::-1])]
    extra = [] if args.flood > 0 else ["peer"]
    runs: dict[str, list[dict]] = {k: [] for k in (*kinds, *extra)}
    try:
        with tempfile.TemporaryDirectory() as tmp_name:
            tmp = Path(tmp_name)
            for i, kind in enumerate([*order, *extra]):
                port = free_port()
                certs = None
                if kind.startswith("tls"):
                    certs = tmp / f"certs-{i}"
                    write_certs(certs, sc, router=f"127.0.0.1:{port}")
                r = deployment(kind, tmp, args.stop_time, fmus, certs, port, args.flood,
                               not args.no_flood_puts, cap, netns, args.rx_limit,
                               args.publish_every)  # fmt: skip
                runs[kind].append(r)
                print(f"  {kind:16s} lockstep {r['steps_per_s']:7.1f} steps/s   start-up "
                      f"{r['startup']:5.2f} s{_flood_line(kind, r)}", flush=True)  # fmt: skip
            first = runs[kinds[0]][0]["csv"].read_bytes()
            same = all(r["csv"].read_bytes() == first for rs in runs.values() for r in rs)
    finally:
        if cap is not None:
            cap.close()
    med = {k: statistics.median(r["steps_per_s"] for r in v) for k, v in runs.items()}
    sup = {k: statistics.median(r["startup"] for r in v) for k, v in runs.items()}
    if args.flood > 0:
        what = "" if args.no_flood_puts else ", 16 MiB puts every 0.1 s"
        print(f"flood: {args.flood:g} history queries/s{what}, by the watch identity")
        for kind in kinds[1:]:
            rounds = list(zip(runs["tls"], runs[kind], strict=True))
            rate = statistics.median(b["steps_per_s"] / a["steps_per_s"] for a, b in rounds)
            use = {n: statistics.median(r[n]["cores"] for r in runs[kind])
                   for n in ("master", "router", "flooder")}  # fmt: skip
            use0 = {n: statistics.median(r[n]["cores"] for r in runs["tls"])
                    for n in ("master", "router")}  # fmt: skip
            read = statistics.median(r["router"].get("read_MBps", 0.0) for r in runs[kind])
            hist = [f"{statistics.median(r['history']['cores'] for r in rs):.2f}"
                    if all("history" in r for r in rs) else "-"
                    for rs in (runs[kind], runs["tls"])]  # fmt: skip
            print(f"lockstep rate {kind} / tls: {rate:.3f} (goal >= 0.8); medians "
                  f"{med[kind]:.1f} / {med['tls']:.1f} steps/s; cores flooded (unflooded): "
                  f"master {use['master']:.2f} ({use0['master']:.2f}), its history process "
                  f"{hist[0]} ({hist[1]}), router "
                  f"{use['router']:.2f} ({use0['router']:.2f}), flooder {use['flooder']:.2f}; "
                  f"the router read {read:.1f} MB/s")  # fmt: skip
        one, five, fifteen = os.getloadavg()
        print(f"load average at the end: {one:.2f} {five:.2f} {fifteen:.2f} (1, 5, 15 min)")
        print(f"results bitwise equal across all runs: {same}")
        return 0 if same else 1
    for kind in ("tls", "tls-noacl"):
        rounds = list(zip(runs["tcp"], runs[kind], strict=True))
        rate = statistics.median(b["steps_per_s"] / a["steps_per_s"] for a, b in rounds)
        start = statistics.median(b["startup"] / a["startup"] for a, b in rounds)
        goal = " (goal >= 0.85)" if kind == "tls" else ""
        print(f"lockstep rate {kind} / tcp: {rate:.3f}{goal}; medians {med[kind]:.1f} / "
              f"{med['tcp']:.1f} steps/s; start-up {kind} / tcp: {start:.3f} "
              f"({sup[kind]:.2f} s / {sup['tcp']:.2f} s)")  # fmt: skip
    print(f"default peers without a router: {med['peer']:.1f} steps/s, start-up "
          f"{sup['peer']:.2f} s")  # fmt: skip
    print(f"results bitwise equal across all runs: {same}")
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
