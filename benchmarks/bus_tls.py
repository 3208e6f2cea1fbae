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

the goal being a lockstep rate (the real-time factor, steps per second of a fixed step) of
tls-flood within 20 % of tls (ratio >= 0.8) and results bitwise equal.

    .venv/bin/python benchmarks/bus_tls.py [--pairs 3] [--stop-time 4] [--flood 50]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SCENARIO = "quad_cube"


def _cosim(*args: str) -> list[str]:
    return [sys.executable, "-m", "cosim.cli", *args]


def _wait(pred, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            raise RuntimeError(f"{what} not reached within {timeout:g} s")
        time.sleep(0.01)


def _ready_line(log: Path, text: str):
    return lambda: log.exists() and text in log.read_text(errors="replace")


def deployment(kind: str, tmp: Path, stop: float, fmus: dict[str, Path], certs: Path | None,
               port: int, flood: float = 0.0, puts: bool = True) -> dict:  # fmt: skip
    """One run of ``kind`` (tcp | tls | tls-noacl | tls-flood | peer); returns steps/s,
    start-up time, results file."""
    from cosim.bus import free_port

    # (a run id the certificates' default scope allows: <scenario>-...)
    run_id = f"{SCENARIO}-bench-{kind}-{os.getpid()}-{time.monotonic_ns() % 10**9}"
    base = {k: v for k, v in os.environ.items() if not k.startswith("COSIM_ZENOH_")}
    out, ready = tmp / run_id, tmp / f"{run_id}.ready"
    common = ["--run-id", run_id, "--stop-time", repr(stop), "--out", str(out), "--ready-file",
              str(ready), "--no-progress", "--no-plots"]  # fmt: skip
    procs: list[subprocess.Popen] = []
    t0 = time.perf_counter()
    try:
        if kind == "peer":
            port = free_port()
            env = dict(base, COSIM_ZENOH_LISTEN=f"tcp/127.0.0.1:{port}")
            master = subprocess.Popen(_cosim("run", SCENARIO, "--distributed", *common), env=env,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        else:
            if kind == "tcp":
                endpoint = f"tcp/127.0.0.1:{port}"
                router = [sys.executable, "-m", "cosim.bus", "router", "--listen", endpoint]

                def env_for(_identity: str) -> dict:
                    return dict(base, COSIM_ZENOH_MODE="client", COSIM_ZENOH_CONNECT=endpoint)
            else:
                router_conf = certs / "router.json5"
                if kind == "tls-noacl":
                    conf = json.loads(router_conf.read_text().split("\n", 1)[1])  # the comment
                    conf["access_control"]["enabled"] = False
                    router_conf = certs / "router-noacl.json5"
                    router_conf.write_text(json.dumps(conf))
                router = [sys.executable, "-m", "cosim.bus", "router", "--zenoh-config",
                          str(router_conf)]  # fmt: skip

                def env_for(identity: str) -> dict:
                    return dict(base, COSIM_ZENOH_CONFIG=str(certs / f"{identity}.json5"))

            rlog = tmp / f"{run_id}-router.log"
            with open(rlog, "wb") as f:
                procs.append(subprocess.Popen(router, stdout=f, stderr=subprocess.STDOUT,
                                              env=base))  # fmt: skip
            _wait(_ready_line(rlog, "listening on"), 60, "the router")
            for name, path in fmus.items():
                procs.append(subprocess.Popen(
                    _cosim("node", "--scenario", SCENARIO, "--component", name, "--run-id",
                           run_id, "--fmu", f"{name}={path}", "--stop-time", repr(stop)),
                    env=env_for(name), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                ))  # fmt: skip
            if kind == "tls-flood":
                intruder = Path(__file__).resolve().parent.parent / "tests" / "bus_intruder.py"
                procs.append(subprocess.Popen(
                    [sys.executable, str(intruder), "--run-id", run_id, "--queries", repr(flood),
                     *(["--big", "motor_1"] if puts else []),
                     "--zenoh-config", str(certs / "watch.json5")],
                    env=base, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                ))  # fmt: skip
            cmd = _cosim("run", SCENARIO, "--distributed", "--no-spawn", *common)
            master = subprocess.Popen(cmd, env=env_for("master"), stdout=subprocess.DEVNULL,
                                      stderr=subprocess.PIPE)  # fmt: skip
        procs.append(master)
        _wait(ready.exists, 120, "the first step")
        startup = time.perf_counter() - t0
        _, err = master.communicate(timeout=600)
        if master.returncode != 0:
            raise RuntimeError(f"{kind}: the master failed: {err.decode()[-400:]}")
        meta = json.loads((out / "run.json").read_text())
        return {"steps_per_s": meta["metrics"]["macro_steps_per_s"], "startup": startup,
                "csv": out / "results.csv"}  # fmt: skip
    finally:
        for p in procs:
            if p.poll() is None:
                p.terminate()
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--pairs", type=int, default=3, help="rounds (one run of each kind)")
    ap.add_argument("--stop-time", type=float, default=4.0, help="s of the mission per run")
    ap.add_argument("--flood", type=float, default=0.0, metavar="Q",
                    help="compare tls with tls under a watch-identity flood of Q history "
                    "queries/s and 16 MiB puts (default 0: tcp, tls, tls-noacl)")  # fmt: skip
    ap.add_argument("--no-flood-puts", action="store_true",
                    help="the flood without its 16 MiB puts (history queries only)")
    args = ap.parse_args()

    from cosim.bus import free_port
    from cosim.buscerts import write_certs
    from cosim.fmi import DEFAULT_FMU_DIR, resolve_fmus
    from cosim.spec import load_scenario

    sc = load_scenario(SCENARIO)
    fmus = resolve_fmus(sc, DEFAULT_FMU_DIR)
    n = round(args.stop_time / sc.step)
    print(f"{SCENARIO}: {len(fmus)} nodes, {n} macro steps per run; load average "
          f"{os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")  # fmt: skip
    kinds = ("tls", "tls-flood") if args.flood > 0 else ("tcp", "tls", "tls-noacl")
    order = [k for i in range(args.pairs) for k in (kinds if i % 2 == 0 else kinds[::-1])]
    extra = [] if args.flood > 0 else ["peer"]
    runs: dict[str, list[dict]] = {k: [] for k in (*kinds, *extra)}
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        for i, kind in enumerate([*order, *extra]):
            port = free_port()
            certs = None
            if kind.startswith("tls"):
                certs = tmp / f"certs-{i}"
                write_certs(certs, sc, router=f"127.0.0.1:{port}")
            r = deployment(kind, tmp, args.stop_time, fmus, certs, port, args.flood,
                           not args.no_flood_puts)
            runs[kind].append(r)
            print(f"  {kind:9s} lockstep {r['steps_per_s']:7.1f} steps/s   start-up "
                  f"{r['startup']:5.2f} s", flush=True)  # fmt: skip
        first = runs[kinds[0]][0]["csv"].read_bytes()
        same = all(r["csv"].read_bytes() == first for rs in runs.values() for r in rs)
    med = {k: statistics.median(r["steps_per_s"] for r in v) for k, v in runs.items()}
    sup = {k: statistics.median(r["startup"] for r in v) for k, v in runs.items()}
    if args.flood > 0:
        rounds = list(zip(runs["tls"], runs["tls-flood"], strict=True))
        rate = statistics.median(b["steps_per_s"] / a["steps_per_s"] for a, b in rounds)
        what = "" if args.no_flood_puts else ", 16 MiB puts"
        print(f"lockstep rate tls-flood ({args.flood:g} history queries/s{what}) / tls: "
              f"{rate:.3f} (goal >= 0.8); medians {med['tls-flood']:.1f} / {med['tls']:.1f} "
              "steps/s")  # fmt: skip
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
