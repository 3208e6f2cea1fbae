"""`cosim run [SCENARIO]`: run a co-simulation scenario (default: quad_cube), locally or
distributed over zenoh, and write out/<run>/results.csv, summary.md and plots."""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path

from cosim.scenario import COUPLINGS, load_scenario


def register(subparsers, name: str = "run") -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        name,
        help="run a co-simulation scenario (default: the quad_cube mission)",
        description=__doc__.splitlines()[0],
    )
    p.add_argument("scenario", nargs="?", default="quad_cube", help="shipped name or TOML file")
    p.add_argument("--list", action="store_true", help="list the shipped scenarios and exit")
    p.add_argument("--distributed", action="store_true", help="one node process per component")
    p.add_argument(
        "--no-spawn",
        action="store_true",
        help="distributed: do not start the nodes here (they run elsewhere, e.g. in containers)",
    )
    p.add_argument(
        "--node-groups",
        help="distributed: components hosted together, e.g. 'trajectory,controller;motor_1,"
        "motor_2,motor_3,motor_4;body' (default: one node per component)",
    )
    p.add_argument("--run-id", help="run id (default: <scenario>-<time>-<random>)")
    add_override_arguments(p)
    p.add_argument("--out", type=Path, help="results folder (default: <scenario output>/<run id>)")
    p.add_argument(
        "--step-timeout", type=float, default=4.0, help="s; a stalled component fails (4)"
    )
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
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.set_defaults(func=main)
    return p


def add_override_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--stop-time", type=float, help="override the scenario's stop time, s")
    p.add_argument("--step", type=float, help="override the communication step, s")
    p.add_argument("--coupling", choices=COUPLINGS, help="override the coupling scheme")
    p.add_argument("--fmu-dir", default="build/fmus", help="where FMUs are built (by kind)")


def scenario_from_args(args):
    sc = load_scenario(args.scenario)
    changes = {}
    for attr in ("stop_time", "step", "coupling"):
        value = getattr(args, attr, None)
        if value is not None:
            changes[attr] = value
    if changes:
        sc = sc.with_overrides(**changes)
        if abs(sc.n_steps * sc.step - sc.stop_time) > 1e-9 * max(1.0, sc.stop_time):
            raise ValueError(
                f"stop_time ({sc.stop_time}) must be a whole number of steps ({sc.step} s)"
            )
    return sc


class _Interrupts:
    """SIGINT/SIGTERM: while stepping, ask the master to stop after the current step (an
    exception raised inside an FMU's own Python code would look like an FMU error); before
    that, interrupt at once."""

    def __init__(self):
        import threading

        self.stop = threading.Event()
        self.stepping = False

    def __call__(self, signum, frame):
        if self.stepping:
            self.stop.set()
        else:
            raise KeyboardInterrupt


class _SteppingOn:
    def __init__(self, interrupts):
        self.i = interrupts

    def __enter__(self):
        self.i.stepping = True

    def __exit__(self, *exc):
        self.i.stepping = False


def main(args) -> int:
    from cosim.master import Master, make_run_id, resolve_fmus
    from cosim.results import write_results

    if args.list:
        from cosim.scenario import load_scenario, shipped_scenarios

        shipped = sorted(shipped_scenarios().items())
        width = max(len(name) for name, _ in shipped)
        for name, path in shipped:
            sc = load_scenario(path)
            print(
                f"{name:{width}s} {sc.stop_time:6g} s  {len(sc.components)} components  "
                f"{sc.description}"
            )
        return 0
    if args.step_timeout <= 0:
        raise ValueError(f"--step-timeout must be > 0 s, got {args.step_timeout}")
    if args.publish_every is not None and args.publish_every < 0:
        raise ValueError(f"--publish-every must be >= 0, got {args.publish_every}")
    sc = scenario_from_args(args)
    run_id = args.run_id or make_run_id(sc.name)
    from cosim.bus import check_key_chunk

    check_key_chunk(run_id, "--run-id")
    out_dir = args.out if args.out is not None else Path(sc.output) / run_id
    plots = sc.plots and not args.no_plots
    progress = not args.no_progress
    interrupts = _Interrupts()
    if threading_main():
        signal.signal(signal.SIGTERM, interrupts)
        signal.signal(signal.SIGINT, interrupts)
    if args.node_groups and (not args.distributed or args.no_spawn):
        raise ValueError("--node-groups needs --distributed (and the nodes started here)")
    if args.distributed:
        from cosim.node import parse_groups, run_distributed

        result = run_distributed(
            sc,
            run_id=run_id,
            spawn=not args.no_spawn,
            fmu_dir=args.fmu_dir,
            step_timeout=args.step_timeout,
            startup_timeout=args.startup_timeout,
            progress=progress,
            publish_every=args.publish_every,
            log_dir=out_dir / "nodes",
            stop_event=interrupts.stop,
            groups=parse_groups(args.node_groups) if args.node_groups else None,
        )
    else:
        paths = resolve_fmus(sc, args.fmu_dir)
        every = sc.bus.publish_every if args.publish_every is None else args.publish_every
        session = None
        if every:
            from cosim.bus import open_session
            from cosim.node import bus_config_for

            session = open_session(bus_config_for(sc))
        try:
            master = Master(
                sc,
                paths,
                run_id=run_id,
                session=session,
                step_timeout=args.step_timeout,
                progress=progress,
                publish_every=every,
                initial_inputs=args.initial_inputs,
                stop_event=interrupts.stop,
            )
            with _SteppingOn(interrupts):
                result = master.run(on_partial=lambda r: write_results(r, out_dir, plots=False))
        finally:
            if session is not None:
                session.close()
    write_results(result, out_dir, plots=plots)
    _report(result, out_dir)
    code = 130 if result.status == "interrupted" else (0 if result.ok else 1)
    return hard_exit(code)


def hard_exit(code: int) -> int:
    """End the process now that every result is written and every session closed.

    Skips the interpreter's finalisation, where the native zenoh runtime and the FMU libraries
    were seen to race (a rare heap-corruption abort after a complete run). Only in a
    command-line process (``cosim run``/``cosim node``), never in a library call.
    """
    import os

    if getattr(sys, "_cosim_no_hard_exit", False):
        return code
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def threading_main() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def _report(result, out_dir: Path) -> None:
    import json

    meta = json.loads((out_dir / "run.json").read_text())
    m = meta.get("metrics", {})
    stream = sys.stdout if result.ok else sys.stderr
    if not result.ok:
        print(f"cosim run: error: {result.error}", file=sys.stderr)
        print(f"cosim run: partial results ({result.steps_done} steps) in {out_dir}", file=stream)
    else:
        print(f"results: {out_dir}")
    keys = ("tracking_error_rms_m", "tracking_error_max_m", "max_tilt_deg",
            "electrical_energy_J", "real_time_factor")  # fmt: skip
    parts = [f"{k}={m[k]:.4g}" for k in keys if k in m]
    if parts:
        print("  " + "  ".join(parts), file=stream)
