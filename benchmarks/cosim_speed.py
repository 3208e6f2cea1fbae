"""Co-simulation speed: the quad_cube scenario (34 s cube mission, 1 ms communication step).

Prints, all measured in this one run:
- the per-step budget: each FMU through the Python master's host (fmi2SetReal + fmi2DoStep +
  fmi2GetReal, from a short instrumented run), the same FMU stepped alone by the C loop (its
  physics plus the FMI layer in C, whose own cost the gain shows), and its model's raw C step
  as ``benchmarks/fmu_step.py`` times it (through one cffi call); the master's own share (the
  same wiring against a zero-cost backend);
- the floor: a trivial native FMU (``gain``, one input, one output, no physics) through the
  same master path: seven of them in a ring, the master's share of that ring subtracted; the
  quad's cost per macro step as a multiple of (7 x floor + the master's share) - target <= 2;
- local mode, Python master (``--backend python``): wall time, real-time factor, macro steps
  per second, with and without publishing;
- local mode, native (``--backend native``, the C loop over the same FMU instances, every
  output recorded at every step): the same, and whether its results equal the Python
  master's bit for bit;
- distributed mode (node processes spawned here, peer mode on loopback): one node per
  component, ``--node-groups auto`` and two nodes of equal FMU cost: real-time factor, macro
  steps per second, the lockstep overhead per step, next to raw zenoh round trips;
- the baseline: FMPy's own SSP master (``fmpy.ssp.simulation.simulate_ssp``) on the exported
  SSP of the same scenario, and the ratio of its wall time to the local master's;
- with ``--baseline FILE`` (this benchmark's output saved from another commit): its figures
  beside today's.

Per-step figures time the stepping only (from the first to the last step, a row sink's
clock); real-time factors are the runs' own (start-up included).

FMPy runs the exported SSP as it is, with the parameter set alone (``cosim.ssp``): the
mission is the trajectory FMU's start value and the controller holds a level attitude on
FMPy's zero initial inputs. Its results are compared with a run of this master that starts
its inputs at 0 as well (``initial_inputs="zero"``, native loop).

    .venv/bin/python benchmarks/cosim_speed.py [--stop-time 34] [--step 0.001] [--skip-ssp]
        [--skip-distributed] [--baseline OLD_OUTPUT.txt]
"""

from __future__ import annotations

import argparse
import collections
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT / "benchmarks") not in sys.path:
    sys.path.insert(0, str(ROOT / "benchmarks"))


class Stopwatch:
    """A row sink that times the stepping: from ``open`` (row 0 final, before the first step)
    to the last ``rows`` call."""

    def __init__(self):
        self.start = self.stop = 0.0

    def open(self, record) -> None:
        self.start = self.stop = time.perf_counter()

    def rows(self, record, start: int, stop: int) -> None:
        self.stop = time.perf_counter()

    def close(self, record) -> None:
        pass

    def per_step(self, n: int) -> float:
        return (self.stop - self.start) / n


def stepped(sc, backend, publish_every: int = 0, session=None, repeat: int = 1):
    """(record, seconds per macro step of stepping) of ``Master(sc, backend)``: the best of
    ``repeat`` runs (``backend`` is a factory then)."""
    from cosim.run import Master

    best = None
    for _ in range(repeat):
        watch = Stopwatch()
        b = backend() if callable(backend) else backend
        r = Master(sc, b, session=session, publish_every=publish_every, sinks=[watch]).run()
        assert r.ok, r.error
        cost = watch.per_step(sc.n_steps)
        if best is None or cost < best[1]:
            best = (r, cost)
    return best


