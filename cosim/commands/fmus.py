"""`cosim fmus build [--out DIR] [--force] [--fmi3] [KIND ...]`: build the co-simulation FMUs.
`cosim fmus cache [--clear]`: list (or remove) the extracted FMUs of the extraction cache."""

from __future__ import annotations

import sys


def register(subparsers, name: str) -> None:
    from cosim.fmi.catalogue import DEFAULT_FMU_DIR as DEFAULT_OUT_DIR
    from cosim.fmi.catalogue import default_kinds, optional_kinds

    KINDS, EXTRA_KINDS = default_kinds(), optional_kinds()

    parser = subparsers.add_parser(name, help="build the co-simulation FMUs (FMI 2.0 or 3.0)")
    actions = parser.add_subparsers(dest="fmus_action", parser_class=type(parser))
    build = actions.add_parser(
        "build",
        help="build missing or stale FMUs (all kinds by default)",
        description="Build the FMUs that are missing or whose sources changed (--force: all): "
        "native FMI 2.0 co-simulation FMUs compiled from the C core (binary and sources), or "
        "FMI 3.0 ones with --fmi3; jsbsim_body is a pythonfmu FMU (FMI 2.0 only). Prints one "
        "'kind: path' line per FMU.",
    )
    build.add_argument(
        "kinds",
        nargs="*",
        metavar="KIND",
        help=f"any of: {', '.join(KINDS)} (default: these), or {', '.join(EXTRA_KINDS)}",
    )
    build.add_argument(
        "--out", default=DEFAULT_OUT_DIR, metavar="DIR", help=f"output folder ({DEFAULT_OUT_DIR})"
    )
    build.add_argument("--force", action="store_true", help="rebuild even when up to date")
    build.add_argument(
        "--fmi3", action="store_true", help="FMI 3.0 co-simulation FMUs (into DIR/fmi3)"
    )
    build.set_defaults(func=run_build)
    cache = actions.add_parser(
        "cache",
        help="list the FMU extraction cache (--clear: empty it)",
        description="Every FMU a run loads is extracted once into the extraction cache, keyed "
        "by the sha256 of the file ($COSIM_CACHE_DIR, else $XDG_CACHE_HOME/cosim, else "
        "~/.cache/cosim; the FMUs in its fmus/ folder), and reused by every later run and "
        "node. Lists one line per entry (sha256 prefix, size, last use, model, source file) and "
        "the total; --clear removes every entry (do not clear while runs are loading FMUs).",
    )
    cache.add_argument("--clear", action="store_true", help="remove every cached extraction")
    cache.set_defaults(func=run_cache)
    parser.set_defaults(func=lambda args: _usage(parser))


def _usage(parser) -> int:
    parser.print_help(sys.stderr)
    return 2


def run_build(args) -> int:
    from cosim.fmi.catalogue import FmuBuildFailed, build_fmus

    try:
        paths = build_fmus(
            args.out, args.kinds or None, force=args.force, fmi_version=3 if args.fmi3 else 2
        )
    except FmuBuildFailed as exc:
        print(f"cosim fmus build: error: {exc}", file=sys.stderr)
        return 1
    for kind, path in paths.items():
        print(f"{kind}: {path}")
    return 0


def run_cache(args) -> int:
    import time

    from cosim.fmi.cache import CacheError, clear, entries, fmu_cache_dir

    folder = fmu_cache_dir()
    if args.clear:
        try:
            n = clear()
        except CacheError as exc:
            print(f"cosim fmus cache: error: {exc}", file=sys.stderr)
            return 1
        print(f"removed {n} cached FMU extraction{'s' if n != 1 else ''} from {folder}")
        return 0
    found = entries()
    print(f"{folder}: {len(found)} entr{'ies' if len(found) != 1 else 'y'}, "
          f"{_size(sum(e.size for e in found))}")  # fmt: skip
    for e in found:
        used = time.strftime("%Y-%m-%d %H:%M", time.localtime(e.used))
        print(f"  {e.sha256[:12]}  {_size(e.size):>9}  {used}  {e.model or '?':20s}  {e.source}")
    return 0


def _size(n: int) -> str:
    for unit in ("B", "kB", "MB", "GB"):
        if n < 1000 or unit == "GB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1000
    return f"{n} B"
