"""`cosim run [SCENARIO]`: run a co-simulation scenario (default: quad_cube), locally or
distributed over zenoh, and write out/<run>/results.csv (or, with --format parquet, the folder
results.parquet: one Parquet file per flush), run.json, summary.md and plots.

The run folder, run.json (status running) and the results exist before the first step; the
rows are written as the run goes (at most 1 s or 1 000 rows behind), so even a hard kill
leaves a readable prefix (cosim report DIR then says incomplete). Every fault ends in one line
on stderr naming the component (and the scenario's file:line where the cause is written
there) and an exit code of its own: 0 done, 1 a component failed, 2 invalid input, 3 a
component stalled, 4 a component could not start, 5 the bus could not be joined, 6 the
results could not be written (disk full), 130 interrupted (SIGINT), 143 terminated (SIGTERM);
see docs/cosim.md."""

from __future__ import annotations

import argparse
import contextlib
import math
import signal
import sys
import threading
from dataclasses import replace
from pathlib import Path

from cosim.commands import about, hard_exit
from cosim.fmi.catalogue import DEFAULT_FMU_DIR
from cosim.spec import COUPLINGS, load_scenario
from cosim.spec.build import with_output_interval, with_record, with_settings
from cosim.spec.bus import add_config_argument
from cosim.spec.scenario import flag_value


