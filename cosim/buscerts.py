"""What a secure deployment of a scenario needs on the zenoh bus: a CA, a key and certificate
per identity, one zenoh config per identity, and the access-control policy the router
enforces (``cosim bus certs``; docs/multihost.md, its threat model included).

Identities: ``router``, ``master``, one per component (or per node group, named by its
components joined with ``+``) and ``watch``. Each certificate carries its identity as the
common name (CN; ``<identity>@<run id>`` for the identities of one run, ``--run-id``) -- the
router's access control matches it (``cert_common_names``). Roles are in the certificates:
the router's alone is a TLS *server* certificate (extended key usage serverAuth only, its
subject alternative names only its own hosts: ``--router`` and ``--hosts router=...``),
every other one is a *client* certificate (clientAuth only, SANs only its ``--hosts``), so
no client identity can act as the router and the router's cannot join as a client. Every
client checks the router's name against its certificate (``verify_name_on_connect``).

Every identity but the router is a zenoh *client* of the router, so all traffic crosses the
router, whose ``access_control`` block (default deny) allows exactly (``ROLES``):

- ``master``: put ``@ctl/init``, ``@ctl/step`` and ``@ctl/stop`` of a run, query the nodes'
  ``@ctl/ready``, its liveliness token ``@ctl/alive/@master`` (and the query of it that claims
  a run), receive the nodes' answers, errors and liveliness; publish the run's signals
  (``cosim/<run>/**``) with their history (zenoh's advanced publishers, ``<key>/@adv/**``),
  its String signals and events; answer ``cosim ctl``'s queries; put its batches on its
  private ``cosim/<run>/@raw/**`` and read them there (its history process,
  ``cosim.run.history``, holds the same identity and publishes the signals with their
  history; no other identity may put or read there, and ``cosim/<run>/**`` never matches
  the verbatim ``@raw``);
- a component (or group) identity: put only its own ``@ctl/done/...`` answers (those of its
  stepping levels, and ``@ctl/done/<itself>``: its answers in Initialization Mode),
  ``@ctl/error/<itself>``, its liveliness token ``@ctl/alive/<itself>/<host>/<pid>``, its
  ``@ctl/ready`` answers (and the query of its own token and hello: the check for a duplicate
  node);
  receive ``@ctl/init``, ``@ctl/step``, ``@ctl/stop`` and the master's liveliness. Nodes
  publish no signals, so they may not;
- ``watch``: subscribe to the run's signals ``cosim/<run>/**`` (and its String signals and
  events, ``<component>/@text/<signal>``, ``@event``) and ask the publishers for their
  history; no put;
- ``control``: query ``@ctl/command`` (``cosim ctl``: set, override, pause, resume, stop a
  running master) and get the answer; nothing else. The master answers there.

zenoh applies a rule per message kind and direction (``ingress``: from that client into the
router; ``egress``: from the router to it), so each flow above is the pair of rules both ends
need; everything else is dropped. zenoh allows a message when a rule's key expression
*includes* its key: rules name the run's keys, so a put on ``cosim/*/...`` (a wildcard
spanning runs) is included in none and dropped.

Runs: ``run_id`` scopes every rule to ``cosim/<run_id>/...`` exactly (and the CNs to
``<identity>@<run_id>``); without it the rules name the run ids that start with a prefix
(default ``<scenario>-``, the master's own run ids: ``cosim/<prefix>$*/...``), in which a
wildcard put can still reach every run of that prefix. ``join`` adds the policies of another
router config of the same CA (``--ca-key``), so one router serves several runs, each
identity confined to its own.

Bounds the router puts on its clients (zenoh's ``low_pass_filter``, ``downsampling`` and
``transport/link/rx/max_message_size``): messages of at most ``SIZE_LIMIT`` bytes (larger
ones are dropped as their fragments arrive, and on the runs' keys by the filter too);
history queries at most ``HISTORY_QUERY_HZ`` per second per connection (zenoh's
downsampling is per transport). zenoh drops an over-size message but keeps its sender's
link, and has no limit on the bytes a link may bring: the router still reads every byte a
flooder sends (docs/multihost.md, "Bounded clients"; tests/test_flood.py).

Keys are EC P-256 (PKCS#8 PEM), written 0600 through a fresh file (``mkstemp``: O_EXCL, no
symlink followed) renamed into place, in a folder that is created 0700 and refused when
another user owns it or others may write to it; never printed. The CA's key is kept
(``ca.key``, 0600) so identities can be added or re-issued (``ca_key``) without a new CA.
zenoh 1.10 has no certificate revocation list: revoking a key means a new CA (run without
``ca_key``), new files everywhere and a router restart (docs/multihost.md, "Expiry,
renewal, revocation").
"""