def split_local_time(sc, paths, seconds: float = 2.0, repeat: int = 3):
    """Per-component host time (fmi2SetReal + fmi2DoStep + fmi2GetReal) per step, from short
    instrumented runs of the Python master (each component's best of ``repeat``)."""
    from cosim.fmi.cs2 import Fmi2CoSimulation
    from cosim.fmi.cs3 import Fmi3CoSimulation
    from cosim.fmi.host import FmuInstance
    from cosim.fmi.me import ModelExchange
    from cosim.run import LocalBackend

    short = sc.with_overrides(stop_time=min(seconds, sc.stop_time))
    acc = collections.Counter()
    # every class whose do_step the master calls (the interfaces override the base's)
    classes = (FmuInstance, Fmi2CoSimulation, Fmi3CoSimulation, ModelExchange)
    originals = {cls: cls.__dict__["do_step"] for cls in classes if "do_step" in cls.__dict__}

    def timing(original):
        def timed(self, t, h, u):
            if self.__dict__.get("_timed"):  # a subclass's do_step calling the base's
                return original(self, t, h, u)
            self._timed, t0 = True, time.perf_counter()
            try:
                return original(self, t, h, u)
            finally:
                acc[self.name] += time.perf_counter() - t0
                self._timed = False

        return timed

    best: dict[str, float] = {}
    for cls, original in originals.items():
        cls.do_step = timing(original)
    try:
        for _ in range(repeat):
            acc.clear()
            stepped(short, LocalBackend(short, paths))
            for k, v in acc.items():
                best[k] = min(best.get(k, v), v)
    finally:
        for cls, original in originals.items():
            cls.do_step = original
    return {k: v / short.n_steps for k, v in best.items()}


def in_c(sc, paths, warm: float = 2.0, steps: int = 5000, repeat: int = 3) -> dict[str, float]:
    """Seconds per step of each component stepped alone by the C loop (``c_loop``: fmi2SetReal,
    fmi2DoStep, fmi2GetReal in C), its inputs held at their values ``warm`` s into the
    scenario: its physics plus the FMI layer, no Python."""
    from cosim._native import ffi, lib
    from cosim.run.native import NativeBackend, c_loop
    from cosim.run.wiring import input_columns

    b = NativeBackend(sc, paths)
    b.start()
    try:
        k0 = int(round(warm / sc.step))
        rows = np.empty((k0, len(b.w.columns)))
        b.advance(0, k0, sc.step, rows)
        last = rows[-1]
        costs = {}
        for i, comp in enumerate(b.components):
            lo = b.w.offsets[i]
            inputs = [float(last[c]) for c in input_columns(b.w, i, True)]
            prev = [float(x) for x in last[lo : lo + comp.n_out]] + inputs
            src = list(range(comp.n_out, comp.n_out + comp.n_in))
            loop, keep = c_loop([(comp, src, 0)], prev)
            out = np.empty((steps, len(prev)))
            rows_ptr = ffi.cast("double *", out.ctypes.data)
            k = k0
            for _ in range(repeat):  # the best of repeat stretches of the same run
                t0 = time.perf_counter()
                status = lib.cosim_loop_advance(loop, k, steps, sc.step, rows_ptr, len(prev))
                cost = (time.perf_counter() - t0) / steps
                assert status == 0, f"{comp.name} failed alone at step {loop.completed}"
                costs[comp.name] = min(costs.get(comp.name, cost), cost)
                k += steps
            del keep
    finally:
        b.close()
    return costs


def c_steps(kinds: set[str], steps: int = 20000) -> dict[str, float]:
    """Seconds of each model's raw C step as ``benchmarks/fmu_step.py`` times it (one cffi
    call, inputs and outputs through the C struct; its ``gain`` row, a model without physics,
    is that harness's own cost)."""
    from fmu_step import c_step_cases, time_bare

    cases = c_step_cases()
    return {k: min(time_bare(cases[k](), steps) for _ in range(3)) * 1e-6
            for k in {*kinds, "gain"}}  # fmt: skip


RING = """
name = "gain_ring"
description = "{n} native gains in a ring (the floor of the master path)"
step = {step!r}
stop_time = {stop!r}
output = "{out}"
connections = [{connections}]
{components}
"""


def gain_ring(sc, n: int, out: Path):
    """``n`` native gains in a ring (g1 -> g2 -> ... -> gn -> g1), the step and stop time of
    ``sc``: the same number of FMUs as the scenario, each with one input and one output."""
    from cosim.spec import parse_scenario

    names = [f"g{i}" for i in range(1, n + 1)]
    conns = ", ".join(
        f'"{a}.y -> {b}.u"' for a, b in zip(names, names[1:] + names[:1], strict=True)
    )
    comps = "".join(f'\n[components.{g}]\nkind = "gain"\nparameters = {{ k = 0.5, offset = 1.0 }}\n'
                    for g in names)  # fmt: skip
    path = out / "gain_ring.toml"
    path.write_text(RING.format(n=n, step=sc.step, stop=sc.stop_time, out=out.as_posix(),
                                connections=conns, components=comps))  # fmt: skip
    return parse_scenario(path.read_text(), path)