def register(subparsers, name: str = "run") -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        name,
        help="run a co-simulation scenario (default: the quad_cube mission)",
        description=about(__doc__),
        epilog=about(__doc__.split("\n\n", 1)[1]),
    )
    p.add_argument(
        "scenario", nargs="?", default="quad_cube",
        help="shipped name, TOML, .ssp or .ssd file, or one .fmu run alone (its default "
        "experiment, every output recorded, --set NAME=VALUE for its start values)",
    )  # fmt: skip
    p.add_argument("--list", action="store_true", help="list the shipped scenarios and exit")
    p.add_argument("--distributed", action="store_true", help="one node process per component")
    p.add_argument(
        "--backend",
        choices=("python", "native"),
        default="python",
        help="local runs: the master's loop in Python (python, one fmpy call per FMI function) "
        "or in C over the same FMU instances (native: the same results bit for bit, several "
        "times faster; not with --distributed)",
    )
    p.add_argument(
        "--no-spawn",
        action="store_true",
        help="distributed: do not start the nodes here (they run elsewhere, e.g. in containers)",
    )
    p.add_argument(
        "--node-groups",
        help="distributed: components hosted together, e.g. 'trajectory,controller;motor_1,"
        "motor_2,motor_3,motor_4;body', or 'auto': one node per core but one (default: one "
        "node per component)",
    )
    p.add_argument("--run-id", help="run id (default: <scenario>-<time>-<random>)")
    p.add_argument("--force", action="store_true",
                   help="replace the run already in <output>/<run id> (a reused --run-id is "
                   "refused without it)")  # fmt: skip
    add_override_arguments(p)
    p.add_argument("--out", type=Path, help="results folder (default: <scenario output>/<run id>)")
    p.add_argument(
        "--step-timeout", type=float, default=4.0,
        help="s of wall time a component may take for one step before it counts as stalled "
        "(the run then ends with exit code 3)",
    )  # fmt: skip
    p.add_argument(
        "--startup-timeout", type=float, default=60.0, help="s to wait for the nodes to be ready"
    )
    p.add_argument("--publish-every", type=int, help="publish signals every N steps (0 = off)")
    p.add_argument(
        "--initial-inputs",
        choices=("outputs", "zero"),
        default="outputs",
        help="inputs of the first step: the sources' initial outputs, or 0 as FMPy's SSP master",
    )
    p.add_argument(
        "--ready-file",
        type=Path,
        metavar="FILE",
        help="write the run id to FILE when the first step begins (for scripts and tests)",
    )
    p.add_argument(
        "--format",
        choices=("csv", "parquet", "mcap"),
        default="csv",
        help="results as results.csv (%%.17g, the default), as the folder results.parquet "
        "(float64, zstd: one Parquet file and row group per flush, each whole once it appears; "
        "about a third of the CSV's size) or as results.mcap (for Foxglove, PlotJuggler: every "
        "signal by component, the vehicle in 3D; an MCAP chunk per flush; docs/mcap.md; needs "
        "the [mcap] extra)",
    )
    bar = p.add_mutually_exclusive_group()
    bar.add_argument("--no-progress", action="store_true",
                     help="no progress bar (there is none when stderr is not a terminal)")
    bar.add_argument("--progress", action="store_true",
                     help="the progress bar even when stderr is not a terminal (a log, a pipe)")
    p.add_argument("--real-time", type=float, nargs="?", const=1.0, metavar="FACTOR",
                   help="pace the communication points to the wall clock (FACTOR x real time, "
                        "default 1); late steps are counted in run.json (stats.real_time)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.set_defaults(func=main, hard_exit=True)
    return p


def add_override_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--start-time", type=float, help="override the scenario's start time, s")
    p.add_argument("--stop-time", type=float, help="override the scenario's stop time, s")
    p.add_argument("--step", type=float, help="override the communication step, s")
    p.add_argument("--coupling", choices=COUPLINGS, help="override the coupling scheme")
    p.add_argument(
        "--fmu-dir", default=DEFAULT_FMU_DIR, help=f"FMUs of a kind go here ({DEFAULT_FMU_DIR})"
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="COMPONENT.PARAMETER=VALUE",
        help="set a component parameter (repeatable), e.g. --set px4.port=4561 "
        "--set sensors.perfect=true",
    )
    p.add_argument(
        "--record", action="append", default=[], metavar="COMPONENT.VARIABLE",
        help="record this variable too (repeatable; any variable with a value: outputs, "
        "locals, inputs, parameters)",
    )  # fmt: skip
    p.add_argument(
        "--fmu-log", choices=("ok", "warning", "error"),
        help="the FMUs' messages kept in run.json (stats.fmu_log): every one (ok), warning and "
        "above (the default, or the scenario's fmu_log), error and above",
    )  # fmt: skip
    p.add_argument(
        "--output-interval", type=float, metavar="S",
        help="s between the rows of the results file (a whole number of steps; default: the "
        "scenario's output_interval, else every step); the summary keeps every step",
    )  # fmt: skip
    g = p.add_argument_group("one FMU alone (cosim run model.fmu)")
    g.add_argument("--interface", choices=("cs", "me"),
                   help="co-simulation (default when the FMU has it) or model exchange")
    g.add_argument(
        "--solver", metavar="NAME[,KEY=VALUE...]",
        help="model exchange: cvode (default), euler or rk4, with settings, e.g. "
        "'cvode,rtol=1e-8' or 'euler,substeps=10,locate_events=false' (cosim/spec/solver.py)",
    )  # fmt: skip
    g.add_argument("--input", type=Path, metavar="FILE.csv",
                   help="inputs from a CSV file: time first, one column per input (by name)")
    add_config_argument(p)


def parse_solver(text: str):
    """``NAME[,KEY=VALUE...]`` -> ``SolverSpec`` (``ValueError`` naming ``--solver``)."""
    from cosim.spec.solver import SolverSpec

    name, *pairs = [x.strip() for x in text.split(",")]
    table: dict[str, object] = {"name": name}
    for pair in pairs:
        key, sep, raw = pair.partition("=")
        if not sep:
            raise ValueError(f"--solver takes NAME[,KEY=VALUE...], got {text!r}")
        table[key.strip()] = flag_value(raw)
    try:
        return SolverSpec.from_table(table)
    except ValueError as exc:
        raise ValueError(f"--solver: {exc}") from None


def parse_setting(text: str) -> tuple[str, str, object]:
    """``component.parameter=value`` -> (component, parameter, value); the value is a bool
    (true/false), an int, a float or else the text itself."""
    from cosim.spec.scenario import parse_signal

    key, sep, raw = _split_setting(text)
    parsed = parse_signal(key.strip())  # a quoted name: a.'m.x[1,2]'=3
    if parsed is not None and parsed[1]:
        return parsed[0], parsed[1], flag_value(raw)
    comp, dot, name = key.strip().partition(".")  # a glob: 'motor_*.R_e=0.1'
    if not sep or not dot or not comp or not name:
        raise ValueError(f"--set takes COMPONENT.PARAMETER=VALUE, got {text!r}")
    return comp, name.strip(), flag_value(raw)


def _split_setting(text: str) -> tuple[str, str, str]:
    """``key=value`` split at the first ``=`` outside a single-quoted name."""
    quoted = False
    for i, ch in enumerate(text):
        if ch == "'":
            quoted = not quoted
        elif ch == "=" and not quoted:
            return text[:i], "=", text[i + 1 :]
    return text, "", ""


def _fmu_scenario(args):
    """``cosim run model.fmu``: the scenario of one FMU (``cosim.fmi.single``)."""
    from cosim.fmi.single import fmu_scenario

    values = {}
    for text in getattr(args, "set", None) or []:
        key, sep, raw = text.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"--set takes VARIABLE=VALUE for one FMU, got {text!r}")
        values[key.strip()] = flag_value(raw)
    solver = parse_solver(args.solver) if getattr(args, "solver", None) else None
    sc, skipped = fmu_scenario(
        args.scenario, interface=getattr(args, "interface", None), solver=solver,
        start_values=values, start_time=getattr(args, "start_time", None),
        stop_time=args.stop_time, step=args.step, inputs=getattr(args, "input", None),
    )  # fmt: skip
    if skipped:
        print(f"cosim run: not recorded: {', '.join(skipped)}", file=sys.stderr)
    return sc


