"""zenoh's own config file (loading, merging, errors) and `cosim bus certs` (CA, identities,
keys 0600, configs, access control) on loopback; the same access control between network
namespaces is in tests/test_multihost.py."""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest
import zenoh
from cryptography import x509
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID
from multihost_helpers import cosim, counts, intruder_cmd, router_cmd, wait_exit, wait_line
from test_master_fixtures import fixture_fmus, loop_scenario  # noqa: F401

from cosim.bus import (
    BusConfig,
    BusError,
    end_key,
    free_port,
    load_config_file,
    open_session,
    resolve_config,
    zenoh_config,
)
from cosim.buscerts import access_control, answer_names, identities, write_certs
from cosim.results import load_run
from cosim.spec import load_scenario, parse_scenario
from cosim.spec.bus import ENV_CONFIG, ENV_CONNECT, ENV_MODE


@pytest.fixture(scope="module")
def quad_certs(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("certs")
    write_certs(out, load_scenario("quad_cube"), router="10.9.0.1:7500",
                hosts={"body": ["box2", "10.9.0.3"]})  # fmt: skip
    return out


def _cert(path: Path) -> x509.Certificate:
    return x509.load_pem_x509_certificate(path.read_bytes())


def _sans_of(cert: x509.Certificate) -> list[str]:
    try:
        ext = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    except x509.ExtensionNotFound:
        return []
    return [str(v) for v in ext.get_values_for_type(x509.IPAddress)] + \
        ext.get_values_for_type(x509.DNSName)  # fmt: skip


def _usage(cert: x509.Certificate) -> set:
    return set(cert.extensions.get_extension_for_class(x509.ExtendedKeyUsage).value)


def test_certs_identities_keys_and_sans(quad_certs):
    """Roles in the certificates: the router's alone serves (serverAuth, its own host only),
    every other one is a client (clientAuth, its --hosts only); the CA's key is kept 0600."""
    names = ["router", "master", "trajectory", "controller", "motor_1", "motor_2", "motor_3",
             "motor_4", "body", "watch", "control"]  # fmt: skip
    ca = _cert(quad_certs / "ca.pem")
    assert ca.extensions.get_extension_for_class(x509.BasicConstraints).value.ca
    for name in names:
        key = quad_certs / f"{name}.key"
        assert stat.S_IMODE(key.stat().st_mode) == 0o600, name
        cert = _cert(quad_certs / f"{name}.pem")
        assert cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value == name
        assert cert.issuer == ca.subject
        ca.public_key().verify(cert.signature, cert.tbs_certificate_bytes,
                               ec.ECDSA(cert.signature_hash_algorithm))  # fmt: skip
        assert "PRIVATE KEY" in key.read_text()
        assert "PRIVATE KEY" not in (quad_certs / f"{name}.json5").read_text()
        role = ExtendedKeyUsageOID.SERVER_AUTH if name == "router" else (
            ExtendedKeyUsageOID.CLIENT_AUTH)  # fmt: skip
        assert _usage(cert) == {role}, name
    assert _sans_of(_cert(quad_certs / "router.pem")) == ["10.9.0.1"]
    assert sorted(_sans_of(_cert(quad_certs / "body.pem"))) == ["10.9.0.3", "box2"]
    assert _sans_of(_cert(quad_certs / "watch.pem")) == []
    assert stat.S_IMODE((quad_certs / "ca.key").stat().st_mode) == 0o600  # kept, private
    assert stat.S_IMODE(quad_certs.stat().st_mode) == 0o700


def test_configs_load_with_zenohs_loader(quad_certs):
    router = load_config_file(quad_certs / "router.json5")
    assert json.loads(router.get_json("mode")) == "router"
    assert json.loads(router.get_json("listen/endpoints")) == ["tls/10.9.0.1:7500"]
    tls = json.loads(router.get_json("transport/link/tls"))
    assert tls["enable_mtls"] is True
    assert tls["listen_certificate"] == str(quad_certs / "router.pem")  # from the file's folder
    acl = json.loads(router.get_json("access_control"))
    assert acl["enabled"] and acl["default_permission"] == "deny"
    master = resolve_config(BusConfig(config=str(quad_certs / "master.json5")))
    assert master.mode == "client" and master.connect == ("tls/10.9.0.1:7500",)


def test_access_control_per_identity():
    sc = load_scenario("quad_cube")
    acl = access_control(sc, identities(sc), run_id="r1")
    by_subject = {p["subjects"][0]: p["rules"] for p in acl["policies"]}
    rules = {r["id"]: r for r in acl["rules"]}

    def allowed(identity, message, flow):
        return {k for rid in by_subject[identity] for k in rules[rid]["key_exprs"]
                if message in rules[rid]["messages"] and flow in rules[rid]["flows"]}  # fmt: skip

    assert allowed("master", "put", "ingress") >= {"cosim/r1/@ctl/step", "cosim/r1/@ctl/stop"}
    # nodes publish no signals: their one put is their answers and errors
    assert allowed("motor_1", "put", "ingress") == {
        "cosim/r1/@ctl/done/motor_1", "cosim/r1/@ctl/error/motor_1"
    }  # fmt: skip
    assert allowed("watch", "put", "ingress") == set()
    assert allowed("watch", "declare_subscriber", "ingress") == {
        "cosim/r1/**", "cosim/r1/*/@text/*", "cosim/r1/@event"}  # fmt: skip
    # live control: the control identity asks, the master answers; no one else may ask
    assert allowed("control", "query", "ingress") == {"cosim/r1/@ctl/command"}
    assert allowed("control", "put", "ingress") == set()
    assert "cosim/r1/@ctl/command" in allowed("master", "declare_queryable", "ingress")
    assert "cosim/r1/@ctl/command" not in allowed("watch", "query", "ingress")
    assert "cosim/r1/@ctl/command" not in allowed("motor_1", "query", "ingress")
    assert allowed("master", "put", "ingress") >= {"cosim/r1/*/@text/*", "cosim/r1/@event"}
    assert {p["subjects"][0] for p in acl["policies"]} == {
        "master", "watch", "control", "trajectory", "controller", "motor_1", "motor_2",
        "motor_3", "motor_4", "body",
    }  # fmt: skip
    # every rule names run r1's keys only; without a run id, the scenario's run ids
    assert all(k.startswith("cosim/r1/") for r in acl["rules"] for k in r["key_exprs"])
    prefixed = access_control(sc, identities(sc))
    assert {k.split("/")[1] for r in prefixed["rules"] for k in r["key_exprs"]} == {
        "quad_cube-$*"}  # fmt: skip
    # the master's raw batches (its history process reads them, the same identity): no
    # other identity may put, read or ask there, and no rule on cosim/r1/** reaches them
    raw = zenoh.KeyExpr("cosim/r1/@raw/body/x")
    for identity, policy in by_subject.items():
        reach = {m for rid in policy for m in rules[rid]["messages"]
                 for k in rules[rid]["key_exprs"] if zenoh.KeyExpr(k).intersects(raw)}
        assert reach == ({"put", "declare_subscriber"} if identity == "master" else set()), (
            identity, reach)  # fmt: skip
    assert zenoh.KeyExpr("cosim/r1/@raw/**").includes(zenoh.KeyExpr(end_key("r1")))
    scoped = identities(sc, run_id="r1")
    assert [i.common_name for i in scoped][:2] == ["router@r1", "master@r1"]


def test_group_identity_answers_per_level():
    sc = load_scenario("quad_cube")
    # Jacobi: one level; Gauss-Seidel (if --coupling changes it): the motors' own level
    names = answer_names(sc, ["trajectory", "controller"])
    assert names[0] == "trajectory,controller"
    ids = identities(sc, [["trajectory", "controller"], ["motor_1", "motor_2", "motor_3",
                                                        "motor_4"], ["body"]])  # fmt: skip
    assert [i.name for i in ids] == ["router", "master", "trajectory+controller",
                                     "motor_1+motor_2+motor_3+motor_4", "body", "watch",
                                     "control"]
    with pytest.raises(ValueError, match="exactly once"):
        identities(sc, [["trajectory"]])


def test_certs_command_rejects_bad_flags(tmp_path):
    for args, what in ((["--router", "h:0"], "--router"), (["--hosts", "nobody=1.2.3.4"], "nobody"),
                       (["--days", "0"], "--days")):  # fmt: skip
        proc = subprocess.run(cosim("bus", "certs", str(tmp_path / "c"), *args),
                              capture_output=True, text=True, timeout=60)  # fmt: skip
        assert proc.returncode == 2 and what in proc.stderr, proc.stderr
        assert len(proc.stderr.strip().splitlines()) == 1


# --------------------------------------------------------------------------- config files
def test_defaults_unchanged_without_a_file():
    conf = zenoh_config(BusConfig(), listen=("tcp/127.0.0.1:7447",))
    assert json.loads(conf.get_json("mode")) == "peer"
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False
    assert json.loads(conf.get_json("listen/endpoints")) == ["tcp/127.0.0.1:7447"]
    assert json.loads(conf.get_json("transport/link/tls"))["root_ca_certificate"] is None
    assert resolve_config(BusConfig()) == BusConfig()


def test_bad_file_is_one_line_naming_it(tmp_path):
    bad = tmp_path / "bad.json5"
    bad.write_text('{ mode: "client", connect: { endpoints: [ }')
    with pytest.raises(BusError, match=rf"zenoh config {bad}:1:\d+: JSON5 syntax"):
        load_config_file(bad)
    proc = subprocess.run(cosim("watch", "--zenoh-config", str(bad), "--duration", "1"),
                          capture_output=True, text=True, timeout=60)  # fmt: skip
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 5 and len(lines) == 1 and str(bad) in lines[0], proc.stderr
    typo = tmp_path / "typo.json5"
    typo.write_text('{ mode: "clinet" }')
    with pytest.raises(BusError, match="typo.json5"):
        resolve_config(BusConfig(config=str(typo)))


def test_missing_certificate_names_file_and_certificate(tmp_path, quad_certs):
    conf = tmp_path / "master.json5"
    conf.write_text((quad_certs / "master.json5").read_text())  # its ca.pem is not here
    with pytest.raises(BusError) as err:
        open_session(BusConfig(config=str(conf), origins={"config": "--zenoh-config"}))
    text = str(err.value)
    assert str(conf) in text and "root_ca_certificate" in text and "ca.pem" in text
    assert "\n" not in text


def test_file_mode_and_endpoints_merge_under_env_and_scenario(tmp_path, monkeypatch):
    f = tmp_path / "z.json5"
    f.write_text('{ mode: "client", connect: { endpoints: ["tcp/127.0.0.1:7999"] } }')
    cfg = resolve_config(BusConfig(config=str(f)))
    assert cfg.mode == "client" and cfg.connect == ("tcp/127.0.0.1:7999",)
    assert cfg.origin("connect") == str(f)
    # the environment overrides the file
    monkeypatch.setenv(ENV_CONFIG, str(f))
    monkeypatch.setenv(ENV_CONNECT, "tcp/127.0.0.1:7001")
    monkeypatch.setenv(ENV_MODE, "peer")
    cfg = resolve_config(BusConfig.from_env())
    assert cfg.config == str(f) and cfg.connect == ("tcp/127.0.0.1:7001",) and cfg.mode == "peer"
    # a flag wins over the environment
    other = tmp_path / "other.json5"
    other.write_text("{}")
    flagged = BusConfig().with_config_file(str(other), "--zenoh-config").with_env()
    assert flagged.config == str(other)
    monkeypatch.delenv(ENV_CONFIG)
    monkeypatch.delenv(ENV_CONNECT)
    monkeypatch.delenv(ENV_MODE)
    # a scenario's [bus] config, relative to the scenario; its (non-empty) endpoints win
    text = (load_scenario("quad_cube").path.read_text()
            .replace('mode = "peer"', 'config = "z.json5"')
            .replace('connect = []', 'connect = ["tcp/127.0.0.1:7002"]'))  # fmt: skip
    path = tmp_path / "sc.toml"
    path.write_text(text)
    sc = parse_scenario(text, path)
    assert sc.bus.config == str(f)
    cfg = resolve_config(sc.bus.with_env())
    assert cfg.mode == "client" and cfg.connect == ("tcp/127.0.0.1:7002",)
    bad = text.replace('config = "z.json5"', "config = 3")
    with pytest.raises(ValueError, match=r"sc.toml:\d+"):
        parse_scenario(bad, path)


# --------------------------------------------------------------------------- the policy at work
def _start_nodes(sc, run_id, env_for, tmp: Path) -> list[subprocess.Popen]:
    procs = []
    for c in sc.components:
        log = tmp / f"node-{c.name}.log"
        with open(log, "wb") as out:
            proc = subprocess.Popen(
                cosim("node", "--scenario", str(sc.path), "--component", c.name, "--run-id",
                      run_id, "--wait-timeout", "120", "--idle-timeout", "20"),
                stdout=out, stderr=subprocess.STDOUT, env=env_for(c.name),
            )  # fmt: skip
        procs.append(proc)
        wait_line(log, r"ready \(run", proc)
    return procs


def _attacked_run(sc, tmp: Path, env_for, intruder_env, router_args,
                  run_id: str) -> tuple[int, dict, Path]:  # fmt: skip
    """Router, nodes, an intruder putting stop and forging src's answers, the master; returns
    the master's exit code, the intruder's counts and the run folder."""
    router_log = tmp / "router.log"
    procs = []
    try:
        with open(router_log, "wb") as out:
            router = subprocess.Popen(router_args, stdout=out, stderr=subprocess.STDOUT)
        procs.append(router)
        wait_line(router_log, "listening on", router)
        procs += _start_nodes(sc, run_id, env_for, tmp)
        with open(tmp / "intruder.log", "wb") as out:
            intruder = subprocess.Popen(
                intruder_cmd("--run-id", run_id, "--ctl", "--forge", "amp", "--outputs", "1",
                             "--every", "0.005"),
                stdout=out, stderr=subprocess.STDOUT, env=intruder_env,
            )  # fmt: skip
        procs.append(intruder)
        wait_line(tmp / "intruder.log", "intruder ready", intruder)
        out_dir = tmp / "run"
        master = subprocess.run(
            cosim("run", str(sc.path), "--distributed", "--no-spawn", "--run-id", run_id,
                  "--out", str(out_dir), "--no-progress", "--no-plots", "--startup-timeout", "15"),
            capture_output=True, text=True, timeout=300, env=env_for("master"),
        )  # fmt: skip
        intruder.terminate()
        wait_exit(intruder, 30, "the intruder")
        (tmp / "master.log").write_text(master.stderr)
        return master.returncode, counts(tmp / "intruder.log"), out_dir
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
            p.wait(timeout=10)


def test_router_drops_what_an_identity_may_not_put(fixture_fmus, tmp_path):  # noqa: F811
    """Control first: on a plain router the intruder's puts end or corrupt the run; behind the
    certificates' router (TLS, access control) the same intruder, as motor-like identity
    ``integ``, changes nothing: the run is bitwise equal to a local one."""
    sc = loop_scenario(fixture_fmus, tmp_path, stop=2.0, step=0.01)
    from cosim.run import run_local

    local = run_local(sc)
    # control: no access control
    plain = tmp_path / "plain"
    plain.mkdir()
    port = free_port()
    env = dict(os.environ, COSIM_ZENOH_MODE="client",
               COSIM_ZENOH_CONNECT=f"tcp/127.0.0.1:{port}", COSIM_ZENOH_LISTEN="")  # fmt: skip
    env.pop(ENV_CONFIG, None)
    rc, seen, out = _attacked_run(
        sc, plain, lambda _: env, env,
        [sys.executable, "-m", "cosim.bus", "router", "--listen", f"tcp/127.0.0.1:{port}"],
        f"acl-{os.getpid()}-plain",
    )  # fmt: skip
    assert seen["ctl_puts"] > 0 and seen["steps_seen"] > 0
    # (the stop puts end the nodes before the master's hello, or the forged answers win)
    changed = rc != 0 or (out / "results.csv").read_bytes() != _csv(local, tmp_path / "l1")
    assert changed, "the intruder had no effect even without access control"
    # the certificates' router
    secure = tmp_path / "secure"
    secure.mkdir()
    certs = secure / "certs"
    run_id = f"acl-{os.getpid()}-secure"
    write_certs(certs, sc, router=f"127.0.0.1:{free_port()}", run_id=run_id)
    base = {k: v for k, v in os.environ.items() if not k.startswith("COSIM_ZENOH_")}

    def env_for(identity):
        return dict(base, **{ENV_CONFIG: str(certs / f"{identity}.json5")})

    rc, seen, out = _attacked_run(sc, secure, env_for, env_for("integ"),
                                  router_cmd(certs / "router.json5"), run_id)  # fmt: skip
    assert seen["ctl_puts"] > 0 and seen["forged_puts"] > 0 and seen["steps_seen"] > 0
    assert rc == 0
    assert (out / "results.csv").read_bytes() == _csv(local, tmp_path / "l2")
    meta = load_run(out).meta
    assert meta["bus"]["config"] == str(certs / "master.json5")
    # its history process (the master's identity) met the master's raw batches through the
    # router's access control before the first step, and served to the end
    history = meta["stats"]["history"]
    assert history["served_by"] == "history process" and history["stopped"] is None, history


def _csv(record, folder: Path) -> bytes:
    from cosim.results import write_results

    write_results(record, folder, plots=False)
    return (folder / "results.csv").read_bytes()


def test_refused_clients_say_why_in_one_line(tmp_path):
    """A TLS router on loopback: a plain-TCP client, one without a certificate and one of
    another CA each end at once with the reason (the same checks between namespaces:
    tests/test_multihost.py)."""
    sc = load_scenario("quad_cube")
    port = free_port()
    certs, other = tmp_path / "certs", tmp_path / "other"
    write_certs(certs, sc, router=f"127.0.0.1:{port}")
    write_certs(other, sc, router=f"127.0.0.1:{port}")
    nocert = tmp_path / "nocert.json5"
    nocert.write_text(json.dumps({
        "mode": "client", "connect": {"endpoints": [f"tls/127.0.0.1:{port}"]},
        "transport": {"link": {"tls": {"root_ca_certificate": str(certs / "ca.pem")}}},
    }))  # fmt: skip
    log = tmp_path / "router.log"
    with open(log, "wb") as out:
        router = subprocess.Popen(router_cmd(certs / "router.json5"), stdout=out,
                                  stderr=subprocess.STDOUT)  # fmt: skip
    try:
        wait_line(log, "listening on tls/", router)
        cases = {
            "speaks TLS": ["--mode", "client", "--connect", f"tcp/127.0.0.1:{port}"],
            "requires a client certificate": ["--zenoh-config", str(nocert)],
            "certificate is not accepted": ["--zenoh-config", str(other / "watch.json5")],
        }
        for expected, args in cases.items():
            proc = subprocess.run(cosim("watch", "--duration", "30", *args), capture_output=True,
                                  text=True, timeout=25)  # fmt: skip
            lines = proc.stderr.strip().splitlines()
            assert proc.returncode == 5 and len(lines) == 1, proc.stderr
            assert expected in lines[0], lines[0]
        ok = subprocess.run(cosim("watch", "--duration", "0.5", "--zenoh-config",
                                  str(certs / "watch.json5")),
                            capture_output=True, text=True, timeout=25)  # fmt: skip
        assert ok.returncode == 0, ok.stderr
    finally:
        router.terminate()
        router.wait(timeout=10)


# --------------------------------------------------------------------------- issue and files
def test_ca_key_adds_a_run_and_join_serves_both_on_one_router(tmp_path):
    """Run B issued with run A's CA (--ca-key): its certificates chain to A's CA, its CNs
    name run B, and its router config (--join) holds both runs' policies, each identity's
    rules on its own run's keys only."""
    sc = load_scenario("crane_smooth")
    a, b = tmp_path / "a", tmp_path / "b"
    proc = subprocess.run(cosim("bus", "certs", str(a), "--scenario", "crane_smooth",
                                "--run-id", "run-a"), capture_output=True, text=True,
                          timeout=60)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "confined to run run-a" in proc.stderr
    write_certs(b, sc, run_id="run-b", ca_key=a / "ca.key", join=a / "router.json5")
    assert (b / "ca.pem").read_bytes() == (a / "ca.pem").read_bytes()
    assert not (b / "ca.key").exists()  # the CA's key stays where it was
    ca = _cert(a / "ca.pem")
    crane_b = _cert(b / "crane.pem")
    ca.public_key().verify(crane_b.signature, crane_b.tbs_certificate_bytes,
                           ec.ECDSA(crane_b.signature_hash_algorithm))  # fmt: skip
    assert crane_b.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value == "crane@run-b"
    acl = json.loads(load_config_file(b / "router.json5").get_json("access_control"))
    subjects = {s["id"] for s in acl["subjects"]}
    assert {"crane@run-a", "crane@run-b", "watch@run-a", "watch@run-b"} <= subjects
    rules = {r["id"]: r for r in acl["rules"]}
    for policy in acl["policies"]:
        run = policy["subjects"][0].split("@")[1]
        keys = {k for rid in policy["rules"] for k in rules[rid]["key_exprs"]}
        assert all(k.startswith(f"cosim/{run}/") for k in keys), policy["id"]
    limits = json.loads(load_config_file(b / "router.json5").get_json("downsampling"))
    assert {r["key_expr"] for r in limits[0]["rules"]} == {
        "cosim/run-a/**/@adv/**", "cosim/run-b/**/@adv/**"}  # fmt: skip
    with pytest.raises(ValueError, match="--ca-key .*not the key of"):
        write_certs(tmp_path / "c", sc, ca_key=b / "crane.key")


def test_key_files_never_follow_a_planted_symlink_nor_trust_a_foreign_folder(tmp_path):
    sc = load_scenario("crane_smooth")
    out = tmp_path / "certs"
    write_certs(out, sc)
    assert stat.S_IMODE(out.stat().st_mode) == 0o700
    # a symlink planted where a key goes: replaced by the key, its target untouched
    target = tmp_path / "elsewhere"
    target.write_text("")
    (out / "router.key").unlink()
    (out / "router.key").symlink_to(target)
    (out / "crane.key.tmp").symlink_to(target)  # the name an older version wrote through
    write_certs(out, sc)
    assert target.read_text() == "" and not (out / "router.key").is_symlink()
    assert stat.S_IMODE((out / "router.key").stat().st_mode) == 0o600
    # a folder others may write to, or another user's: refused in one line
    shared = tmp_path / "shared"
    shared.mkdir()
    shared.chmod(0o777)
    with pytest.raises(ValueError, match=r"may be written by others \(mode 777\)"):
        write_certs(shared, sc)
    assert list(shared.iterdir()) == []
    if os.geteuid() == 0:
        foreign = tmp_path / "foreign"
        foreign.mkdir(mode=0o700)
        os.chown(foreign, 65534, 65534)
        with pytest.raises(ValueError, match="belongs to uid 65534"):
            write_certs(foreign, sc)


def test_certificate_expiry_is_warned_at_start_up(tmp_path, capsys):
    import cosim.bus as bus

    write_certs(tmp_path / "c", load_scenario("crane_smooth"), days=5)
    bus._WARNED.clear()
    load_config_file(tmp_path / "c" / "watch.json5")
    load_config_file(tmp_path / "c" / "watch.json5")  # once per file and process
    lines = [ln for ln in capsys.readouterr().err.splitlines() if "watch.pem" in ln]
    assert len(lines) == 1 and "(watch) of zenoh config" in lines[0], lines
    assert "expires in 5 days" in lines[0] and "--ca-key" in lines[0]


def test_no_client_identity_can_act_as_the_router(tmp_path):
    """A router started with a client's certificate and key (master's, made for the very
    address dialled), the watcher pointed at it: refused in one line (a client certificate
    cannot serve); the real router dialled under a name its certificate does not carry:
    refused too; under its own name: accepted."""
    sc = load_scenario("crane_smooth")
    port, fake_port = free_port(), free_port()
    certs = tmp_path / "certs"
    write_certs(certs, sc, router=f"127.0.0.1:{port}", hosts={"master": ["127.0.0.1"]})
    fake = json.loads("\n".join(ln for ln in (certs / "router.json5").read_text().splitlines()
                                if not ln.startswith("//")))  # fmt: skip
    fake["listen"]["endpoints"] = [f"tls/127.0.0.1:{fake_port}"]
    fake["transport"]["link"]["tls"].update(listen_certificate="master.pem",
                                            listen_private_key="master.key")  # fmt: skip
    (certs / "fake-router.json5").write_text(json.dumps(fake))
    routers = []
    try:
        for name in ("fake-router", "router"):
            log = tmp_path / f"{name}.log"
            with open(log, "wb") as out:
                routers.append(subprocess.Popen(router_cmd(certs / f"{name}.json5"), stdout=out,
                                                stderr=subprocess.STDOUT))  # fmt: skip
            wait_line(log, "listening on tls/", routers[-1])
        cases = ((f"tls/127.0.0.1:{fake_port}", "unsuitable certificate purpose"),
                 (f"tls/localhost:{port}", "certificate is not accepted"),
                 (f"tls/127.0.0.1:{port}", None))  # fmt: skip
        for endpoint, expected in cases:
            env = dict(os.environ, COSIM_ZENOH_CONNECT=endpoint)
            proc = subprocess.run(cosim("watch", "--run", "x", "--duration", "0.5",
                                        "--zenoh-config", str(certs / "watch.json5")),
                                  capture_output=True, text=True, timeout=25, env=env)  # fmt: skip
            lines = proc.stderr.strip().splitlines()
            if expected is None:
                assert proc.returncode == 0, proc.stderr
                continue
            assert proc.returncode == 5 and len(lines) == 1, proc.stderr
            assert expected in lines[0] and "zenoh: Unable to connect" in lines[0], lines[0]
    finally:
        for router in routers:
            router.terminate()
            router.wait(timeout=10)