from __future__ import annotations

import datetime
import ipaddress
import json
import os
import re
import stat
import tempfile
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from cosim.bus import CONTROL, MASTER_TOKEN, RAW, check_key_chunk, done_name
from cosim.spec import Scenario, order_levels
from cosim.spec.locator import ScenarioError

#: the port of the router's TLS endpoint when ``--router`` gives none (zenoh's own default)
DEFAULT_PORT = 7447
#: validity of the CA and the certificates, days
DEFAULT_DAYS = 365
#: identities that are not components
ROUTER, MASTER, WATCH = "router", "master", "watch"
#: the identity that may control a running co-simulation (``cosim ctl``, cosim.run.control)
CONTROL_ID = "control"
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
#: the largest message (payload + attachment, bytes) the router passes on a run's keys: the
#: project's largest are a hello of a component with a few hundred variables (JSON, < 20 kB)
SIZE_LIMIT = 65536
#: history queries (``<key>/@adv/**``) the router passes per client connection and second;
#: a watcher asks once when it starts (and once per publisher it meets later: those within
#: 1 / HISTORY_QUERY_HZ of another are dropped, its live samples are not)
HISTORY_QUERY_HZ = 2.0


@dataclass(frozen=True)
class Identity:
    """One certificate holder: ``name`` (its file names), the components it hosts (none for
    router, master, watch), its hosts (SANs), its certificate's common name ``cn``."""

    name: str
    components: tuple[str, ...] = ()
    hosts: tuple[str, ...] = ()
    cn: str = ""

    @property
    def common_name(self) -> str:
        return self.cn or self.name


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
    run_id: str | None = None,
) -> list[Identity]:
    """The identities of a deployment of ``sc``: router, master, one per component or per
    group of ``groups`` (each component exactly once), watch; with ``run_id`` their CNs are
    ``<identity>@<run_id>``."""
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
        if ident.name in (ROUTER, MASTER, WATCH, CONTROL_ID):
            raise ValueError(
                f"component {ident.name!r} has the name of an identity of the bus "
                f"({ROUTER}, {MASTER}, {WATCH}, {CONTROL_ID}): rename it in {sc.path}"
            )
    known = {ROUTER, MASTER, WATCH, CONTROL_ID, *(i.name for i in nodes)}
    for name in hosts:
        if name not in known:
            raise ValueError(f"--hosts names {name!r}, which is none of {sorted(known)}")
    suffix = f"@{check_key_chunk(run_id, '--run-id')}" if run_id else ""
    out = [
        Identity(ROUTER, (), (router_host, *hosts.get(ROUTER, ()))),
        Identity(MASTER, (), tuple(hosts.get(MASTER, ()))),
        *(Identity(i.name, i.components, tuple(hosts.get(i.name, ()))) for i in nodes),
        Identity(WATCH, (), tuple(hosts.get(WATCH, ()))),
        Identity(CONTROL_ID, (), tuple(hosts.get(CONTROL_ID, ()))),
    ]
    return [Identity(i.name, i.components, i.hosts, i.name + suffix) for i in out]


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