def scenario_from_args(args):
    """The scenario with the flags' overrides; a bad flag is blamed on the flag."""
    for attr in ("stop_time", "step"):
        v = getattr(args, attr, None)
        if v is not None and not (math.isfinite(v) and v > 0):
            flag = "--" + attr.replace("_", "-")
            raise ValueError(f"{flag} must be a finite number > 0 (s), got {v:g}")
    if str(args.scenario).endswith(".fmu"):
        sc = _fmu_scenario(args)
        return _with_record(sc, args)
    for flag in ("interface", "solver", "input"):
        if getattr(args, flag, None) is not None:
            raise ValueError(f"--{flag} is for one FMU run alone (cosim run model.fmu); a "
                             "scenario says it per component ([components.X])")  # fmt: skip
    sc = load_scenario(args.scenario)
    if getattr(args, "zenoh_config", None):
        sc = replace(sc, bus=sc.bus.with_config_file(args.zenoh_config, "--zenoh-config"))
    settings: dict[str, object] = {}
    for text in getattr(args, "set", None) or []:
        comp, name, value = parse_setting(text)
        settings[f"{comp}.{name}"] = value
    if settings:  # component names may be globs: --set 'motor_*.R_e=0.1'
        sc = with_settings(sc, settings, origin="--set")
    changes = {a: getattr(args, a, None) for a in ("start_time", "stop_time", "step",
                                                   "coupling")}  # fmt: skip
    changes = {k: v for k, v in changes.items() if v is not None}
    if changes:
        try:
            sc = sc.with_overrides(**changes)
        except ValueError as exc:
            flags = " and ".join("--" + k.replace("_", "-") for k in changes)
            raise ValueError(f"{flags}: {exc}") from None
    return _with_record(sc, args)


def _with_output_interval(sc, args):
    """``--fmu-log`` and ``--output-interval`` (checked against the step) set on the scenario."""
    if getattr(args, "fmu_log", None):
        sc = replace(sc, fmu_log=args.fmu_log)
    return with_output_interval(sc, getattr(args, "output_interval", None),
                                "--output-interval")  # fmt: skip


def _with_record(sc, args):
    """``--record COMPONENT.VARIABLE`` added to the scenario's record list."""
    return _with_output_interval(with_record(sc, getattr(args, "record", None) or [],
                                             "--record"), args)  # fmt: skip


class Interrupts:
    """SIGINT/SIGTERM: while stepping, ask the master to stop after the current step (an
    exception raised inside an FMU's own Python code would look like an FMU error); before
    that, interrupt the start-up at once."""

    def __init__(self):
        from cosim.run import StopRequest

        self.stop = StopRequest()
        self.stepping = False

    def __call__(self, signum, frame):
        from cosim.run import Interrupted

        if self.stepping:
            self.stop.set(signum)
        else:
            raise Interrupted(signum)

    def install(self) -> None:
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGTERM, self)
            signal.signal(signal.SIGINT, self)