def null_backend(sc):
    """A zero-cost stand-in for the FMUs: fixed outputs, nothing computed (isolates the
    master's own cost: the wiring, the recording, the chunked loop)."""
    from cosim.run import SteppedBackend, Wiring

    class NullBackend(SteppedBackend):
        mode = "null"

        def initial_outputs(self):
            return [[0.5] * len(o) for o in self.w.outputs]

        def step_level(self, level, k, t, h, ins):
            return [[0.5] * len(self.w.outputs[i]) for i in self.w.levels[level]]

    return NullBackend(Wiring.from_scenario(sc))


def publish_cost(sc) -> tuple[float, int]:
    """Seconds per step of publishing every signal every step (zero-cost backend, a live
    zenoh session with a subscriber in a second session), and the number of signals."""
    from cosim.bus import BusConfig, free_port, open_session
    from cosim.run import Master, Wiring

    w = Wiring.from_scenario(sc)
    ep = f"tcp/127.0.0.1:{free_port()}"
    a = open_session(BusConfig(listen=(ep,)))
    b = open_session(BusConfig(connect=(ep,)))
    sub = b.declare_subscriber("cosim/**", lambda s: None)
    time.sleep(0.5)

    try:
        on = Master(sc, null_backend(sc), session=a, publish_every=1).run()
        off = Master(sc, null_backend(sc), session=a, publish_every=0).run()
    finally:
        sub.undeclare()
        b.close()
        a.close()
    return (on.wall_time - off.wall_time) / sc.n_steps, len(w.columns)


def master_only(sc) -> float:
    """The master's own cost per step: the same wiring stepped against a zero-cost backend."""
    return stepped(sc, lambda: null_backend(sc), repeat=3)[1]


def raw_round_trip(echoes: int = 1, n: int = 2000) -> list[float]:
    """pub/sub round trips to ``echoes`` echo processes (one put, wait for every answer): the
    lockstep's message pattern without FMUs, master loop or payload handling."""
    from cosim.bus import BusConfig, free_port, open_session, round_trip

    ep = f"tcp/127.0.0.1:{free_port()}"
    low = BusConfig.from_env().low_latency
    session = open_session(BusConfig(listen=(ep,), low_latency=low))
    key = f"cosim/@rtt/{os.getpid()}"
    procs = [
        subprocess.Popen(
            [
                sys.executable,
                "-c",
                f"from cosim.bus import echo_main; echo_main({key!r}, {ep!r}, name={f'e{i}'!r})",
            ]
        )
        for i in range(echoes)
    ]
    try:
        return round_trip(session, key, n=n, timeout=30.0, answers=echoes)
    finally:
        session.put(f"{key}/quit", b"")
        for echo in procs:
            try:
                echo.wait(timeout=5)
            except subprocess.TimeoutExpired:
                echo.kill()
        session.close()


def ssp_baseline(sc, paths, out_dir: Path):
    """Wall time of FMPy's SSP master on the exported SSP (as it is, no wrapper), and its
    result array."""
    from cosim.ssp import export_ssp, simulate_with_fmpy

    ssp = export_ssp(sc, paths, out_dir / f"{sc.name}.ssp")
    t0 = time.perf_counter()
    res = simulate_with_fmpy(ssp, sc.stop_time, sc.step)
    return time.perf_counter() - t0, res


#: the lines of this benchmark's output that ``--baseline`` reads back (a saved run of
#: another commit), and the figures they carry
BASELINE_LINES = {
    "local": r"^local:\s+wall\s+([\d.]+) s\s+real-time factor\s+([\d.]+)x\s+(\d+) macro",
    "distributed": r"^distributed:\s+wall\s+([\d.]+) s\s+real-time factor\s+([\d.]+)x\s+(\d+) ",
    "2 nodes": r"^distributed, 2 nodes .*wall\s+([\d.]+) s\s+real-time factor\s+([\d.]+)x\s+(\d+) ",
    "ssp": r"^baseline FMPy simulate_ssp: wall\s+([\d.]+) s\s+real-time factor\s+([\d.]+)x",
    "fmus": r"^\s+FMUs total\s+([\d.]+)",
    "master": r"^\s+master\s+([\d.]+) µs",
}