@dataclass(frozen=True)
class RunKeys:
    """The key expressions of the runs a policy covers: ``run`` is ``cosim/<run id>`` or
    ``cosim/<prefix>$*`` (every run id that starts with the prefix)."""

    run: str

    @classmethod
    def scoped(cls, run_id: str | None = None, prefix: str | None = None) -> RunKeys:
        if run_id:
            return cls(f"cosim/{check_key_chunk(run_id, '--run-id')}")
        if not prefix or not re.match(r"^[A-Za-z0-9_.\-]+$", prefix):
            raise ValueError(
                "--run-prefix must be a non-empty string of letters, digits, '_', '-', '.', "
                f"got {prefix!r}"
            )
        return cls(f"cosim/{prefix}$*")

    @property
    def ctl(self) -> str:
        return f"{self.run}/{CONTROL}"

    @property
    def signals(self) -> str:
        return f"{self.run}/**"

    @property
    def history(self) -> str:  # zenoh.ext advanced publishers/subscribers
        return f"{self.run}/**/@adv/**"

    @property
    def raw(self) -> str:  # the master's batches for its history process (cosim.run.history)
        return f"{self.run}/{RAW}/**"

    @property
    def text(self) -> str:  # String signals: cosim/<run>/<component>/@text/<signal>
        return f"{self.run}/*/@text/*"

    @property
    def event(self) -> str:  # the scenario events that fired (cosim.run.events)
        return f"{self.run}/@event"

    @property
    def command(self) -> str:  # live control (cosim.run.control)
        return f"{self.ctl}/command"

    @property
    def master_token(self) -> str:
        return f"{self.ctl}/alive/{MASTER_TOKEN}"

    @property
    def commands(self) -> list[str]:
        return [f"{self.ctl}/init", f"{self.ctl}/step", f"{self.ctl}/stop"]

    @property
    def answers(self) -> list[str]:  # the master's subscribers
        return [f"{self.ctl}/done/*", f"{self.ctl}/error/*"]


INN, OUT = ("ingress",), ("egress",)


def _master_rules(k: RunKeys, sc: Scenario, ident: Identity) -> list[dict]:
    # a publisher learns of the subscribers that match it (zenoh sends nothing to nobody):
    # the declarations of the watchers' subscribers reach every publisher of signals
    return [
        _rule("steps out", INN, ["put"], k.commands),
        _rule("their subscribers", OUT, ["declare_subscriber"],
              [*k.commands, k.signals, k.text, k.event]),
        _rule("strings and events", INN, ["put"], [k.text, k.event]),
        _rule("live control", INN, ["declare_queryable", "reply"], [k.command]),
        _rule("live control queries", OUT, ["query"], [k.command]),
        _rule("answers in", INN, ["declare_subscriber"], k.answers),
        _rule("answers", OUT, ["put"], k.answers),
        _rule("hello", INN, ["query"], [f"{k.ctl}/ready/*"]),
        _rule("hello answers", OUT, ["reply", "declare_queryable"], [f"{k.ctl}/ready/*"]),
        # (and its history process's subscriber of it: the run's end)
        _rule("own token", INN, ["liveliness_token", "liveliness_query",
                                 "declare_liveliness_subscriber"], [k.master_token]),
        _rule("node tokens", INN, ["declare_liveliness_subscriber", "liveliness_query"],
              [f"{k.ctl}/alive/**"]),
        _rule("node tokens out", OUT, ["liveliness_token", "reply"],
              [f"{k.ctl}/alive/**", k.master_token]),
        _rule("signals", INN, ["put", "declare_queryable", "reply"], [k.signals, k.history]),
        # the master puts its batches on @raw, its history process (the same identity)
        # subscribes there and republishes them on the signals' keys
        _rule("raw batches", INN, ["put", "declare_subscriber"], [k.raw]),
        _rule("raw batches out", OUT, ["put", "declare_subscriber"], [k.raw]),
        _rule("signal history", INN, ["liveliness_token"], [k.history]),
        _rule("history queries", OUT, ["query", "declare_liveliness_subscriber",
                                       "liveliness_query"], [k.history]),
    ]  # fmt: skip


def _watch_rules(k: RunKeys, sc: Scenario, ident: Identity) -> list[dict]:
    return [
        _rule("subscribe", INN, ["declare_subscriber"], [k.signals, k.text, k.event]),
        _rule("samples", OUT, ["put", "reply"], [k.signals, k.history, k.text, k.event]),
        _rule("history", INN, ["query", "declare_liveliness_subscriber", "liveliness_query"],
              [k.history]),
        _rule("publishers", OUT, ["liveliness_token", "declare_queryable"], [k.history]),
    ]  # fmt: skip


