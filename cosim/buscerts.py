"""What a secure deployment of a scenario needs on the zenoh bus: a CA, a key and certificate
per identity, one zenoh config per identity, and the access-control policy the router
enforces (``cosim bus certs``; docs/multihost.md).

Identities: ``router``, ``master``, one per component (or per node group, named by its
components joined with ``+``) and ``watch``; each certificate carries its identity as the
common name (CN) -- the router's access control matches it (``cert_common_names``) -- and
its hosts as subject alternative names (the router's are checked by every client that
connects to it). Every identity but the router is a zenoh *client* of the router, so all
traffic crosses the router, whose ``access_control`` block (default deny) allows exactly:

- ``master``: put ``@ctl/init``, ``@ctl/step`` and ``@ctl/stop`` of a run, query the nodes'
  ``@ctl/ready``, its liveliness token ``@ctl/alive/@master`` (and the query of it that claims
  a run), receive
  the nodes' answers, errors and liveliness; publish the run's signals (``cosim/<run>/**``)
  with their history (zenoh's advanced publishers, ``<key>/@adv/**``);
- a component (or group) identity: put only its own ``@ctl/done/...`` answers (those of its
  stepping levels, and ``@ctl/done/<itself>``: its answers in Initialization Mode),
  ``@ctl/error/<itself>``, its liveliness token ``@ctl/alive/<itself>``, its ``@ctl/ready``
  answers and its own signals ``cosim/<run>/<itself>/**``; receive ``@ctl/init``,
  ``@ctl/step``, ``@ctl/stop`` and the master's liveliness;
- ``watch``: subscribe to ``cosim/**`` and ask the publishers for their history; no put.

zenoh applies a rule per message kind and direction (``ingress``: from that client into the
router; ``egress``: from the router to it), so each flow above is the pair of rules both ends
need; everything else is dropped. The run id is a wildcard (``cosim/*/...``) unless
``run_id`` is given.

Keys are EC P-256 (PKCS#8 PEM), written 0600 and never printed. Rotation: run the command
again into the same folder (a new CA and new keys), hand each host its new files and restart
the router and every process (a session keeps the certificates it opened with).
"""

from __future__ import annotations

import datetime
import ipaddress
import json
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from cosim.bus import CONTROL, MASTER_TOKEN, check_key_chunk, done_name
from cosim.spec import Scenario, order_levels
from cosim.spec.locator import ScenarioError

#: the port of the router's TLS endpoint when ``--router`` gives none (zenoh's own default)
DEFAULT_PORT = 7447
#: validity of the CA and the certificates, days
DEFAULT_DAYS = 365
#: identities that are not components
ROUTER, MASTER, WATCH = "router", "master", "watch"
#: zenoh's ACL message kinds (zenoh 1.x ``access_control``)
MESSAGES = (
    "put",
    "delete",
    "declare_subscriber",
    "query",
    "declare_queryable",
    "reply",
    "liveliness_token",
    "declare_liveliness_subscriber",
    "liveliness_query",
)


@dataclass(frozen=True)
class Identity:
    """One certificate holder: ``name`` (its CN and file names), the components it hosts
    (none for router, master, watch), its hosts (SANs)."""

    name: str
    components: tuple[str, ...] = ()
    hosts: tuple[str, ...] = ()


def parse_router(text: str) -> tuple[str, int]:
    """``HOST[:PORT]`` -> (host, port); ``ValueError`` naming ``--router``."""
    host, sep, port = text.strip().rpartition(":")
    if not sep or "]" in port:  # no port (or a bare IPv6 address in brackets)
        host, port = text.strip(), str(DEFAULT_PORT)
    host = host.strip("[]")
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"--router must be HOST[:PORT] with a port in 1..65535, got {text!r}")
    return host, int(port)


def parse_hosts(text: str | None) -> dict[str, tuple[str, ...]]:
    """``"body=10.0.0.3,motor_1=box2"`` -> identity -> hosts (an identity may repeat)."""
    out: dict[str, tuple[str, ...]] = {}
    for item in (text or "").split(","):
        if not item.strip():
            continue
        name, sep, host = item.partition("=")
        if not sep or not name.strip() or not host.strip():
            raise ValueError(f"--hosts takes IDENTITY=HOST,... , got {item.strip()!r}")
        out[name.strip()] = (*out.get(name.strip(), ()), host.strip())
    return out


