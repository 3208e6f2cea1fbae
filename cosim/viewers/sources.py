"""The folders ``cosim export mcap`` reads, each as records of rows (time first) and their
run.json: a run folder (``run.json`` with ``results.csv``, ``results.parquet`` or
``results.mcap``), a flight folder (``flight.json``: ``flightstack offboard``/``sitl``), a HIL
folder (``hil.json``: its co-simulation ``cosim/`` and its flight ``flight/``) and a sweep
(``sweep.json``: the kept signals of each case, ``signals/case-<id>.parquet``).

Flight folders are read as files (``flight.json`` of format ``flightstack-flight/1``, the
``telemetry_<run>.csv`` files, whose header names the columns: flightstack/record.py), so
this package does not import the flight stack. A flight's runs follow each other on one time
line: the first run's ticks from t = 0 (the mission time of its setpoint grid, s; PX4's boot
time is not in the record), each later run from one second after the previous one's last
tick; positions in the mission frame (z up: flightstack/mission/frames.py).
"""

from __future__ import annotations

import json
import pathlib
from dataclasses import dataclass, field

import numpy as np

FLIGHT_FORMAT = "flightstack-flight/1"
#: a flight's CSV columns -> (component, variable) of the file's topics
_FLIGHT_GROUPS = (("sp_", "setpoint"), ("est_", "estimate"))
#: a flight's reference, estimate and truth columns, mission frame (z up)
_FLIGHT_ROLES = {
    "reference": ["reference.x", "reference.y", "reference.z"],
    "estimate": ["tracking.x_est", "tracking.y_est", "tracking.z_est"],
    "flown": ["tracking.x_true", "tracking.y_true", "tracking.z_true"],
}


@dataclass
class Source:
    """What to write: the columns (``component.variable``), the rows (time first), run.json
    (``meta``: components and summary roles say what the 3D view shows), the recorded String
    signals, the folder's summary and extra log lines (time, text); ``prefix``: a topic
    prefix (a sweep's cases)."""

    columns: list[str]
    rows: np.ndarray
    meta: dict
    strings: dict = field(default_factory=dict)
    summary: str | None = None
    notes: list[tuple[float, str]] = field(default_factory=list)
    prefix: str = ""
    attachments: list[pathlib.Path] = field(default_factory=list)


def kind_of(folder: pathlib.Path) -> str:
    """``run``, ``flight``, ``hil`` or ``sweep``; ValueError (one line) for anything else."""
    folder = pathlib.Path(folder)
    if not folder.exists():
        raise ValueError(f"{folder}: no such folder (give a run, flight, HIL or sweep folder)")
    if not folder.is_dir():
        raise ValueError(f"{folder}: not a folder (a run, flight, HIL or sweep folder)")
    if (folder / "hil.json").is_file():
        return "hil"
    if (folder / "sweep.json").is_file():
        return "sweep"
    if (folder / "flight.json").is_file():
        return "flight"
    if any((folder / n).exists() for n in ("results.csv", "results.parquet", "results.mcap")):
        return "run"
    raise ValueError(f"{folder}: not a run folder (no run.json with results.csv, "
                     "results.parquet or results.mcap), nor a flight (flight.json), HIL "
                     "(hil.json) or sweep (sweep.json) folder")  # fmt: skip


def read_sources(folder) -> list[Source]:
    """The records of ``folder`` (see the module docstring)."""
    folder = pathlib.Path(folder)
    kind = kind_of(folder)
    if kind == "run":
        return [run_source(folder)]
    if kind == "flight":
        return [flight_source(folder)]
    if kind == "sweep":
        return sweep_sources(folder)
    out = []
    if (folder / "cosim").is_dir():
        out.append(run_source(folder / "cosim"))
    if (folder / "flight" / "flight.json").is_file():
        flight = flight_source(folder / "flight")
        flight.prefix = "flight"
        out.append(flight)
    if not out:
        raise ValueError(f"{folder}: a HIL folder without its cosim/ or flight/ record")
    return out


def run_source(folder: pathlib.Path) -> Source:
    from cosim.results import load_run, run_status

    rec = load_run(folder)
    meta = rec.meta
    if rec.status == "running":
        meta = {**meta, "status": run_status(rec)}
    summary = folder / "summary.md"
    scenario = pathlib.Path(rec.scenario_path or "")
    text = summary.read_text(encoding="utf-8") if summary.is_file() else None
    attach = [scenario] if scenario.suffix and scenario.is_file() else []
    return Source(rec.columns, rec.rows, meta, rec.strings, text, attachments=attach)