def _node_rules(k: RunKeys, sc: Scenario, ident: Identity) -> list[dict]:
    own = ident.components
    # a level's answers, and each component's own (its answers in Initialization Mode)
    levels = answer_names(sc, own)
    names = levels + [c for c in own if c not in levels]
    done = [f"{k.ctl}/done/{n}" for n in names]
    errors = [f"{k.ctl}/error/{c}" for c in own]
    ready = [f"{k.ctl}/ready/{c}" for c in own]
    tokens = [f"{k.ctl}/alive/{c}/**" for c in own]  # .../<component>/<host>/<pid>
    return [
        _rule("steps in", INN, ["declare_subscriber"], k.commands),
        _rule("steps", OUT, ["put"], k.commands),
        _rule("own answers", INN, ["put"], [*done, *errors]),
        _rule("master listens", OUT, ["declare_subscriber"], [*k.answers, k.signals]),
        _rule("own hello", INN, ["declare_queryable", "reply"], ready),
        _rule("hello query", OUT, ["query"], ready),
        # a node asks for its own hello before it starts: another node of it already there?
        _rule("duplicate check", INN, ["query"], ready),
        _rule("duplicate answer", OUT, ["reply", "declare_queryable"], ready),
        # (and the query of them: the container health check, docker/healthcheck.py)
        _rule("own token", INN, ["liveliness_token", "liveliness_query"], tokens),
        _rule("own token back", OUT, ["liveliness_token", "reply"], tokens),
        _rule("master token", INN, ["declare_liveliness_subscriber", "liveliness_query"],
              [k.master_token]),
        _rule("master token out", OUT, ["liveliness_token", "reply"], [k.master_token]),
    ]  # fmt: skip


def _control_rules(k: RunKeys, sc: Scenario, ident: Identity) -> list[dict]:
    """``cosim ctl``: ask the master (a query on ``@ctl/command``), get its answer; nothing
    else (it reads no signal, steps nothing)."""
    return [
        _rule("commands", INN, ["query"], [k.command]),
        _rule("answers", OUT, ["reply", "declare_queryable"], [k.command]),
    ]


#: the rules of each role: identity name (or ``"node"``: any identity hosting components)
#: -> ``f(keys, scenario, identity)``; a new role (a control identity, faults across hosts)
#: is one more entry here
ROLES: dict[str, Callable[[RunKeys, Scenario, Identity], list[dict]]] = {
    MASTER: _master_rules,
    WATCH: _watch_rules,
    CONTROL_ID: _control_rules,
    "node": _node_rules,
}


def access_control(
    sc: Scenario,
    idents: Sequence[Identity],
    run_id: str | None = None,
    prefix: str | None = None,
) -> dict:
    """The router's ``access_control`` block (zenoh 1.x): default deny, one policy per
    identity (matched by its certificate's CN), the rules of ``ROLES`` on the keys of the
    run ``run_id`` (or of the runs whose ids start with ``prefix``, default
    ``<scenario>-``)."""
    keys = RunKeys.scoped(run_id, prefix if prefix is not None else f"{sc.name}-")
    rules: list[dict] = []
    subjects: list[dict] = []
    policies: list[dict] = []
    for ident in idents:
        role = ROLES.get(ident.name) or (ROLES["node"] if ident.components else None)
        if role is None:
            continue  # the router: it enforces, it is not a subject
        cn = ident.common_name
        its_rules = role(keys, sc, ident)
        for i, r in enumerate(its_rules):
            r["id"] = f"{cn}:{i}:{r['id']}"
        rules.extend(its_rules)
        subjects.append({"id": cn, "cert_common_names": [cn]})
        policies.append({"id": cn, "rules": [r["id"] for r in its_rules], "subjects": [cn]})
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


def merge_access_control(base: dict, extra: dict) -> dict:
    """``base`` with the subjects, rules and policies of ``extra`` (those of one id replaced)."""
    out = {**base}
    for part in ("rules", "subjects", "policies"):
        new = {e["id"]: e for e in extra.get(part) or []}
        out[part] = [e for e in base.get(part) or [] if e["id"] not in new] + list(new.values())
    return out


def bounds(keys: Sequence[RunKeys]) -> dict:
    """The router's limits on its clients: message sizes on the runs' keys
    (``low_pass_filter``) and the rate of history queries per connection
    (``downsampling``)."""
    exprs = sorted({e for k in keys for e in (k.signals, f"{k.ctl}/**", k.history, k.raw)})
    return {
        "low_pass_filter": [{
            "id": "cosim-size", "flows": ["ingress"], "messages": ["put", "query", "reply"],
            "key_exprs": exprs, "size_limit": SIZE_LIMIT,
        }],
        "downsampling": [{
            "id": "cosim-history", "flows": ["ingress"], "messages": ["query"],
            "rules": [{"key_expr": k.history, "freq": HISTORY_QUERY_HZ}
                      for k in sorted(set(keys), key=lambda k: k.run)],
        }],
    }  # fmt: skip