def identities(
    sc: Scenario,
    groups: Sequence[Sequence[str]] | None = None,
    hosts: Mapping[str, Sequence[str]] | None = None,
    router_host: str = "localhost",
) -> list[Identity]:
    """The identities of a deployment of ``sc``: router, master, one per component or per
    group of ``groups`` (each component exactly once), watch."""
    names = [c.name for c in sc.components]
    groups = [list(g) for g in groups] if groups else [[n] for n in names]
    if sorted(n for g in groups for n in g) != sorted(names) or any(not g for g in groups):
        raise ValueError(
            f"--node-groups must place every component exactly once ({', '.join(names)}), "
            f"got {groups}"
        )
    hosts = dict(hosts or {})
    nodes = [Identity("+".join(g), tuple(g)) for g in groups]
    for ident in nodes:
        if ident.name in (ROUTER, MASTER, WATCH):
            raise ValueError(
                f"component {ident.name!r} has the name of an identity of the bus "
                f"({ROUTER}, {MASTER}, {WATCH}): rename it in {sc.path}"
            )
    known = {ROUTER, MASTER, WATCH, *(i.name for i in nodes)}
    for name in hosts:
        if name not in known:
            raise ValueError(f"--hosts names {name!r}, which is none of {sorted(known)}")
    out = [
        Identity(ROUTER, (), (router_host, *hosts.get(ROUTER, ()))),
        Identity(MASTER, (), tuple(hosts.get(MASTER, ()))),
        *(Identity(i.name, i.components, tuple(hosts.get(i.name, ()))) for i in nodes),
        Identity(WATCH, (), tuple(hosts.get(WATCH, ()))),
    ]
    return out


# --------------------------------------------------------------------------- access control
def _rule(rule_id: str, flows: Iterable[str], messages: Iterable[str], keys: Iterable[str]):
    return {
        "id": rule_id,
        "permission": "allow",
        "flows": list(flows),
        "messages": list(messages),
        "key_exprs": sorted(set(keys)),
    }


def answer_names(sc: Scenario, components: Sequence[str]) -> list[str]:
    """The ``@ctl/done/<names>`` chunks a node hosting ``components`` answers on: one per
    stepping level it has components in, under either coupling (``--coupling`` may change
    it at run time)."""
    out: list[str] = []
    for coupling in ("jacobi", "gauss-seidel"):
        try:
            levels = order_levels(sc.with_overrides(coupling=coupling))
        except (ScenarioError, ValueError):  # an algebraic loop: no Gauss-Seidel for it
            continue
        for level in levels:
            hosted = [c for c in components if c in level]
            if hosted and done_name(hosted) not in out:
                out.append(done_name(hosted))
    return out


