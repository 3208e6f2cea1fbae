"""`cosim export mcap FOLDER [-o OUT]`: a run, flight, HIL or sweep folder as an MCAP file for
Foxglove and PlotJuggler (every signal by component, the vehicle in 3D, the run's log, run.json
as metadata, the scenario and summary.md attached), or with --profile ros2 as a ROS 2 bag
(geometry_msgs, nav_msgs, sensor_msgs, std_msgs); see docs/mcap.md. Needs the [mcap] extra.

Run folders in any results format (results.csv, results.parquet, results.mcap) and the prefix
a killed run left; a flight folder (flightstack offboard or sitl: flight.json); a HIL folder
(flightstack hil: its co-simulation and its flight, the flight's topics under /flight); a
sweep's kept signals (one topic prefix per case, /case-<id>/...)."""

from __future__ import annotations

import argparse
import pathlib
import sys

from cosim.commands import about

PROFILES = ("foxglove", "ros2")


def register(subparsers, name: str = "export") -> argparse.ArgumentParser:
    p = subparsers.add_parser(name, help="a run, flight, HIL or sweep folder as an MCAP file",
                              description=about(__doc__))  # fmt: skip
    sub = p.add_subparsers(dest="export_format", required=True, parser_class=type(p))
    m = sub.add_parser("mcap", help="an MCAP file (Foxglove, PlotJuggler) or a ROS 2 bag",
                       description=about(__doc__))  # fmt: skip
    m.add_argument("folder", type=pathlib.Path, help="a run, flight, HIL or sweep folder")
    m.add_argument("-o", "--out", type=pathlib.Path,
                   help="the MCAP file (default: FOLDER/export.mcap; --profile ros2: the bag "
                   "folder FOLDER/export_ros2, which must not exist)")  # fmt: skip
    m.add_argument("--profile", choices=PROFILES, default="foxglove",
                   help="foxglove: Foxglove's schemas (protobuf) and JSON per component (the "
                   "default); ros2: ROS 2 messages (CDR) in a ROS 2 bag folder (metadata.yaml "
                   "and its .mcap)")  # fmt: skip
    m.add_argument("--topics", action="append", metavar="PATTERN",
                   help="keep only the topics matching this glob (repeatable), e.g. '/body' "
                   "'/motor_*' '/pose/*'; default: all")  # fmt: skip
    m.set_defaults(func=main)
    return p


def main(args) -> int:
    from cosim.viewers.sources import read_sources

    folder = args.folder
    sources = read_sources(folder)  # ValueError: not a run, flight, HIL or sweep folder
    if args.profile == "ros2":
        from cosim.viewers.ros2 import write_bag

        out = args.out or folder / "export_ros2"
        counts = write_bag(sources, out, topics=args.topics)
        print(f"ros2 bag: {out} ({sum(counts.values())} messages on {len(counts)} topics)")
        return 0
    from cosim.viewers.mcapfile import write_sources

    out = args.out or folder / "export.mcap"
    flag = "-o " if args.out else ""
    if out.exists() and out.is_dir():
        raise ValueError(f"-o {out}: a folder; give the MCAP file's name")
    if not out.parent.is_dir():
        raise ValueError(f"{flag}{out}: no such folder {out.parent}")
    try:
        write_sources(sources, out, topics=args.topics)
    except (OSError, RuntimeError) as exc:  # the SDK's writer says only the OS error
        why = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise ValueError(f"{flag}{out}: cannot write ({why})") from None
    size = out.stat().st_size
    rows = sum(len(s.rows) for s in sources)
    print(f"mcap: {out} ({rows} rows, {size / 1e6:.3g} MB)", file=sys.stdout)
    return 0