def _run_keys_of(acl: dict) -> list[RunKeys]:
    """The runs an ``access_control`` block covers (from its rules' key expressions)."""
    runs = set()
    for rule in acl.get("rules") or []:
        for e in rule.get("key_exprs", []):
            parts = e.split("/")
            if len(parts) > 1 and parts[0] == "cosim":
                runs.add(RunKeys("/".join(parts[:2])))
    return sorted(runs, key=lambda k: k.run)


# --------------------------------------------------------------------------- zenoh configs
#: batches (of up to 64 KiB) in a client's transmit queue at the history replies' priority
#: (``cosim.bus.HISTORY_REPLIES``: data_low), zenoh's largest (default 2). A query's final
#: answer may not be dropped: behind two batches of droppable replies it waited for room, and
#: after zenoh's 5 s (``congestion_control/block/wait_before_close``) the master closed its own
#: session ("Unable to push non droppable network message ... Closing transport"): a watcher
#: asking for a long history 100 times a second while the router read 16 MiB puts killed the
#: quad across hosts (tests/test_multihost.py, 4 runs in 4). The same at the signals' priority
#: (data, default 2): the master puts each signal's batch at once (the quad: 54 puts of 1 KiB),
#: droppable; behind a router slowed by a flood, with two batches of room the last three of
#: the master's batches never reached its history process (the netns quad's watcher missed
#: them, 1 run in 3).
HISTORY_TX_QUEUE = 16


def identity_config(ident: Identity, router: tuple[str, int], acl: dict | None = None) -> dict:
    """The zenoh config of ``ident``: the router listens on ``tls/<router>``, everybody else is
    its client and checks the router's name; mutual TLS with the CA; the router enforces
    ``acl`` and the bounds on the runs it names. Paths are relative to the config file
    (``cosim.bus`` resolves them against its folder)."""
    host, port = router
    endpoint = f"tls/{_bracket(host)}:{port}"
    tls = {"root_ca_certificate": "ca.pem", "enable_mtls": True, "close_link_on_expiration": True}
    conf: dict = {"scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}}}
    if ident.name == ROUTER:
        conf["mode"] = "router"
        conf["listen"] = {"endpoints": [endpoint]}
        tls.update(listen_private_key=f"{ROUTER}.key", listen_certificate=f"{ROUTER}.pem")
        conf["access_control"] = acl
        conf.update(bounds(_run_keys_of(acl or {})))
    else:
        conf["mode"] = "client"
        conf["connect"] = {"endpoints": [endpoint]}
        tls.update(connect_private_key=f"{ident.name}.key",
                   connect_certificate=f"{ident.name}.pem",
                   verify_name_on_connect=True)  # fmt: skip
    conf["transport"] = {"link": {"tls": tls}}
    if ident.name == ROUTER:  # a larger message is dropped as it arrives, before reassembly
        conf["transport"]["link"]["rx"] = {"max_message_size": SIZE_LIMIT}
    else:  # room for a history answer's droppable replies ahead of its final, and for the
        # master's signal batches (HISTORY_TX_QUEUE)
        conf["transport"]["link"]["tx"] = {"queue": {"size": {"data_low": HISTORY_TX_QUEUE,
                                                              "data": HISTORY_TX_QUEUE}}}
    return conf


def _bracket(host: str) -> str:
    try:
        return f"[{host}]" if ipaddress.ip_address(host).version == 6 else host
    except ValueError:
        return host


def read_config(path: str | Path) -> dict:
    """A zenoh config this module wrote (JSON after ``//`` comment lines), as a dict."""
    text = Path(path).read_text()
    try:
        return json.loads("\n".join(ln for ln in text.splitlines()
                                    if not ln.lstrip().startswith("//")))  # fmt: skip
    except json.JSONDecodeError as exc:
        raise ValueError(f"--join {path}: not a router config of cosim bus certs ({exc})") from None


# --------------------------------------------------------------------------- files
def check_folder(out: Path) -> None:
    """Create ``out`` 0700 (its parents as usual), or accept it when it exists, is a folder,
    belongs to this user and no one else may write to it; ``ValueError`` in one line else."""
    if not out.exists() and not out.is_symlink():
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
            out.mkdir(mode=0o700)
        except OSError as exc:
            raise ValueError(
                f"cannot create the certificate folder {out}: {exc.strerror}"
            ) from None
        os.chmod(out, 0o700)  # whatever the umask
        return
    try:
        st = os.stat(out)
    except OSError as exc:
        raise ValueError(f"the certificate folder {out}: {exc.strerror}") from None
    if not stat.S_ISDIR(st.st_mode):
        raise ValueError(f"the certificate folder {out} is not a folder")
    if st.st_uid != os.geteuid():
        raise ValueError(f"the certificate folder {out} belongs to uid {st.st_uid}, not to this "
                         f"user (uid {os.geteuid()}): choose a folder of your own")  # fmt: skip
    if st.st_mode & 0o022:
        raise ValueError(f"the certificate folder {out} may be written by others (mode "
                         f"{stat.S_IMODE(st.st_mode):o}): chmod go-w it")  # fmt: skip


def _write_file(path: Path, data: bytes, mode: int) -> None:
    """``data`` into ``path`` with ``mode`` from its creation: a fresh file of ``mkstemp``
    (O_EXCL: never an existing file or a planted symlink) renamed over ``path`` (a rename
    replaces a symlink there, never follows it)."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        os.fchmod(fd, mode)
        os.write(fd, data)
        os.fsync(fd)
    except BaseException:
        os.close(fd)
        os.unlink(tmp)
        raise
    os.close(fd)
    os.replace(tmp, path)


def _write_key(path: Path, key) -> None:
    """The private key, PKCS#8 PEM, mode 0600 from its creation (never readable by others)."""
    from cryptography.hazmat.primitives import serialization

    data = key.private_bytes(
        serialization.Encoding.PEM,
        serialization.PrivateFormat.PKCS8,
        serialization.NoEncryption(),
    )
    _write_file(path, data, 0o600)


def _write_public(path: Path, text: str | bytes) -> None:
    _write_file(path, text.encode() if isinstance(text, str) else text, 0o644)


# --------------------------------------------------------------------------- certificates
def _name(cn: str):
    from cryptography import x509
    from cryptography.x509.oid import NameOID

    return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, cn)])