def access_control(sc: Scenario, idents: Sequence[Identity], run_id: str | None = None) -> dict:
    """The router's ``access_control`` block (zenoh 1.x): default deny, one policy per
    identity (matched by its certificate's CN), the rules of the module docstring."""
    run = f"cosim/{check_key_chunk(run_id, 'run id') if run_id else '*'}"
    ctl = f"{run}/{CONTROL}"
    signals = [f"{run}/**"]
    history = [f"{run}/**/@adv/**"]  # zenoh.ext advanced publishers/subscribers
    master_token = f"{ctl}/alive/{MASTER_TOKEN}"
    rules: list[dict] = []
    subjects: list[dict] = []
    policies: list[dict] = []
    inn, out = ("ingress",), ("egress",)

    def policy(ident: Identity, its_rules: list[dict]) -> None:
        for i, r in enumerate(its_rules):
            r["id"] = f"{ident.name}:{i}:{r['id']}"
        rules.extend(its_rules)
        subjects.append({"id": ident.name, "cert_common_names": [ident.name]})
        policies.append(
            {"id": ident.name, "rules": [r["id"] for r in its_rules], "subjects": [ident.name]}
        )

    every_done = [f"{ctl}/done/*", f"{ctl}/error/*"]  # the master's subscribers
    # a publisher learns of the subscribers that match it (zenoh sends nothing to nobody):
    # the declarations of the watchers' subscribers reach every publisher of signals
    watched = ["cosim/**", *signals]
    for ident in idents:
        if ident.name == MASTER:
            policy(ident, [
                _rule("steps out", inn, ["put"], [f"{ctl}/init", f"{ctl}/step", f"{ctl}/stop"]),
                _rule("their subscribers", out, ["declare_subscriber"],
                      [f"{ctl}/init", f"{ctl}/step", f"{ctl}/stop", *watched]),
                _rule("answers in", inn, ["declare_subscriber"], every_done),
                _rule("answers", out, ["put"], every_done),
                _rule("hello", inn, ["query"], [f"{ctl}/ready/*"]),
                _rule("hello answers", out, ["reply", "declare_queryable"], [f"{ctl}/ready/*"]),
                _rule("own token", inn, ["liveliness_token", "liveliness_query"], [master_token]),
                _rule("node tokens", inn, ["declare_liveliness_subscriber", "liveliness_query"],
                      [f"{ctl}/alive/*"]),
                _rule("node tokens out", out, ["liveliness_token", "reply"],
                      [f"{ctl}/alive/*", master_token]),
                _rule("signals", inn, ["put", "declare_queryable", "reply"],
                      [*signals, *history]),
                _rule("signal history", inn, ["liveliness_token"], history),
                _rule("history queries", out, ["query", "declare_liveliness_subscriber",
                                               "liveliness_query"], history),
            ])  # fmt: skip
        elif ident.name == WATCH:
            policy(ident, [
                _rule("subscribe", inn, ["declare_subscriber"], ["cosim/**"]),
                _rule("samples", out, ["put", "reply"], ["cosim/**", "cosim/**/@adv/**"]),
                _rule("history", inn, ["query", "declare_liveliness_subscriber",
                                       "liveliness_query"], ["cosim/**/@adv/**"]),
                _rule("publishers", out, ["liveliness_token", "declare_queryable"],
                      ["cosim/**/@adv/**"]),
            ])  # fmt: skip
        elif ident.components:
            own = ident.components
            # a level's answers, and each component's own (its answers in Initialization Mode)
            levels = answer_names(sc, own)
            names = levels + [c for c in own if c not in levels]
            done = [f"{ctl}/done/{n}" for n in names]
            errors = [f"{ctl}/error/{c}" for c in own]
            ready = [f"{ctl}/ready/{c}" for c in own]
            tokens = [f"{ctl}/alive/{c}" for c in own]
            mine = [f"{run}/{c}/**" for c in own]
            policy(ident, [
                _rule("steps in", inn, ["declare_subscriber"],
                      [f"{ctl}/init", f"{ctl}/step", f"{ctl}/stop"]),
                _rule("steps", out, ["put"], [f"{ctl}/init", f"{ctl}/step", f"{ctl}/stop"]),
                _rule("own answers", inn, ["put"], [*done, *errors]),
                _rule("master listens", out, ["declare_subscriber"], [*every_done, *watched]),
                _rule("own hello", inn, ["declare_queryable", "reply"], ready),
                _rule("hello query", out, ["query"], ready),
                # (and the query of them: the container health check, docker/healthcheck.py)
                _rule("own token", inn, ["liveliness_token", "liveliness_query"], tokens),
                _rule("own token back", out, ["liveliness_token", "reply"], tokens),
                _rule("master token", inn, ["declare_liveliness_subscriber", "liveliness_query"],
                      [master_token]),
                _rule("master token out", out, ["liveliness_token", "reply"], [master_token]),
                _rule("own signals", inn, ["put"], mine),
            ])  # fmt: skip
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


# --------------------------------------------------------------------------- zenoh configs
def identity_config(ident: Identity, router: tuple[str, int], acl: dict | None = None) -> dict:
    """The zenoh config of ``ident``: the router listens on ``tls/<router>``, everybody else is
    its client; mutual TLS with the CA; the router enforces ``acl``. Paths are relative to the
    config file (``cosim.bus`` resolves them against its folder)."""
    host, port = router
    endpoint = f"tls/{_bracket(host)}:{port}"
    tls = {"root_ca_certificate": "ca.pem", "enable_mtls": True}
    conf: dict = {"scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}}}
    if ident.name == ROUTER:
        conf["mode"] = "router"
        conf["listen"] = {"endpoints": [endpoint]}
        tls.update(listen_private_key=f"{ROUTER}.key", listen_certificate=f"{ROUTER}.pem")
        conf["access_control"] = acl
    else:
        conf["mode"] = "client"
        conf["connect"] = {"endpoints": [endpoint]}
        tls.update(connect_private_key=f"{ident.name}.key",
                   connect_certificate=f"{ident.name}.pem")  # fmt: skip
    conf["transport"] = {"link": {"tls": tls}}
    return conf


def _bracket(host: str) -> str:
    try:
        return f"[{host}]" if ipaddress.ip_address(host).version == 6 else host
    except ValueError:
        return host


# --------------------------------------------------------------------------- certificates
def _name(cn: str):
    from cryptography import x509
    from cryptography.x509.oid import NameOID

    return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, cn)])


