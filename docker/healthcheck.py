#!/usr/bin/env python3
"""Container health checks of the compose services (installed in the image as cosim-healthcheck).

    cosim-healthcheck router [PID]  the router of this container accepts a zenoh client session
                                    (TLS variant: completes a TLS handshake with a certificate
                                    of the deployment's CA: the router's own is a server
                                    certificate and cannot join as a client)
    cosim-healthcheck node [PID]    the node of this container holds its liveliness token
                                    (cosim/<run>/@ctl/alive/<component>/<host>/<pid>):
                                    FMU loaded, serving

Both read what to check from the command line of the process they check (``python -m cosim.bus
router --listen ...`` or ``cosim node --component ... --run-id ...``) found in ``/proc`` (or
given by PID), and the
zenoh settings from the same environment variables as that process (``COSIM_ZENOH_MODE``,
``COSIM_ZENOH_CONNECT``, and ``COSIM_ZENOH_CONFIG`` in the TLS variant: its certificate).
Exit 0 healthy, 1 not (one line on stderr says why). A node's readiness
is its liveliness token, not its ``ready`` queryable: a query there counts as the master's hello.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

TIMEOUT_S = 3.0


def processes(pid: int | None = None) -> list[list[str]]:
    """The argument vectors of the processes of this container (its own pid namespace), or of
    process ``pid`` only."""
    out = []
    entries = [Path(f"/proc/{pid}")] if pid else Path("/proc").iterdir()
    for entry in entries:
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            raw = (entry / "cmdline").read_bytes()
        except OSError:
            continue
        if raw:
            out.append([a.decode(errors="replace") for a in raw.rstrip(b"\0").split(b"\0")])
    return out


def option(argv: list[str], name: str) -> str | None:
    for i, arg in enumerate(argv):
        if arg == name and i + 1 < len(argv):
            return argv[i + 1]
        if arg.startswith(name + "="):
            return arg[len(name) + 1 :]
    return None


def find(predicate, pid: int | None = None) -> list[str]:
    """The argv of the Python process that ``predicate`` accepts (not the init that started it:
    docker-init keeps the command line it was given, before the entrypoint completed it)."""
    for argv in processes(pid):
        if Path(argv[0]).name.startswith("python") and predicate(argv):
            return argv
    raise LookupError("the process to check is not running")


def session(connect: list[str]):
    """A client session on ``connect``; with ``COSIM_ZENOH_CONFIG`` (the TLS variant,
    docker/compose.tls.yml) through that zenoh config file, as its identity."""
    import zenoh

    path = os.environ.get("COSIM_ZENOH_CONFIG", "").strip()
    if path:
        from cosim.bus import load_config_file

        conf = load_config_file(path)
        conf.insert_json5("access_control/enabled", "false")  # a client enforces nothing
        conf.insert_json5("listen/endpoints", "[]")
    else:
        conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps("client"))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("connect/endpoints", json.dumps(connect))
    conf.insert_json5("connect/timeout_ms", str(int(TIMEOUT_S * 1000)))
    return zenoh.open(conf)


def check_router(pid: int | None = None) -> str:
    argv = find(lambda a: "cosim.bus" in a and "router" in a, pid)
    listen = option(argv, "--listen") or "tcp/127.0.0.1:7447"
    proto, _, hostport = listen.partition("/")
    host, _, port = hostport.rpartition(":")
    if host in ("0.0.0.0", "[::]", ""):
        host = "127.0.0.1"
    config = os.environ.get("COSIM_ZENOH_CONFIG", "").strip()
    if proto == "tls" and config:
        return tls_handshake(config, host, int(port))
    with session([f"{proto}/{host}:{port}"]):
        pass
    return f"router on {proto}/{host}:{port} accepts zenoh sessions"


def tls_handshake(config: str, host: str, port: int) -> str:
    """The router at ``host:port`` serves TLS with a certificate the CA of ``config`` (the
    router's zenoh config) signed (its name is not checked: the check dials 127.0.0.1)."""
    import socket
    import ssl

    from cosim.bus import TLS_PATH, load_config_file

    tls = json.loads(load_config_file(config).get_json(TLS_PATH))
    ctx = ssl.SSLContext(ssl.PROTOCOL_TLS_CLIENT)
    ctx.check_hostname = False  # the chain is verified (CERT_REQUIRED), the name is not
    ctx.load_verify_locations(tls["root_ca_certificate"])
    with socket.create_connection((host, port), timeout=TIMEOUT_S) as sock:
        with ctx.wrap_socket(sock, server_hostname=host) as conn:
            name = dict(x[0] for x in conn.getpeercert()["subject"]).get("commonName", "?")
    return f"router on tls/{host}:{port} serves TLS as {name!r}, a certificate of its CA"


def check_node(pid: int | None = None) -> str:
    argv = find(lambda a: "node" in a and "--component" in a, pid)
    run, components = option(argv, "--run-id"), option(argv, "--component")
    if not run or not components:
        raise LookupError(f"no --run-id/--component in {' '.join(argv)}")
    connect = [e for e in os.environ.get("COSIM_ZENOH_CONNECT", "").split(",") if e]
    if not connect:
        raise LookupError("COSIM_ZENOH_CONNECT is not set")
    missing = []
    with session(connect) as s:
        for comp in (c.strip() for c in components.split(",") if c.strip()):
            key = f"cosim/{run}/@ctl/alive/{comp}/**"  # .../<component>/<host>/<pid>
            if not list(s.liveliness().get(key, timeout=TIMEOUT_S)):
                missing.append(key)
    if missing:
        raise LookupError(f"no liveliness token {', '.join(missing)}")
    return f"node {components} of run {run} is ready"


def main(argv: list[str]) -> int:
    checks = {"router": check_router, "node": check_node}
    if not 1 <= len(argv) <= 2 or argv[0] not in checks or not all(a.isdigit() for a in argv[1:]):
        print(f"usage: cosim-healthcheck {{{'|'.join(checks)}}} [PID]", file=sys.stderr)
        return 2
    try:
        print(checks[argv[0]](int(argv[1]) if len(argv) == 2 else None))
    except Exception as exc:  # noqa: BLE001 - any failure is "unhealthy", said in one line
        print(f"unhealthy: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
