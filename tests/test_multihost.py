"""One co-simulation over several "hosts": network namespaces on one bridge (router, master,
two node hosts), every process with its identity from `cosim bus certs` (mutual TLS, the
router's default-deny access control). Marked `netns`; CI (root, iproute2) runs them, elsewhere
they skip saying why.

One run of the quad (all seven nodes on two hosts) carries the attacks at once: a watcher
that also puts on @ctl/step and @ctl/stop, a second `motor_1` session forging motor_2's
answers and errors and putting stop, clients without a certificate, with another CA's, and
plain TCP. The run must complete bitwise equal to a local run of the same stop time. A crane
run publishing every step, flooded with history queries while the master's host reaches the
router through a throttling relay, too (its history answered by the master's history
process, cosim/run/history.py)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from multihost_helpers import (
    Hosts,
    clean_leftovers,
    cosim,
    counts,
    intruder_cmd,
    require_netns,
    router_cmd,
    wait_exit,
    wait_line,
)

from cosim.buscerts import HISTORY_QUERY_HZ, read_config
from cosim.fmi import DEFAULT_FMU_DIR, resolve_fmus
from cosim.results import load_run
from cosim.spec import load_scenario

pytestmark = pytest.mark.netns

#: stop times of the runs (the local reference runs use the same)
QUAD_STOP, CRANE_STOP = "1.0", "2.0"
PORT = 7447  # inside the router's namespace: nothing else listens there
PLACEMENT = {
    "quad_cube": {
        "n1": ["trajectory", "controller", "motor_1", "motor_2"],
        "n2": ["motor_3", "motor_4", "body"],
    },
    "crane_smooth": {"n1": ["trajectory"], "n2": ["crane"]},
}


#: the quad's publishing in the namespaces: every step (see the quad fixture)
PUBLISH_EVERY = 1


def _local(scenario: str, stop: str, out: Path) -> None:
    proc = subprocess.run(
        cosim("run", scenario, "--stop-time", stop, "--out", str(out), "--no-progress",
              "--no-plots", "--publish-every", "0"),
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr


def _certs(hosts: Hosts, scenario: str, out: Path, run_id: str, *more: str) -> Path:
    """The identities of ``scenario`` confined to ``run_id``; ``more``: flags (--ca-key,
    --join)."""
    placement = PLACEMENT[scenario]
    san = [f"{c}={hosts.address(h)}" for h, comps in placement.items() for c in comps]
    san += [f"master={hosts.address('master')}", f"watch={hosts.address('master')}"]
    proc = subprocess.run(
        cosim("bus", "certs", str(out), "--scenario", scenario, "--router",
              f"{hosts.address('router')}:{PORT}", "--hosts", ",".join(san), "--run-id",
              run_id, *more),
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    return out


def _deploy(hosts: Hosts, scenario: str, certs: Path, run_id: str, stop: str, tmp: Path,
            before_master=None, master_args: tuple[str, ...] = (),
            master_config: Path | None = None):  # fmt: skip
    """The nodes on their hosts (ready), ``before_master()``, then the master (the router
    runs already: ``lab``) with ``master_args`` more and its zenoh config (default
    ``master.json5``); returns the master's process, its results folder, its ready file and
    the node processes."""
    sc = load_scenario(scenario)
    fmus = resolve_fmus(sc, DEFAULT_FMU_DIR)
    nodes = {}
    for host, comps in PLACEMENT[scenario].items():
        for c in comps:
            log = tmp / f"node-{c}.log"
            node = hosts.popen(host, cosim(
                "node", "--scenario", scenario, "--component", c, "--run-id", run_id,
                "--fmu", f"{c}={fmus[c]}", "--stop-time", stop,
                "--zenoh-config", str(certs / f"{c}.json5"), "--wait-timeout", "300",
            ), log)  # fmt: skip
            wait_line(log, r"ready \(run", node)
            nodes[c] = node
    if before_master is not None:
        before_master()
    out, ready = tmp / "dist", tmp / "ready"
    master = hosts.popen("master", cosim(
        "run", scenario, "--distributed", "--no-spawn", "--run-id", run_id, "--stop-time",
        stop, "--zenoh-config", str(master_config or certs / "master.json5"), "--out", str(out),
        "--ready-file", str(ready), "--no-progress", "--no-plots", "--startup-timeout", "120",
        "--step-timeout", "30",  # the quad's body node is paused for a moment (below)
        *master_args,
    ), tmp / "master.log")  # fmt: skip
    return master, out, ready, nodes


def _wait_file(path: Path, proc: subprocess.Popen, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while not path.exists():
        if proc.poll() is not None:
            pytest.fail(f"the master ended ({proc.returncode}) before its first step")
        if time.monotonic() > deadline:
            pytest.fail(f"{path} not written within {timeout:g} s")
        time.sleep(0.02)


def _client_config(path: Path, endpoint: str, **tls) -> Path:
    """A zenoh client config written by hand (JSON is JSON5)."""
    tls = {k: str(v) for k, v in tls.items()} | {"enable_mtls": True}
    conf = {"mode": "client", "connect": {"endpoints": [endpoint]},
            "transport": {"link": {"tls": tls}}}  # fmt: skip
    path.write_text(json.dumps(conf))
    return path


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    """The namespaces (removed at the end, whatever happens)."""
    require_netns()
    clean_leftovers()

    def terminated(signum, frame):  # SIGTERM of the test run: the finally below still runs
        raise SystemExit(128 + signum)

    previous = signal.signal(signal.SIGTERM, terminated)
    hosts = Hosts(["router", "master", "n1", "n2"])
    try:
        # two runs on one router, one CA: the crane's identities issued with the quad's CA
        # key, its router config holding both runs' policies (--join)
        tmp = tmp_path_factory.mktemp("multihost")
        runs = {"quad_cube": f"mh-{os.getpid()}", "crane_smooth": f"mhc-{os.getpid()}"}
        quad = _certs(hosts, "quad_cube", tmp / "certs-quad", runs["quad_cube"])
        crane = _certs(hosts, "crane_smooth", tmp / "certs-crane", runs["crane_smooth"],
                       "--ca-key", str(quad / "ca.key"), "--join", str(quad / "router.json5"))
        router_log = tmp / "router.log"
        router = hosts.popen("router", router_cmd(crane / "router.json5"), router_log)
        wait_line(router_log, "listening on tls/", router)
        yield hosts, tmp, {"quad_cube": quad, "crane_smooth": crane}, runs
    finally:
        hosts.close()
        signal.signal(signal.SIGTERM, previous)
        assert hosts.leftovers() == []


@pytest.fixture(scope="module")
def quad(lab):
    """The quad over the namespaces with every attack going on; what each side saw."""
    hosts, tmp, all_certs, runs = lab
    tmp = tmp / "quad"
    tmp.mkdir()
    certs = all_certs["quad_cube"]
    run_id = runs["quad_cube"]
    other = _certs(hosts, "quad_cube", tmp / "other-ca", run_id)
    endpoint = f"tls/{hosts.address('router')}:{PORT}"
    nocert = _client_config(tmp / "nocert.json5", endpoint, root_ca_certificate=certs / "ca.pem")
    foreign = _client_config(  # the right CA, a certificate of another one
        tmp / "foreign.json5", endpoint, root_ca_certificate=certs / "ca.pem",
        connect_certificate=other / "watch.pem", connect_private_key=other / "watch.key",
    )  # fmt: skip
    intruders = {}
    flood = tmp / "flood"
    key = f"cosim/{run_id}/body/x"
    early_log = tmp / "watch-early.log"
    early = []

    def start_intruders():  # before the master: they see (and attack) every step
        # the read-only identity floods: 100 history queries a second, 16 MiB puts
        # (once the legitimate watcher has its history: under the flood, history replies,
        # droppable, may be lost; the run's messages may not)
        intruders["watch"] = hosts.popen("master", intruder_cmd(
            "--zenoh-config", str(certs / "watch.json5"), "--run-id", run_id, "--ctl",
            "--queries", "100", "--big", "motor_1", "--after", str(flood),
        ), tmp / "intruder-watch.log")
        # a node identity: forges, puts 16 MiB on its own answer key, puts on every run
        intruders["motor_1"] = hosts.popen("n1", intruder_cmd(
            "--zenoh-config", str(certs / "motor_1.json5"), "--run-id", run_id, "--ctl",
            "--forge", "motor_2", "--big", "motor_1", "--wild", "motor_1",
        ), tmp / "intruder-motor_1.log")  # fmt: skip
        for name, proc in intruders.items():
            wait_line(tmp / f"intruder-{name}.log", "intruder ready", proc)
        # a watcher from the start: it says when the master has put the first batch of
        # samples (the master puts a signal's samples BATCH points at once)
        early.append(hosts.popen("master", cosim(
            "watch", key, "--count", "1", "--zenoh-config", str(certs / "watch.json5"),
        ), early_log))  # fmt: skip
        wait_line(early_log, "watching", early[0])

    # every step published (not every 20th): the first batch goes out early in the run, and
    # each history answer is about 1 MB. It is made by the master's history process
    # (cosim.run.history), in its own session: answered in the master's session, its final
    # waited behind the droppable replies until zenoh closed the master's session under load
    # (docs/multihost.md, "Bounded clients")
    every = ("--publish-every", str(PUBLISH_EVERY))
    master, out, ready, nodes = _deploy(hosts, "quad_cube", certs, run_id, QUAD_STOP, tmp,
                                        before_master=start_intruders, master_args=every)
    _wait_file(ready, master, 300)
    wait_line(early_log, rf"^{key}  0\.000000 ", early[0], timeout=120)
    # the run holds still (its body node stopped) while the late watcher joins: whatever the
    # speed of the machine, it meets a running master after the first batch went out and
    # must get the samples so far from the history; a few seconds, well inside zenoh's
    # session lease (10 s). Then the refused clients start: they try while the run goes on.
    os.kill(nodes["body"].pid, signal.SIGSTOP)
    n_samples = round(float(QUAD_STOP) / (0.001 * PUBLISH_EVERY)) + 1
    watch_log = tmp / "watch.log"
    clients = {
        "nocert": ["--zenoh-config", str(nocert)],
        "wrong-ca": ["--zenoh-config", str(other / "watch.json5")],
        "foreign-cert": ["--zenoh-config", str(foreign)],
        "plain-tcp": ["--mode", "client", "--connect", f"tcp/{hosts.address('router')}:{PORT}"],
    }
    started = {}
    sc = load_scenario("quad_cube")
    duplicate = cosim("node", "--scenario", "quad_cube", "--component", "body", "--run-id",
                      run_id, "--fmu", f"body={resolve_fmus(sc, DEFAULT_FMU_DIR)['body']}",
                      "--zenoh-config", str(certs / "body.json5"))  # fmt: skip
    try:
        watch = hosts.popen("master", cosim("watch", key, "--count", str(n_samples),
                                            "--zenoh-config", str(certs / "watch.json5")),
                            watch_log)  # fmt: skip
        # a second body node joins in the middle of the run: it refuses to start
        second_body = hosts.popen("n2", duplicate, tmp / "node-body-2.log")
        wait_line(watch_log, rf"^{key}  0\.000000 ", watch, timeout=8)  # t = 0: history
        flood.touch()
        for name, args in clients.items():
            started[name] = (time.monotonic(), hosts.popen(
                "master", cosim("watch", "--run", run_id, "--duration", "60", *args),
                tmp / f"client-{name}.log",
            ))  # fmt: skip
    finally:
        os.kill(nodes["body"].pid, signal.SIGCONT)
    refused = {}
    for name, (t0, proc) in started.items():
        rc = wait_exit(proc, 30, f"the {name} client")
        refused[name] = (rc, time.monotonic() - t0, (tmp / f"client-{name}.log").read_text())
    second_rc = wait_exit(second_body, 60, "the second body node")
    master_rc = wait_exit(master, 600, "the master")
    seen = {}
    for name, proc in intruders.items():
        proc.send_signal(signal.SIGTERM)
        wait_exit(proc, 30, f"the {name} intruder")
        seen[name] = counts(tmp / f"intruder-{name}.log")
    if master_rc != 0:  # the watcher would wait for samples that never come: say why
        for proc in (watch, early[0]):
            proc.kill()
            proc.wait()
        lines = (tmp / "master.log").read_text().strip().splitlines()
        pytest.fail(f"the master failed ({master_rc}): {lines[-1] if lines else 'no output'}")
    watch_rc = wait_exit(watch, 60, "the watcher")
    wait_exit(early[0], 30, "the early watcher")
    local = tmp / "local"
    _local("quad_cube", QUAD_STOP, local)
    return {
        "master": (master_rc, (tmp / "master.log").read_text()),
        "out": out, "local": local, "refused": refused, "intruders": seen,
        "watch": (watch_rc, (tmp / "watch.log").read_text(), key, n_samples),
        "certs": certs,
        "second_body": (second_rc, (tmp / "node-body-2.log").read_text()),
    }  # fmt: skip


def test_quad_across_hosts_is_bitwise_local(quad):
    rc, log = quad["master"]
    assert rc == 0, log
    dist, local = quad["out"], quad["local"]
    assert (dist / "results.csv").read_bytes() == (local / "results.csv").read_bytes()
    meta = load_run(dist).meta
    assert meta["mode"] == "distributed" and meta["status"] == "ok"
    bus = meta["bus"]
    assert bus["config"] == str(quad["certs"] / "master.json5") and bus["mode"] == "client"
    assert bus["connect"][0].startswith("tls/10.251.")
    text = (dist / "run.json").read_text() + (dist / "summary.md").read_text()
    assert "PRIVATE KEY" not in text and "master.json5" in (dist / "summary.md").read_text()


def test_watch_identity_gets_signals_and_history(quad):
    rc, log, key, n = quad["watch"]
    assert rc == 0, log
    rows = [ln.split() for ln in log.splitlines() if ln.startswith(key + " ")]
    assert len(rows) == n
    got = {round(float(t) * 1000): float(v) for _, t, v in rows}
    run = load_run(quad["out"])
    x = run.column("body.x")
    # the watcher joined after the first batch had gone out: t = 0 came from the history
    assert sorted(got) == list(range(0, len(x), PUBLISH_EVERY))
    assert all(got[k] == x[k] for k in got)  # printed with 17 digits: exact


def test_watch_and_motor_1_puts_change_nothing(quad):
    """Their puts on @ctl/step, @ctl/stop, motor_2's done and error keys and every run's
    (``cosim/*/...``), the 16 MiB puts and the watcher's 100 history queries a second went
    out during the run (counted) and the router dropped them (or held the queries to its
    rate): the run completed, bitwise equal, and the master saw none of them (it warns of
    every answer that does not fit)."""
    rc, log = quad["master"]
    watch, motor_1 = quad["intruders"]["watch"], quad["intruders"]["motor_1"]
    assert watch["ctl_puts"] > 0 and watch["big_puts"] > 0
    # it asked 100 a second (on a timetable) while it flooded
    assert watch["queries"] >= 0.9 * 100 * watch["flood_s"] > 0, watch
    # the router passed at most HISTORY_QUERY_HZ a second of them (zenoh's downsampling
    # passes one, then none for 1 / HISTORY_QUERY_HZ s): those are all that were answered,
    # each with the history of every signal
    assert 1 <= watch["answered"] <= HISTORY_QUERY_HZ * watch["flood_s"] + 2, watch
    assert watch["replies"] >= watch["answered"]
    assert motor_1["ctl_puts"] > 0 and motor_1["forged_puts"] > 0
    assert motor_1["big_puts"] > 0 and motor_1["wild_puts"] > 0
    assert motor_1["steps_seen"] > 0  # it may hear the steps, as motor_1 does
    assert rc == 0 and "forged" not in log and "ignored" not in log
    assert (quad["out"] / "results.csv").read_bytes() == (
        quad["local"] / "results.csv"
    ).read_bytes()


def test_a_second_node_of_a_component_refuses_to_join_a_running_run(quad):
    rc, log = quad["second_body"]
    assert rc == 4, log
    assert "duplicate node for body on host" in log and "not starting another" in log
    assert quad["master"][0] == 0


@pytest.mark.parametrize("name", ["nocert", "wrong-ca", "foreign-cert", "plain-tcp"])
def test_clients_outside_the_ca_are_refused_in_one_line(quad, name):
    rc, elapsed, log = quad["refused"][name]
    lines = [ln for ln in log.splitlines() if ln.strip()]
    assert rc == 5, log
    assert len(lines) == 1 and lines[0].startswith("cosim watch: error: "), log
    expected = {
        "nocert": "requires a client certificate",
        "wrong-ca": "certificate is not accepted",
        "foreign-cert": "rejects this client's certificate",
        "plain-tcp": "speaks TLS",
    }[name]
    assert expected in lines[0]
    if name == "plain-tcp":
        assert elapsed < 5.0, f"a plain-TCP client took {elapsed:.1f} s to fail"


def test_crane_across_hosts_is_bitwise_local(lab, quad):
    """The second run on the quad's router, with identities of its own (the quad's CA): the
    crane identity's puts on ``cosim/*/@ctl/error/crane`` and ``cosim/*/@ctl/stop`` reach
    no run, the quad's watch identity reads nothing of it while the crane's reads it."""
    hosts, tmp, all_certs, runs = lab
    certs, run_id = all_certs["crane_smooth"], runs["crane_smooth"]
    tmp = tmp / "crane"
    tmp.mkdir()
    key = f"cosim/{run_id}/crane/payload_x"
    watchers, intruder = {}, None

    def before_master():
        nonlocal intruder
        intruder = hosts.popen("n2", intruder_cmd(
            "--zenoh-config", str(certs / "crane.json5"), "--run-id", run_id, "--wild", "crane",
        ), tmp / "intruder-crane.log")  # fmt: skip
        wait_line(tmp / "intruder-crane.log", "intruder ready", intruder)
        for name, files in (("own", certs), ("quad", all_certs["quad_cube"])):
            log = tmp / f"watch-{name}.log"
            watchers[name] = hosts.popen("master", cosim(
                "watch", key, "--duration", "60", "--count", "5",
                "--zenoh-config", str(files / "watch.json5")), log)  # fmt: skip
            wait_line(log, "watching", watchers[name])

    master, out, _, _ = _deploy(hosts, "crane_smooth", certs, run_id, CRANE_STOP, tmp,
                                before_master)  # fmt: skip
    rc = wait_exit(master, 600, "the crane master")
    assert rc == 0, (tmp / "master.log").read_text()
    assert wait_exit(watchers["own"], 60, "the crane's watcher") == 0
    watchers["quad"].send_signal(signal.SIGTERM)
    wait_exit(watchers["quad"], 30, "the quad's watcher")
    intruder.send_signal(signal.SIGTERM)
    wait_exit(intruder, 30, "the crane intruder")
    assert counts(tmp / "intruder-crane.log")["wild_puts"] > 0
    own = (tmp / "watch-own.log").read_text()
    assert sum(ln.startswith(key + " ") for ln in own.splitlines()) == 5, own
    other = (tmp / "watch-quad.log").read_text()
    assert "watching" in other and not any(ln.startswith(key + " ") for ln in other.splitlines())
    _local("crane_smooth", CRANE_STOP, tmp / "local")
    assert (out / "results.csv").read_bytes() == (tmp / "local" / "results.csv").read_bytes()
    assert np.isfinite(load_run(out).data).all()


#: the slowed router of the history test: each client connection of the master's host may
#: send this many bytes/s into the router (the relay's cap), each way delayed this many s
SLOW_RATE, SLOW_DELAY = 200_000, 0.0005


def test_history_flood_through_a_slow_router_leaves_the_run_bitwise_local(lab):
    """The defect the history process ends: a run publishing every step with its whole
    history (here every point of the crane's 2 s), the watch identity asking for that history
    100 times a second, the master's host reaching the router only through a relay that reads
    at most ``SLOW_RATE`` bytes/s of each connection (the master's and its history
    process's). History answers wait in the history process's transport, never in the
    master's: the run ends ok, bitwise equal to a local run. (Served in the master's own
    session, the answers' final messages waited in its transport until zenoh closed it.)"""
    hosts, tmp, all_certs, runs = lab
    certs, run_id = all_certs["crane_smooth"], runs["crane_smooth"]
    tmp = tmp / "slow"
    tmp.mkdir()
    router = hosts.address("router")
    relay_log = tmp / "relay.log"
    relay = hosts.popen("router", [
        sys.executable, str(Path(__file__).with_name("delay_relay.py")),
        f"{router}:{PORT + 1}", f"{router}:{PORT}", str(SLOW_DELAY), str(SLOW_RATE),
    ], relay_log)  # fmt: skip
    wait_line(relay_log, "relay ready", relay)
    conf = read_config(certs / "master.json5")
    conf["connect"]["endpoints"] = [f"tls/{router}:{PORT + 1}"]  # the router's name: its SAN
    slow = certs / "master-slow.json5"
    slow.write_text(json.dumps(conf))
    intruder = None

    def flood():
        nonlocal intruder
        intruder = hosts.popen("master", intruder_cmd(
            "--zenoh-config", str(certs / "watch.json5"), "--run-id", run_id, "--queries", "100",
        ), tmp / "intruder-watch.log")  # fmt: skip
        wait_line(tmp / "intruder-watch.log", "intruder ready", intruder)

    master, out, _, _ = _deploy(hosts, "crane_smooth", certs, run_id, CRANE_STOP, tmp, flood,
                                master_args=("--publish-every", "1"), master_config=slow)
    rc = wait_exit(master, 600, "the crane master")
    intruder.send_signal(signal.SIGTERM)
    wait_exit(intruder, 30, "the watch intruder")
    relay.send_signal(signal.SIGTERM)
    wait_exit(relay, 30, "the relay")
    log = (tmp / "master.log").read_text()
    assert rc == 0, log
    seen = counts(tmp / "intruder-watch.log")
    assert seen["queries"] > 0 and seen["answered"] >= 1, seen  # the flood reached the history
    moved = dict(kv.split("=") for kv in wait_line(relay_log, "relay bytes", relay).split()[2:])
    assert float(moved["waited_s"]) > 0, moved  # the cap held the master's host back
    _local("crane_smooth", CRANE_STOP, tmp / "local")
    assert (out / "results.csv").read_bytes() == (tmp / "local" / "results.csv").read_bytes()
    meta = load_run(out).meta
    assert meta["status"] == "ok" and meta["stats"]["history"]["served_by"] == "history process"
    print("history:", meta["stats"]["history"], "relay:", moved, "flood:", seen)


def test_namespaces_and_processes_removed_on_failure():
    """An exception while the hosts have a process running: all of it is gone after
    ``close``; namespaces of a dead earlier run under the prefix are removed too."""
    require_netns()
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = f"cosimmh{dead.pid}-router"
    subprocess.run(["ip", "netns", "add", stale], check=True)
    assert stale in clean_leftovers()
    hosts = Hosts(["a", "b"], net=7, tag="t")
    proc = None
    try:
        with pytest.raises(RuntimeError, match="boom"):
            try:
                proc = hosts.popen("a", [sys.executable, "-c", "import time; time.sleep(600)"],
                                   Path(os.devnull))  # fmt: skip
                ok = hosts.run("b", [sys.executable, "-c", "print('up')"], timeout=30)
                assert ok.stdout.strip() == "up"
                raise RuntimeError("boom")
            finally:
                hosts.close()
        assert hosts.leftovers() == []
        assert proc.poll() is not None
        names = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
        assert stale not in names
    finally:
        hosts.close()
