"""`cosim bus certs DIR --scenario S`: what a secure deployment of a scenario over several
hosts needs on the zenoh bus (cosim.buscerts): a CA (ca.pem), a key (0600) and certificate per
identity (router, master, one per component or node group, watch; the identity as the CN,
its hosts as SANs) and one zenoh config per identity (<identity>.json5: tls/ endpoints,
mutual TLS, and for the router the default-deny access control it enforces).

Rotation: run it again into the same folder, hand every host its new files, restart the
router and the processes. See docs/multihost.md."""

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
    c.add_argument("--run-id", help="allow only this run id (default: any run)")
    c.add_argument("--days", type=int, default=365, help="validity of the certificates, days")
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
        groups=groups, run_id=args.run_id, days=args.days,
    )  # fmt: skip
    configs = sorted(p.name for p in written if p.suffix == ".json5")
    print(f"{len(written)} files in {args.dir} for scenario {sc.name}: ca.pem and, per "
          f"identity, .key (0600) .pem .json5: {', '.join(c[:-6] for c in configs)}")  # fmt: skip
    print(f"router: python -m cosim.bus router --zenoh-config {args.dir}/router.json5",
          file=sys.stderr)  # fmt: skip
    return 0