def _sans(hosts: Iterable[str]):
    """The subject alternative names of ``hosts`` (None when there are none)."""
    from cryptography import x509

    out, seen = [], set()
    for h in hosts:
        if h in seen:
            continue
        seen.add(h)
        try:
            out.append(x509.IPAddress(ipaddress.ip_address(h)))
        except ValueError:
            out.append(x509.DNSName(h))
    return x509.SubjectAlternativeName(out) if out else None


def _load_ca(ca_key: str | Path):
    """The CA of an earlier ``cosim bus certs``: its key ``ca_key`` and ``ca.pem`` beside it;
    ``ValueError`` naming ``--ca-key`` when either cannot be used."""
    from cryptography import x509
    from cryptography.hazmat.primitives import serialization
    from cryptography.hazmat.primitives.asymmetric import ec

    key_path = Path(ca_key)
    cert_path = key_path.with_name("ca.pem")
    try:
        st = os.stat(key_path)
        if st.st_mode & 0o077:
            raise ValueError(f"--ca-key {key_path} may be read by others (mode "
                             f"{stat.S_IMODE(st.st_mode):o}): chmod 600 it")  # fmt: skip
        key = serialization.load_pem_private_key(key_path.read_bytes(), password=None)
        cert = x509.load_pem_x509_certificate(cert_path.read_bytes())
    except OSError as exc:
        raise ValueError(f"--ca-key {exc.filename}: {exc.strerror}") from None
    except (TypeError, ValueError) as exc:
        if str(exc).startswith("--ca-key"):
            raise
        raise ValueError(f"--ca-key {key_path}: not a CA key of cosim bus certs ({exc})") from None
    if not isinstance(key, ec.EllipticCurvePrivateKey) or (
        key.public_key().public_numbers() != cert.public_key().public_numbers()
    ):
        raise ValueError(f"--ca-key {key_path} is not the key of {cert_path}")
    return key, cert


def _new_ca(name: str, now, until):
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes
    from cryptography.hazmat.primitives.asymmetric import ec

    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca_name = _name(name)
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
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(ca_key.public_key()),
                       critical=False)  # fmt: skip
        .sign(ca_key, hashes.SHA256())
    )
    return ca_key, ca


