"""`cosim bus certs DIR --scenario S`: what a secure deployment of a scenario over several
hosts needs on the zenoh bus (cosim.buscerts): a CA (ca.pem, its key ca.key 0600), a key
(0600) and certificate per identity (router: a server certificate for its hosts only;
master, one per component or node group, watch: client certificates; the identity as the
CN) and one zenoh config per identity (<identity>.json5: tls/ endpoints, mutual TLS, the
router's name checked, and for the router the default-deny access control and the limits it
enforces), every rule confined to one run (--run-id) or to the run ids of one prefix.

Add or re-issue identities with the same CA: --ca-key DIR/ca.key. Revoke (zenoh has no
revocation list): a new CA, new files everywhere, restart the router. See
docs/multihost.md."""

from __future__ import annotations

import argparse
import sys

from cosim.commands import about


def register(subparsers, name: str = "bus") -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        name, help="secure zenoh bus: certificates and configs", description=about(__doc__)
    )
    sub = p.add_subparsers(dest="bus_command", required=True, parser_class=type(p))
    c = sub.add_parser(
        "certs", help="write a CA, per-identity keys, certificates and zenoh configs",
        description=about(__doc__),
    )  # fmt: skip
    c.add_argument("dir", help="folder to write into (created; files of a former run replaced)")
    c.add_argument("--scenario", default="quad_cube", help="shipped name or TOML file")
    c.add_argument(
        "--router",
        default="localhost:7447",
        metavar="HOST[:PORT]",
        help="the TLS endpoint the router listens on and every other identity connects to "
        "(default localhost:7447; port 7447 if omitted); HOST goes into the router's SANs",
    )
    c.add_argument(
        "--hosts",
        metavar="IDENTITY=HOST,...",
        help="more SANs per identity (repeat an identity for several hosts), e.g. "
        "body=10.0.0.3,master=box1",
    )
    c.add_argument(
        "--node-groups",
        help="one identity per node group, e.g. 'trajectory,controller;motor_1,motor_2,"
        "motor_3,motor_4;body' (named motor_1+motor_2+...; default: one per component)",
    )
    scope = c.add_mutually_exclusive_group()
    scope.add_argument(
        "--run-id",
        help="confine every identity to this one run (rules on cosim/RUN/** only; CNs "
        "<identity>@RUN)",
    )
    scope.add_argument(
        "--run-prefix",
        help="confine them to the run ids that start with this (default: '<scenario>-', the "
        "master's own run ids)",
    )
    c.add_argument("--days", type=int, default=365, help="validity of the certificates, days")
    c.add_argument(
        "--ca-key",
        metavar="FILE",
        help="issue with the CA of this key (ca.pem beside it) instead of a new CA: add or "
        "re-issue identities (default: a new CA, its key written to DIR/ca.key, 0600)",
    )
    c.add_argument(
        "--join",
        metavar="ROUTER_JSON5",
        help="the router's policy also holds that of this router config of the same CA (one "
        "router for several runs)",
    )
    c.set_defaults(func=certs)
    return p


def certs(args) -> int:
    from pathlib import Path

    from cosim.buscerts import parse_hosts, write_certs
    from cosim.run.spawn import parse_groups
    from cosim.spec import load_scenario

    sc = load_scenario(args.scenario)
    groups = parse_groups(args.node_groups) if args.node_groups else None
    written = write_certs(
        Path(args.dir), sc, router=args.router, hosts=parse_hosts(args.hosts),
        groups=groups, run_id=args.run_id, run_prefix=args.run_prefix, days=args.days,
        ca_key=args.ca_key, join=args.join,
    )  # fmt: skip
    configs = sorted(p.name for p in written if p.suffix == ".json5")
    ca = "ca.pem, ca.key (0600)" if any(p.name == "ca.key" for p in written) else "ca.pem"
    print(f"{len(written)} files in {args.dir} for scenario {sc.name}: {ca} and, per "
          f"identity, .key (0600) .pem .json5: {', '.join(c[:-6] for c in configs)}")  # fmt: skip
    runs = f"run {args.run_id}" if args.run_id else (
        f"run ids {args.run_prefix or sc.name + '-'}*")  # fmt: skip
    print(f"identities confined to {runs}", file=sys.stderr)
    print(f"router: python -m cosim.bus router --zenoh-config {args.dir}/router.json5",
          file=sys.stderr)  # fmt: skip
    return 0