def read_baseline(path: Path) -> dict[str, tuple[float, ...]]:
    """The figures of a saved output of this benchmark (``BASELINE_LINES``)."""
    found = {}
    for line in Path(path).read_text(encoding="utf-8").splitlines():
        for key, pattern in BASELINE_LINES.items():
            m = re.match(pattern, line)
            if m and key not in found:
                found[key] = tuple(float(g) for g in m.groups())
    return found


def print_baseline(path: Path, now: dict[str, tuple[float, ...]]) -> None:
    old = read_baseline(path)
    print(f"\nagainst {path.name} (a saved run of this benchmark):")
    rows = [("local, Python master", "local", 1, "x real time"),
            ("local, Python master", "local", 2, "macro steps/s"),
            ("local, native", "native", 1, "x real time"),
            ("distributed, 7 nodes", "distributed", 2, "macro steps/s"),
            ("distributed, 2 nodes", "2 nodes", 2, "macro steps/s"),
            ("FMPy simulate_ssp", "ssp", 1, "x real time"),
            ("FMUs per step", "fmus", 0, "µs"),
            ("master per step", "master", 0, "µs")]  # fmt: skip
    for label, key, i, unit in rows:
        before = old.get("local" if key == "native" else key)
        after = now.get(key)
        if before is None or after is None:
            continue
        b, a = before[i], after[i]
        print(f"  {label:22s} {b:10.2f} -> {a:10.2f} {unit:14s} ({a / b:6.2f}x)")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="quad_cube")
    p.add_argument("--stop-time", type=float, default=None, help="s (default: the scenario's)")
    p.add_argument("--step", type=float, default=None, help="s (default: the scenario's, 1 ms)")
    p.add_argument("--skip-ssp", action="store_true", help="skip the FMPy SSP baseline")
    p.add_argument("--skip-distributed", action="store_true")
    p.add_argument(
        "--low-latency",
        action="store_true",
        help="zenoh's low-latency transport (lockstep + probe)",
    )
    p.add_argument("--baseline", type=Path, help="a saved output of this benchmark to compare")
    args = p.parse_args(argv)

    if args.low_latency:
        os.environ["COSIM_ZENOH_LOWLATENCY"] = "1"
    from cosim.bus import free_port
    from cosim.run import LocalBackend, NativeBackend, RunSession
    from cosim.spec import load_scenario

    sc = load_scenario(args.scenario)
    changes = {k: v for k, v in (("stop_time", args.stop_time), ("step", args.step)) if v}
    if changes:
        sc = sc.with_overrides(**changes)
    session = RunSession(sc)  # resolves and validates the FMUs once for every run below
    paths = session.fmu_paths
    n = sc.n_steps
    m = len(sc.components)
    now: dict[str, tuple[float, ...]] = {}
    print(
        f"scenario {sc.name}: {m} components, {len(sc.connections)} "
        f"connections, {sc.stop_time:g} s at {sc.step * 1e3:g} ms = {n} macro steps, "
        f"{sc.coupling}; machine: {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}"
    )

    # ---- the per-step budget
    host = split_local_time(sc, paths)
    alone = in_c(sc, paths)
    kinds = {c.name: c.kind for c in sc.components}
    raw = c_steps({k for k in kinds.values() if k}) if all(kinds.values()) else {}
    master_s = master_only(sc)
    print("\nper-step cost, µs: host = fmi2SetReal + fmi2DoStep + fmi2GetReal through the Python")
    print("master's host (2 s instrumented run); in C = the same FMU stepped alone by the C loop")
    print("(physics + the FMI layer in C); C step = the model's raw C step through one cffi call")
    print(f"(benchmarks/fmu_step.py; {raw.get('gain', 0.0) * 1e6:.2f} µs of it is the harness: "
          "its row of the gain, no physics)")  # fmt: skip
    print(f"  {'':12s} {'host':>8s} {'in C':>8s} {'C step':>8s}")
    for name, sec in host.items():
        cs = f"{raw[kinds[name]] * 1e6:8.2f}" if kinds.get(name) in raw else f"{'':8s}"
        print(f"  {name:12s} {sec * 1e6:8.2f} {alone[name] * 1e6:8.2f} {cs}")
    total_host, total_c = sum(host.values()), sum(alone.values())
    total_raw = sum(raw[kinds[c]] for c in host if kinds.get(c) in raw)
    print(
        f"  {'FMUs total':12s} {total_host * 1e6:8.2f} {total_c * 1e6:8.2f} {total_raw * 1e6:8.2f}"
    )
    now["fmus"] = (total_host * 1e6,)
    print(f"  {'master':12s} {master_s * 1e6:8.2f} µs  (wiring, recording; zero-cost backend)")
    now["master"] = (master_s * 1e6,)
    pub_s, n_sig = publish_cost(sc.with_overrides(stop_time=min(2.0, sc.stop_time)))
    print(
        f"  publishing all {n_sig} signals every step would add {pub_s * 1e6:.1f} µs per step "
        f"(every {sc.bus.publish_every} steps: {pub_s / max(1, sc.bus.publish_every) * 1e6:.1f} µs)"
    )

    # ---- the floor: seven gains through the same master path
    with tempfile.TemporaryDirectory() as tmp:
        ring = gain_ring(sc, m, Path(tmp))
        with RunSession(ring) as rs:
            _, ring_py = stepped(ring, lambda: LocalBackend(ring, rs.fmu_paths, rs.descriptions),
                                 repeat=3)  # fmt: skip
            _, ring_c = stepped(ring, lambda: NativeBackend(ring, rs.fmu_paths,
                                                            rs.descriptions), repeat=3)  # fmt: skip
        ring_master = master_only(ring)
    floor = (ring_py - ring_master) / m
    floor_c = ring_c / m

    # ---- local, Python master
    watch = Stopwatch()
    local = session.run(publish_every=sc.bus.publish_every, sinks=[watch])
    assert local.ok, local.error
    print(
        f"\nlocal:       wall {local.wall_time:7.2f} s   real-time factor "
        f"{local.real_time_factor:6.2f}x   {n / local.wall_time:8.0f} macro steps/s   "
        f"(Python master, publishing every {sc.bus.publish_every} steps)"
    )
    now["local"] = (local.wall_time, local.real_time_factor, n / local.wall_time)
    quiet, quad_s = stepped(sc, lambda: LocalBackend(sc, paths, session.descriptions), repeat=3)
    identical_py = quiet.data.tobytes() == local.data.tobytes()
    print(
        f"  without publishing: {quad_s * 1e6:6.1f} µs per macro step of stepping "
        f"({sc.step / quad_s:6.1f}x real time)"
    )
    budget = m * floor + master_s
    print(
        f"  floor: a {ring.components[0].kind} FMU (1 input, 1 output, no physics) through the "
        f"same path, {m} in a ring: {floor * 1e6:5.2f} µs per FMU per step "
        f"(ring {ring_py * 1e6:.1f} µs less its master share {ring_master * 1e6:.1f} µs)"
    )
    print(
        f"  quad per macro step / ({m} x floor + master) = {quad_s * 1e6:.1f} / "
        f"({m} x {floor * 1e6:.2f} + {master_s * 1e6:.1f}) = {quad_s / budget:5.2f}  (target <= 2)"
    )

    # ---- local, native
    watch = Stopwatch()
    native = session.run(backend="native", publish_every=0, sinks=[watch])
    assert native.ok, native.error
    native_s = watch.per_step(n)
    identical = native.data.tobytes() == local.data.tobytes()
    print(
        f"native:      wall {native.wall_time:7.2f} s   real-time factor "
        f"{native.real_time_factor:6.2f}x   {n / native.wall_time:8.0f} macro steps/s   "
        f"(C loop, every output recorded at every step, not published)"
    )
    now["native"] = (native.wall_time, native.real_time_factor, n / native.wall_time)
    print(
        f"  results identical to the Python master's: {identical and identical_py}; stepping "
        f"{native_s * 1e6:.2f} µs per macro step ({sc.step / native_s:.0f}x real time), of "
        f"which the {m} FMUs, each alone in C, {total_c * 1e6:.2f} µs"
    )
    print(
        f"  floor in C: {floor_c * 1e6:.2f} µs per gain per step ({m} in a ring through the "
        f"C loop); start-up (instantiate, initialise) "
        f"{(native.wall_time - n * native_s) * 1e3:.0f} ms of the wall time"
    )
    pub_native = session.run(backend="native", publish_every=sc.bus.publish_every)
    assert pub_native.ok, pub_native.error
    print(
        f"  publishing every {sc.bus.publish_every} steps as well: wall "
        f"{pub_native.wall_time:6.2f} s, {pub_native.real_time_factor:6.1f}x real time"
    )

    if not args.skip_distributed:
        rtt = raw_round_trip()
        rtt_med = statistics.median(rtt)
        fan = raw_round_trip(echoes=m, n=1000)
        fan_med = statistics.median(fan)
        port = free_port()
        os.environ["COSIM_ZENOH_LISTEN"] = f"tcp/127.0.0.1:{port}"
        os.environ.pop("COSIM_ZENOH_CONNECT", None)
        session.close()  # the bus is reopened on the endpoint set here
        session.bus_config = sc.bus.with_env()
        print(
            f"\nraw zenoh round trip (pub/sub, 2 processes, 16 B): median {rtt_med * 1e6:6.1f} "
            f"µs, p90 {sorted(rtt)[int(0.9 * len(rtt))] * 1e6:6.1f} µs; fan-out to {m} echo "
            f"processes (one put, {m} answers): median {fan_med * 1e6:6.1f} µs"
        )
        from cosim.run.spawn import auto_groups

        # one node per core: components split in two groups of equal FMU cost (greedy)
        two: list[list[str]] = [[], []]
        load = [0.0, 0.0]
        for name, cost in sorted(host.items(), key=lambda kv: -kv[1]):
            i = 0 if load[0] <= load[1] else 1
            two[i].append(name)
            load[i] += cost
        two = [[c.name for c in sc.components if c.name in g] for g in two]
        auto = auto_groups(sc)
        runs = [("distributed:", None, "distributed"),
                (f"distributed, auto ({len(auto)} node{'s' if len(auto) > 1 else ''}):",
                 "auto", "auto"),
                (f"distributed, 2 nodes ({' | '.join(','.join(g) for g in two)}):", two,
                 "2 nodes")]  # fmt: skip
        for label, groups, key in runs:
            dist = session.run(distributed=True, startup_timeout=120, groups=groups)
            assert dist.ok, dist.error
            st = dist.stats
            same = dist.data.tobytes() == local.data.tobytes()
            print(
                f"{label} wall {dist.wall_time:7.2f} s   real-time factor "
                f"{dist.real_time_factor:6.2f}x   {n / dist.wall_time:8.0f} macro steps/s   "
                f"results identical to local: {same}"
            )
            now[key] = (dist.wall_time, dist.real_time_factor, n / dist.wall_time)
            over = st["overhead_per_level_s"]
            print(
                f"  lockstep per step {st['lockstep_per_level_s'] * 1e6:7.1f} µs = slowest node "
                f"doStep {st['slowest_compute_per_level_s'] * 1e6:6.1f} µs + overhead "
                f"{over * 1e6:6.1f} µs  (overhead / raw round trip {over / rtt_med:4.2f}, "
                f"/ raw {m}-way fan-out {over / fan_med:4.2f})"
            )

    if not args.skip_ssp:
        with tempfile.TemporaryDirectory() as tmp:
            t_ssp, res = ssp_baseline(sc, paths, Path(tmp))
        zero = session.run(backend="native", publish_every=0, initial_inputs="zero")
        rows = min(len(res), n)
        worst = max(
            float(abs(res[c][:rows] - zero.column(c)[1 : rows + 1]).max()) for c in zero.columns
        )
        print(
            f"\nbaseline FMPy simulate_ssp: wall {t_ssp:7.2f} s   real-time factor "
            f"{sc.stop_time / t_ssp:6.2f}x"
        )
        now["ssp"] = (t_ssp, sc.stop_time / t_ssp)
        print(
            f"  local master is {t_ssp / local.wall_time:5.2f}x faster than FMPy's SSP master "
            f"(native: {t_ssp / native.wall_time:5.1f}x); largest difference of any signal to "
            f"this master's run from zero inputs: {worst:.3e}"
        )
    session.close()
    if args.baseline is not None:
        print_baseline(args.baseline, now)
    print(f"\nload at the end: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