def _check_flags(args) -> None:
    if args.real_time is not None and not (math.isfinite(args.real_time) and args.real_time > 0):
        raise ValueError(f"--real-time must be a factor > 0 (1: wall-clock pace), got "
                         f"{args.real_time:g}")  # fmt: skip
    if args.step_timeout <= 0:
        raise ValueError(f"--step-timeout must be > 0 s, got {args.step_timeout:g}")
    if args.startup_timeout <= 0:
        raise ValueError(f"--startup-timeout must be > 0 s, got {args.startup_timeout:g}")
    if args.publish_every is not None and args.publish_every < 0:
        raise ValueError(f"--publish-every must be >= 0, got {args.publish_every}")
    if args.node_groups and (not args.distributed or args.no_spawn):
        raise ValueError("--node-groups needs --distributed (and the nodes started here)")
    if args.no_spawn and not args.distributed:
        raise ValueError("--no-spawn needs --distributed")
    if args.distributed and str(args.scenario).endswith(".fmu"):
        raise ValueError("one FMU alone (cosim run model.fmu) runs in this process: drop "
                         "--distributed")  # fmt: skip
    if args.set and args.distributed and not args.no_spawn:
        raise ValueError(
            "--set with --distributed: the nodes this command starts read the scenario file; "
            "start them yourself with the same --set (cosim node ... --set, then --no-spawn)"
        )


def list_scenarios() -> int:
    from cosim.spec import shipped_scenarios

    shipped = sorted(shipped_scenarios().items())
    width = max(len(name) for name, _ in shipped)
    for name, path in shipped:
        sc = load_scenario(path)
        print(f"{name:{width}s} {sc.stop_time:6g} s  {len(sc.components)} components  "
              f"{sc.description}")  # fmt: skip
    return 0


def main(args) -> int:
    if args.list:
        return list_scenarios()
    _check_flags(args)
    if args.format == "mcap":  # one line before anything starts when the extra is missing
        from cosim.viewers import need
        from cosim.viewers.mcapfile import prestart

        need("foxglove", "foxglove-sdk")
        prestart()  # the writer process starts while this one loads the scenario and the run
    if args.format == "parquet":  # likewise (cosim/_extras.py)
        from cosim._extras import need

        need("pyarrow.parquet", "parquet")
    plots = None
    if not args.no_plots:  # the plot worker loads matplotlib while this process reads the
        from cosim.plots import PlotWorkers  # scenario, starts the run and steps

        plots = PlotWorkers.started()  # (cosim.cli started it first thing: prestart)
    try:
        sc = scenario_from_args(args)
        if plots is not None and not sc.plots:  # a scenario without plots: it ends at once
            plots.close()
            plots = None
        from cosim.bus import check_key_chunk
        from cosim.run import make_run_id
        from cosim.run.session import check_backend

        check_backend(args.backend, args.distributed, "--backend")
        run_id = check_key_chunk(args.run_id or make_run_id(sc.name), "--run-id")
        out_dir = args.out if args.out is not None else Path(sc.output) / run_id
        if args.out is None and args.run_id and not args.force:
            refuse_reuse(out_dir, f"--run-id {run_id}")
        return _run(args, sc, run_id, out_dir, plots or False)
    finally:
        if plots is not None:
            plots.close()  # a worker given no job ends (end of file), whatever ended the run


def refuse_reuse(out_dir: Path, flag: str) -> None:
    """ValueError (one line) when ``out_dir`` holds a run already (its run.json)."""
    from cosim.results import META_NAME

    if (out_dir / META_NAME).is_file():
        raise ValueError(f"{flag}: {out_dir} holds a run already ({META_NAME}); give another "
                         f"run id, or --force to replace it")  # fmt: skip


def progress_wanted(no_progress: bool, stream=None, force: bool = False) -> bool:
    """A progress bar only on a terminal: never with ``--no-progress``, nor when stderr is a
    pipe or a file (a log would fill with carriage returns) unless ``force`` (``--progress``)."""
    if force:
        return not no_progress
    stream = sys.stderr if stream is None else stream
    try:
        return not no_progress and stream.isatty()
    except (AttributeError, ValueError):  # no stderr, or a closed one
        return False


def px4_bridges(sc) -> list:
    """The scenario's PX4 bridge components (kind ``px4_bridge``)."""
    return [c for c in sc.components if c.kind == "px4_bridge"]


