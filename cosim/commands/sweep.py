"""`cosim sweep SWEEP.toml | SCENARIO --vary ... | report DIR`: a scenario run over a design of
parameter values (grid, random, Latin hypercube, Sobol') on Dask, into out/sweeps/<sweep id>/
(sweep.json, cases.parquet, summary.md, plots).

A sweep file (see cosim/sweeps/*.toml and docs/sweep.md) or a scenario with --vary flags: each
'COMPONENT.PARAMETER=LOW:HIGH:COUNT' is a grid axis (several: the full grid); with --samples N
(--seed S) each 'COMPONENT.PARAMETER=LOW:HIGH' is drawn at random. Globs link parameters
('motor_*.R_e': one value for all four motors). The cases run on a local Dask cluster (one
worker process per core, one thread each, reachable only with this cluster's temporary TLS
credentials, on 127.0.0.1; --dashboard shows Dask's dashboard there), or on the cluster whose
scheduler is --scheduler (or COSIM_DASK_SCHEDULER): tls:// with --dask-security (tcp:// only
with --insecure: whoever reaches such a scheduler runs code as its workers' user); the workers
need this package installed, the FMUs travel through Dask (a worker plugin). Every finished
case is on disk within about 2 s; --resume DIR runs the cases a killed or interrupted sweep
left. `cosim sweep report DIR` redraws summary.md and the plots. Exit codes: 0 every case ok,
1 some case failed, 2 invalid input, 130 interrupted (SIGINT), 143 terminated (SIGTERM)."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from cosim.commands import about

SCHEDULER_ENV = "COSIM_DASK_SCHEDULER"


def register(subparsers, name: str = "sweep") -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        name,
        help="run a scenario over a grid or a random design of parameters (Dask)",
        description=about(__doc__),
        epilog=about(__doc__.split("\n\n", 1)[1]),
    )
    p.add_argument("target", nargs="?",
                   help="a sweep file (.toml with [sweep]), a shipped sweep name, a scenario "
                        "(with --vary), or 'report'")  # fmt: skip
    p.add_argument("folder", nargs="?", type=Path, help="with 'report': the sweep folder")
    p.add_argument("--list", action="store_true", help="list the shipped sweeps and exit")
    p.add_argument("--vary", action="append", default=[], metavar="C.P=LOW:HIGH:COUNT",
                   help="a swept parameter (repeatable; globs on the component)")  # fmt: skip
    p.add_argument("--samples", type=int, metavar="N", help="random design of N cases")
    p.add_argument("--seed", type=int, default=0, help="seed of the random design (0)")
    p.add_argument("--method", choices=("grid", "random", "lhs", "sobol"),
                   help="design of --vary (default grid, random with --samples)")  # fmt: skip
    p.add_argument("--set", action="append", default=[], metavar="C.P=VALUE",
                   help="a fixed parameter (repeatable, globs allowed)")  # fmt: skip
    p.add_argument("--metrics", nargs="+", metavar="NAME", help="metrics kept (default all)")
    p.add_argument("--signals", nargs="+", default=[], metavar="C.V",
                   help="signals kept per case (signals/case-<id>.parquet)")  # fmt: skip
    p.add_argument("--every", type=float, metavar="S", help="decimation of --signals (s)")
    p.add_argument("--stop-time", type=float, help="override the scenario's stop time, s")
    p.add_argument("--backend", choices=("native", "python"), default="native",
                   help="with --vary: how each case is stepped (default native)")  # fmt: skip
    p.add_argument("--workers", type=int, metavar="N",
                   help="local cluster of N worker processes (default: one per core; 1: in "
                        "this process, no cluster)")  # fmt: skip
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help=f"an existing Dask scheduler, e.g. tls://host:8786 (or ${SCHEDULER_ENV})")
    p.add_argument("--dask-security", metavar="FILE.yaml|CA,CERT[,KEY]",
                   help="the client's TLS credentials for a tls:// --scheduler: a Dask "
                        "configuration file (distributed.comm.tls.ca-file, .client.cert, "
                        ".client.key) or PEM files (default: Dask's configuration)")  # fmt: skip
    p.add_argument("--insecure", action="store_true",
                   help="accept a tcp:// --scheduler (unauthenticated: whoever reaches it runs "
                        "code as its workers' user and can forge results)")  # fmt: skip
    p.add_argument("--dashboard", action="store_true",
                   help="the local cluster's Dask dashboard, on 127.0.0.1 (default: off)")
    p.add_argument("--batch", type=int, metavar="N", help="cases per task (default: adaptive)")
    p.add_argument("--out", type=Path, help="sweep folder (default <output>/<sweep id>)")
    p.add_argument("--resume", type=Path, metavar="DIR", help="run the cases missing in DIR")
    p.add_argument("--fmu-dir", default=None, help="where FMUs of a kind are built")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress bar (there is none when stderr is not a terminal)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.set_defaults(func=main)
    return p


def _spec(args):
    from cosim.sweep.spec import load_sweep, shipped_sweeps, spec_from_flags

    target = args.target
    if target is None:
        raise ValueError("cosim sweep needs a sweep file, a scenario with --vary, or --resume DIR")
    shipped = shipped_sweeps()
    is_sweep_file = target in shipped or (target.endswith(".toml") and Path(target).is_file()
                                          and "[sweep" in Path(target).read_text("utf-8"))
    if is_sweep_file:
        if args.vary or args.samples is not None:
            raise ValueError("--vary and --samples are for a scenario; a sweep file has "
                             "[sweep.parameters]")
        spec = load_sweep(shipped.get(target, target))
        if args.stop_time is not None:
            from dataclasses import replace

            try:
                sc = spec.scenario.with_overrides(stop_time=args.stop_time)
            except ValueError as exc:
                raise ValueError(f"--stop-time: {exc}") from None
            spec = replace(spec, scenario=sc)
        if args.batch is not None:
            from dataclasses import replace

            spec = replace(spec, batch=args.batch)
        return spec
    if not args.vary and not Path(target).exists():
        _unknown_target(target, shipped)
    return spec_from_flags(target, args.vary, samples=args.samples, seed=args.seed,
                           method=args.method, stop_time=args.stop_time, settings=args.set,
                           backend=args.backend, metrics=args.metrics, signals=args.signals,
                           every=args.every, batch=args.batch)  # fmt: skip


def _unknown_target(target: str, sweeps: dict) -> None:
    """A name that is neither a shipped sweep nor a shipped scenario (nor a file): one line
    naming the closest shipped names and every shipped sweep."""
    import difflib

    from cosim.spec.scenario import shipped_scenarios

    scenarios = shipped_scenarios()
    if target in scenarios:
        return  # a scenario without --vary: spec_from_flags says what it needs
    close = difflib.get_close_matches(target, [*sweeps, *scenarios], n=3)
    hint = f"did you mean {' or '.join(close)}? " if close else ""
    raise ValueError(f"unknown sweep {target!r}: {hint}shipped sweeps: {', '.join(sorted(sweeps))}"
                     " (cosim sweep --list); or a scenario with --vary")  # fmt: skip


def list_sweeps() -> int:
    """The shipped sweeps: name, design, cases, scenario and description, one line each."""
    from cosim.sweep.spec import load_sweep, n_cases, shipped_sweeps

    shipped = sorted(shipped_sweeps().items())
    width = max((len(name) for name, _ in shipped), default=0)
    for name, path in shipped:
        spec = load_sweep(path)
        print(f"{name:{width}s} {spec.method:6s} {n_cases(spec):5d} cases  "
              f"{spec.description}")  # fmt: skip
    return 0


def main(args) -> int:
    if args.list:
        return list_sweeps()
    from cosim._extras import need

    need("pyarrow", "sweep")  # the sweep's store (cases.parquet)
    from cosim.sweep.driver import exit_code, report_line, run_sweep

    if args.target == "report":
        from cosim.sweep.report import write_report

        if args.folder is None:
            raise ValueError("cosim sweep report needs the sweep folder: cosim sweep report DIR")
        files = write_report(args.folder, plots=not args.no_plots)
        print(f"cosim sweep report: {len(files)} file(s) in {args.folder}")
        return 0
    if args.folder is not None:
        raise ValueError(f"unexpected argument {str(args.folder)!r}")
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers must be an integer >= 1, got {args.workers}")
    if args.samples is not None and args.samples < 1:
        raise ValueError(f"--samples must be an integer >= 1, got {args.samples}")
    scheduler = args.scheduler or os.environ.get(SCHEDULER_ENV) or None
    if scheduler and args.workers is not None:
        raise ValueError("--workers starts a local cluster; it cannot be combined with "
                         f"--scheduler / ${SCHEDULER_ENV}")
    if args.dask_security is not None:
        from cosim.sweep.security import load

        args.dask_security = load(args.dask_security)
    if args.dashboard and not scheduler and args.workers != 1:
        import importlib.util

        if importlib.util.find_spec("bokeh") is None:
            print("cosim sweep: warning: bokeh is not installed: the dashboard shows Dask's "
                  "info and JSON pages only (pip install bokeh for the plots)", file=sys.stderr)
    result = _run(args, scheduler, run_sweep)
    line = report_line(result)
    print(line, file=sys.stdout if result.status in ("ok", "failed") else sys.stderr)
    return exit_code(result.status)


def _run(args, scheduler, run_sweep):
    from cosim.commands.run import progress_wanted  # a bar only on a terminal

    if args.resume is not None:
        if args.target is not None or args.vary:
            raise ValueError("--resume DIR takes the sweep from DIR/sweep.json: no sweep file, "
                             "scenario or --vary")
        return run_sweep(resume=args.resume, workers=args.workers, scheduler=scheduler,
                         fmu_dir=args.fmu_dir, progress=progress_wanted(args.no_progress),
                         plots=not args.no_plots, **_cluster(args))  # fmt: skip
    else:
        spec = _spec(args)
        result = run_sweep(spec, out=args.out, workers=args.workers, scheduler=scheduler,
                           fmu_dir=args.fmu_dir, progress=progress_wanted(args.no_progress),
                           plots=not args.no_plots, **_cluster(args))  # fmt: skip
    return result


def _cluster(args) -> dict:
    return {"security": args.dask_security, "insecure": args.insecure,
            "dashboard": args.dashboard}  # fmt: skip
