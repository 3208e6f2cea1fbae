"""``flightstack report DIR``: summary.md, summary.json and plots again from a run folder (also
of a killed flight: "incomplete (process ended at ...)")."""

from __future__ import annotations

import sys

from flightstack.exitcodes import EXIT_FLIGHT, EXIT_OK


def register(sub) -> None:
    r = sub.add_parser(
        "report",
        help="summary.md, summary.json and plots again from a run folder (also of a killed flight)",
    )
    r.add_argument("dir", help="the run folder (the flight's --out)")
    r.add_argument("--no-plots", action="store_true", help="write the summary only")
    r.set_defaults(func=cmd_report)


def cmd_report(args) -> int:
    from flightstack.report.flight import report_folder, summary_lines

    try:
        rep = report_folder(args.dir, plots=not args.no_plots)
    except OSError as exc:
        print(f"flightstack report: cannot write into {args.dir}: {exc}", file=sys.stderr)
        return EXIT_FLIGHT
    print(f"{args.dir}: {rep.status}")
    if rep.torn:
        print(f"{rep.torn} torn last line(s) ignored")
    for line in summary_lines(rep):
        print(line)
    print(f"summary in {args.dir}/summary.md")
    return EXIT_OK