def px4_waiting_line(sc) -> str | None:
    """What ``cosim run`` says at once for a scenario with a PX4 bridge: where it waits for
    PX4, for how long, and how to start PX4 (None: no bridge)."""
    bridges = px4_bridges(sc)
    if not bridges:
        return None
    c = bridges[0]
    par = c.parameters
    address, port = par.get("address", "127.0.0.1"), int(par.get("port", 4560))
    wait = float(par.get("connect_timeout", PX4_CONNECT_TIMEOUT))
    return (f"cosim run: waiting for PX4 SITL to connect to {address}:{port} (component "
            f"{c.name}): the run gives up after {wait:g} s of wall time ({c.name}."
            f"connect_timeout) and writes no rows before PX4 connects; start PX4 (airframe "
            f"10016 none_iris) yourself, or run PX4 and this scenario together with "
            f"`flightstack hil --px4 PX4_SITL_BIN` (docs/hil.md)")  # fmt: skip


#: s: the PX4 bridge's default connect_timeout (fmus/px4_bridge/px4_bridge.c)
PX4_CONNECT_TIMEOUT = 60.0


class HoldUntilPx4:
    """A row sink in front of the run's results stream: the rows go to the file only once
    PX4 has connected (the bridge's ``connected`` output, column ``name``, is 1); until then
    they stay in the record. A run that PX4 never joined leaves row 0 in the file, not a
    minute of zeros, and its record is cut to row 0 as well (what is on disk). A record
    without that column: every row goes through."""

    def __init__(self, stream, name: str):
        self.stream, self.name = stream, name
        self.column: int | None = None
        self.joined = False

    def open(self, record) -> None:
        if self.name in record.columns:
            self.column = 1 + record.columns.index(self.name)
        else:
            self.joined = True
        self.stream.open(record)

    def rows(self, record, start: int, stop: int) -> None:
        if not self.joined:
            import numpy as np

            self.joined = bool(np.any(record.data[start:stop, self.column] > 0.5))
        if self.joined:
            self.stream.rows(record, start, stop)

    def close(self, record) -> None:
        if not self.joined and self.column is not None:
            record.finish(0, record.wall_time)
        self.stream.close(record)

    # what _finish and _report read of the results stream
    def __getattr__(self, name):
        return getattr(self.stream, name)


def _hold_for_px4(sc, stream):
    """``stream`` behind a :class:`HoldUntilPx4` for a scenario with a PX4 bridge."""
    bridges = px4_bridges(sc)
    return HoldUntilPx4(stream, f"{bridges[0].name}.connected") if bridges else stream


def _run(args, sc, run_id: str, out_dir: Path, plots) -> int:
    from cosim.results import ResultsStream
    from cosim.run import RunSession
    from cosim.spec.scenario import output_stride

    stream = ResultsStream(out_dir, format=args.format, every=output_stride(sc))
    said = px4_waiting_line(sc)
    if said:
        print(said, file=sys.stderr, flush=True)
        stream = _hold_for_px4(sc, stream)
    interrupts = Interrupts()
    interrupts.install()

    def stepping():
        interrupts.stepping = True
        if args.ready_file is not None:
            args.ready_file.write_text(run_id + "\n")

    def stalled(record):  # the local watchdog: the hung FMU's thread cannot be stopped
        with contextlib.redirect_stderr(sys.__stderr__):  # not into the FMU's captured log
            code = _finish(record, out_dir, stream, plots=False)
        hard_exit(code)

    with RunSession(sc, fmu_dir=args.fmu_dir) as session:
        for note in session.notes:
            print(f"cosim run: warning: {note}", file=sys.stderr)
        record = session.run(
            distributed=args.distributed,
            backend=args.backend,
            run_id=run_id,
            publish_every=args.publish_every,
            initial_inputs=args.initial_inputs,
            step_timeout=args.step_timeout,
            progress=progress_wanted(args.no_progress, force=args.progress),
            stop=interrupts.stop,
            sinks=[stream],
            on_stepping=stepping,
            on_stall=stalled,
            spawn=not args.no_spawn,
            groups=_groups(args.node_groups),
            startup_timeout=args.startup_timeout,
            log_dir=out_dir / "nodes",
            real_time=args.real_time,
        )
    return _finish(record, out_dir, stream, plots=plots)