def flight_source(folder: pathlib.Path) -> Source:
    from cosim.runfolder import read_rows

    path = folder / "flight.json"
    try:
        meta = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: unreadable ({exc})") from None
    if meta.get("format") != FLIGHT_FORMAT:
        raise ValueError(f"{path}: format {meta.get('format')!r}, expected {FLIGHT_FORMAT!r}")
    blocks, columns, notes, offset = [], None, [], 0.0
    for run in meta.get("runs", []):
        csv = folder / str(run.get("file", ""))
        if not csv.is_file():
            notes.append((offset, f"run {run.get('label')}: {csv.name} missing"))
            continue
        data, torn, header = read_rows(csv)
        names = [flight_column(h) for h in header[1:]]
        if columns is None:
            columns = names
        elif names != columns:
            raise ValueError(f"{csv}: columns differ from the flight's first run")
        if len(data):
            data = data.copy()
            data[:, 0] += offset
            notes.append((float(data[0, 0]), f"run {run.get('label')} ({run.get('mode')}, "
                          f"{run.get('status')}): {len(data)} ticks from t = {data[0, 0]:.6g} s"
                          + (" (a torn last line ignored)" if torn else "")))  # fmt: skip
            blocks.append(data)
            offset = float(np.nanmax(data[:, 0])) + 1.0
    if columns is None:
        raise ValueError(f"{folder}: a flight folder without any telemetry_<run>.csv")
    rows = np.concatenate(blocks) if blocks else np.empty((0, 1 + len(columns)))
    have = set(columns)
    roles = {k: v for k, v in _FLIGHT_ROLES.items() if all(c in have for c in v)}
    run_meta = {"run_id": meta.get("mission", folder.name), "scenario": "flight",
                "scenario_path": "", "status": meta.get("status", "?"),
                "error": meta.get("error", ""), "summary_roles": roles, "components": {},
                "flight": {k: v for k, v in meta.items() if k != "runs"},
                "runs": meta.get("runs", [])}  # fmt: skip
    summary = folder / "summary.md"
    return Source(columns, rows, run_meta,
                  summary=summary.read_text(encoding="utf-8") if summary.is_file() else None,
                  notes=notes)  # fmt: skip


def flight_column(name: str) -> str:
    """A flight CSV column as ``component.variable``: ``x_ref`` -> ``reference.x``,
    ``sp_north`` -> ``setpoint.north``, ``est_north`` and the attitude -> ``estimate.…``,
    the derived columns -> ``tracking.…``, ``send_time`` -> ``flight.send_time``."""
    if name.endswith("_ref"):
        return f"reference.{name[:-4]}"
    for start, comp in _FLIGHT_GROUPS:
        if name.startswith(start):
            return f"{comp}.{name[len(start) :]}"
    if name in (
        "roll",
        "pitch",
        "yaw_est",
        "position_age",
        "true_north",
        "true_east",
        "true_down",
        "truth_age",
        "position_px4_age",
        "truth_px4_age",
        "yaw_true",
    ):
        return f"estimate.{name}"  # fmt: skip
    if name == "send_time":
        return "flight.send_time"
    return f"tracking.{name}"


def sweep_sources(folder: pathlib.Path) -> list[Source]:
    from cosim._extras import need

    pq = need("pyarrow.parquet", "sweep")

    meta = json.loads((folder / "sweep.json").read_text())
    parts = sorted((folder / "signals").glob("case-*.parquet"))
    if not parts:
        raise ValueError(f"{folder}: a sweep without kept signals (signals/case-*.parquet: "
                         "the sweep's [outputs] signals)")  # fmt: skip
    out = []
    for part in parts:
        table = pq.read_table(part)
        names = table.column_names
        if not names or names[0] != "time":
            raise ValueError(f"{part}: first column must be 'time', got {names[:1]}")
        rows = np.column_stack([table.column(n).to_numpy() for n in names]).astype(np.float64)
        case = part.stem.removeprefix("case-")
        out.append(Source(names[1:], rows, {"run_id": f"{meta.get('sweep_id', folder.name)}"
                                            f" case {case}", "scenario": meta.get("scenario",
                                            "?"), "status": "ok", "summary_roles": {},
                                            "components": {}},
                          prefix=f"case-{case}"))  # fmt: skip
    return out