def _issue(ident: Identity, key, ca_key, ca, now, until):
    """The certificate of ``ident``: serverAuth for the router, clientAuth for the rest."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes
    from cryptography.x509.oid import ExtendedKeyUsageOID

    usage = ExtendedKeyUsageOID.SERVER_AUTH if ident.name == ROUTER else (
        ExtendedKeyUsageOID.CLIENT_AUTH)  # fmt: skip
    ski = ca.extensions.get_extension_for_class(x509.SubjectKeyIdentifier).value
    builder = (
        x509.CertificateBuilder()
        .subject_name(_name(ident.common_name))
        .issuer_name(ca.subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now)
        .not_valid_after(min(until, ca.not_valid_after_utc))
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(
            x509.KeyUsage(True, False, False, False, False, False, False, False, False),
            critical=True,
        )
        .add_extension(x509.ExtendedKeyUsage([usage]), critical=False)
        .add_extension(x509.AuthorityKeyIdentifier.from_issuer_subject_key_identifier(ski),
                       critical=False)  # fmt: skip
    )
    sans = _sans(ident.hosts)
    if sans is not None:
        builder = builder.add_extension(sans, critical=False)
    return builder.sign(ca_key, hashes.SHA256())


def write_certs(
    out_dir: str | Path,
    sc: Scenario,
    *,
    router: str = f"localhost:{DEFAULT_PORT}",
    hosts: Mapping[str, Sequence[str]] | None = None,
    groups: Sequence[Sequence[str]] | None = None,
    run_id: str | None = None,
    run_prefix: str | None = None,
    days: int = DEFAULT_DAYS,
    ca_key: str | Path | None = None,
    join: str | Path | None = None,
) -> list[Path]:
    """Write ``ca.pem`` (and ``ca.key``, 0600, unless ``ca_key`` names the key of an existing
    CA to issue with), ``<identity>.key`` (0600) / ``<identity>.pem`` and
    ``<identity>.json5`` for every identity of ``sc`` into ``out_dir``; the router's
    policy also holds that of the router config ``join`` (another run of the same CA).
    Returns the files written."""
    from cosim._extras import need

    need("cryptography", "tls")
    from cryptography.hazmat.primitives import serialization
    from cryptography.hazmat.primitives.asymmetric import ec

    if not (isinstance(days, int) and days > 0):
        raise ValueError(f"--days must be an integer > 0, got {days!r}")
    if run_id and run_prefix:
        raise ValueError("--run-id and --run-prefix exclude each other (one run, or the runs "
                         "of one prefix)")  # fmt: skip
    router_addr = parse_router(router)
    idents = identities(sc, groups, hosts, router_host=router_addr[0], run_id=run_id)
    acl = access_control(sc, idents, run_id, run_prefix)
    if join:
        acl = merge_access_control(read_config(join).get("access_control") or {}, acl)
    out = Path(out_dir)
    now = datetime.datetime.now(datetime.UTC) - datetime.timedelta(minutes=5)
    until = now + datetime.timedelta(days=days)
    if ca_key:
        ca_priv, ca = _load_ca(ca_key)
    check_folder(out)
    if not ca_key:
        ca_priv, ca = _new_ca(f"cosim-smooth CA {sc.name}", now, until)
    pem = serialization.Encoding.PEM
    written = [out / "ca.pem"]
    _write_public(out / "ca.pem", ca.public_bytes(pem))
    if not ca_key or Path(ca_key).resolve() == (out / "ca.key").resolve():
        if not ca_key:
            _write_key(out / "ca.key", ca_priv)
        written.append(out / "ca.key")
    for ident in idents:
        key = ec.generate_private_key(ec.SECP256R1())
        cert = _issue(ident, key, ca_priv, ca, now, until)
        _write_key(out / f"{ident.name}.key", key)
        _write_public(out / f"{ident.name}.pem", cert.public_bytes(pem))
        conf = identity_config(ident, router_addr, acl if ident.name == ROUTER else None)
        header = (f"// zenoh config of the identity {ident.common_name!r} of scenario "
                  f"{sc.name!r}, written by `cosim bus certs` (docs/multihost.md)\n")  # fmt: skip
        _write_public(out / f"{ident.name}.json5", header + json.dumps(conf, indent=2) + "\n")
        written += [out / f"{ident.name}.key", out / f"{ident.name}.pem",
                    out / f"{ident.name}.json5"]  # fmt: skip
    return written