def _finish(record, out_dir: Path, stream, plots) -> int:
    """The rest of the run folder (the streamed results.csv is complete): run.json with the
    final status and the metrics, summary.md, plots (``plots``: False, or the
    ``cosim.plots.PlotWorkers`` that draw them); the report; the exit code."""
    from cosim.results import write_results
    from cosim.run.faults import STATUS_EXIT
    from cosim.runfolder import WriteFailure

    try:
        stream.close(record)  # after a stall: the rows done until the watchdog fired
        if getattr(stream, "joined", True) is False:
            plots = False  # PX4 never connected: row 0 alone, nothing to draw
    except WriteFailure as exc:
        if record.status in ("ok", "write-failed"):
            record.status, record.error = "write-failed", str(exc)
    if record.status != "write-failed":
        try:
            write_results(record, out_dir, plots=bool(plots), csv=False,
                          plotter=plots or None)  # fmt: skip
        except WriteFailure as exc:
            record.error = f"{exc} (after: {record.error})" if record.error else str(exc)
            record.status = "write-failed"
    stopped = record.steps_done * record.step
    if record.status == "write-failed":
        # the record of the folder is what reached the disk (run.json, summary.md say so)
        record.finish(stream.steps_written, record.wall_time)
        try:  # the final status, if the disk still takes it (run.json stays "running" if not)
            write_results(record, out_dir, plots=False, csv=False)
        except WriteFailure:
            pass
    _report(record, out_dir, stream, stopped)
    return STATUS_EXIT[record.status]


def _groups(text: str | None):
    from cosim.run.spawn import parse_groups

    if not text:
        return None
    return "auto" if text.strip() == "auto" else parse_groups(text)


def _fmu_warnings(record) -> None:
    """One line on stderr per component that logged warnings (errors are in the failure's
    own line; every message at warning and above is in run.json, the host's own notes, such
    as needsExecutionTool, there only)."""
    for name, messages in (record.stats or {}).get("fmu_log", {}).items():
        kinds: dict[str, list[str]] = {}
        for status, category, text in messages:
            if status == "warning" and category != "cosim":
                kinds.setdefault(status, []).append(text)
        for status, texts in kinds.items():
            last = " ".join(texts[-1].split())[:200]
            print(f"cosim run: component {name!r} logged {len(texts)} {status} message(s) "
                  f"(run.json: stats.fmu_log); the last: {last}", file=sys.stderr)  # fmt: skip


def _report(record, out_dir: Path, stream, stopped: float) -> None:
    """One line on stderr for a run that did not complete (``stopped``: the simulated time it
    reached); results and metrics on stdout."""
    _fmu_warnings(record)
    if record.status == "write-failed":
        t, kept = stopped, stream.steps_written * record.step
        print(f"cosim run: error: {record.error}; the run stopped at t = {t:.6g} s; its "
              f"{stream.written} rows up to t = {kept:.6g} s stay readable (cosim report "
              f"{out_dir})", file=sys.stderr, flush=True)  # fmt: skip
        return
    if record.status in ("fmu-terminated", "stopped-by-event"):  # a normal end, chosen
        t_end = record.data[record.steps_done, 0]
        print(f"cosim run: {record.error}; results up to t = {t_end:.6g} s in {out_dir}",
              file=sys.stderr, flush=True)  # fmt: skip
    elif not record.ok:
        t = record.steps_done * record.step
        at = f" at t = {t:.6g} s" if record.status in ("interrupted", "terminated") else ""
        failure = stream.failure
        also = f" (of which {stream.written} rows on disk: {failure})" if failure else ""
        print(f"cosim run: error: {record.error}{at}; partial results ({record.steps_done} "
              f"steps) in {out_dir}{also}", file=sys.stderr, flush=True)  # fmt: skip
        return
    print(f"results: {out_dir}")
    m = record.metrics
    keys = ("tracking_error_rms_m", "tracking_error_max_m", "max_tilt_deg",
            "electrical_energy_J", "real_time_factor")  # fmt: skip
    parts = [f"{k}={m[k]:.4g}" for k in keys if k in m]
    if parts:
        print("  " + "  ".join(parts))