def _sans(hosts: Iterable[str]):
    from cryptography import x509

    out, seen = [], set()
    for h in ("localhost", "127.0.0.1", *hosts):
        if h in seen:
            continue
        seen.add(h)
        try:
            out.append(x509.IPAddress(ipaddress.ip_address(h)))
        except ValueError:
            out.append(x509.DNSName(h))
    return x509.SubjectAlternativeName(out)


def _write_key(path: Path, key) -> None:
    """The private key, PKCS#8 PEM, mode 0600 from its creation (never readable by others)."""
    from cryptography.hazmat.primitives import serialization

    data = key.private_bytes(
        serialization.Encoding.PEM,
        serialization.PrivateFormat.PKCS8,
        serialization.NoEncryption(),
    )
    tmp = path.with_name(path.name + ".tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    try:
        os.fchmod(fd, 0o600)
        os.write(fd, data)
    finally:
        os.close(fd)
    os.replace(tmp, path)


def _write_public(path: Path, text: str | bytes) -> None:
    data = text.encode() if isinstance(text, str) else text
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(data)
    os.chmod(tmp, 0o644)
    os.replace(tmp, path)


def write_certs(
    out_dir: str | Path,
    sc: Scenario,
    *,
    router: str = f"localhost:{DEFAULT_PORT}",
    hosts: Mapping[str, Sequence[str]] | None = None,
    groups: Sequence[Sequence[str]] | None = None,
    run_id: str | None = None,
    days: int = DEFAULT_DAYS,
) -> list[Path]:
    """Write ``ca.pem``, ``<identity>.key`` (0600) / ``<identity>.pem`` and ``<identity>.json5``
    for every identity of ``sc`` into ``out_dir``; returns the files written (the CA's key is
    not kept: re-run to rotate)."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import ExtendedKeyUsageOID

    if not (isinstance(days, int) and days > 0):
        raise ValueError(f"--days must be an integer > 0, got {days!r}")
    router_addr = parse_router(router)
    idents = identities(sc, groups, hosts, router_host=router_addr[0])
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ValueError(f"cannot create the certificate folder {out}: {exc.strerror}") from None
    now = datetime.datetime.now(datetime.UTC) - datetime.timedelta(minutes=5)
    until = now + datetime.timedelta(days=days)
    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca_name = _name(f"cosim-smooth CA {sc.name}")
    ca_ski = x509.SubjectKeyIdentifier.from_public_key(ca_key.public_key())
    ca = (
        x509.CertificateBuilder()
        .subject_name(ca_name)
        .issuer_name(ca_name)
        .public_key(ca_key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now)
        .not_valid_after(until)
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(
            x509.KeyUsage(False, False, False, False, False, True, True, False, False),
            critical=True,
        )
        .add_extension(ca_ski, critical=False)
        .sign(ca_key, hashes.SHA256())
    )
    from cryptography.hazmat.primitives import serialization

    pem = serialization.Encoding.PEM
    written = [out / "ca.pem"]
    _write_public(out / "ca.pem", ca.public_bytes(pem))
    acl = access_control(sc, idents, run_id)
    for ident in idents:
        key = ec.generate_private_key(ec.SECP256R1())
        cert = (
            x509.CertificateBuilder()
            .subject_name(_name(ident.name))
            .issuer_name(ca_name)
            .public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(now)
            .not_valid_after(until)
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(
                x509.KeyUsage(True, False, False, False, False, False, False, False, False),
                critical=True,
            )
            .add_extension(
                x509.ExtendedKeyUsage(
                    [ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]
                ),
                critical=False,
            )
            .add_extension(_sans(ident.hosts), critical=False)
            .add_extension(
                x509.AuthorityKeyIdentifier.from_issuer_subject_key_identifier(ca_ski),
                critical=False,
            )
            .sign(ca_key, hashes.SHA256())
        )
        _write_key(out / f"{ident.name}.key", key)
        _write_public(out / f"{ident.name}.pem", cert.public_bytes(pem))
        conf = identity_config(ident, router_addr, acl if ident.name == ROUTER else None)
        header = (f"// zenoh config of the identity {ident.name!r} of scenario {sc.name!r}, "
                  "written by `cosim bus certs` (docs/multihost.md)\n")  # fmt: skip
        _write_public(out / f"{ident.name}.json5", header + json.dumps(conf, indent=2) + "\n")
        written += [out / f"{ident.name}.key", out / f"{ident.name}.pem",
                    out / f"{ident.name}.json5"]  # fmt: skip
    return written
