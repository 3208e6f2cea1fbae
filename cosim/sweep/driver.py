"""A scenario sweep from spec to folder: check, design, run on the executor, write as the
cases finish, summarise (``cosim sweep`` is this module plus its flags).

Order of events: every check (``cosim.sweep.runner.prepare``: the FMUs, the parameters, the
design's extreme values) → the folder with ``sweep.json`` (status ``running``) and an empty
``cases.parquet/`` → the cluster → the cases, rows written in parts as they come back (at most
``FLUSH_AFTER`` s behind; ``sweep.json``'s counts with every part) → the status, the compacted
table, ``summary.md`` and the plots. ``--resume DIR`` rebuilds the spec from ``sweep.json``,
checks that the design is the same (its digest), and runs the cases that have no row yet.

SIGINT (Ctrl-C) or SIGTERM: the futures are cancelled, the cluster closed, the rows received so
far written, the status ``interrupted`` / ``terminated``; the command exits 130 / 143.
"""

from __future__ import annotations

import signal
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from cosim.sweep import design as designs
from cosim.sweep.engine import ClusterLost, Executor
from cosim.sweep.spec import COMMAND_LINE, SweepSpec, parse_sweep
from cosim.sweep.store import CaseWriter, SweepFolder, arrow_schema, new_meta, param_type


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the driver waits (like SIGINT's KeyboardInterrupt)."""


@dataclass
class SweepResult:
    folder: Path
    status: str
    cases: int
    ok: int
    failed: int
    ran: int  # cases run by this call (fewer than ``cases`` after a resume)
    #: wall time [s]: ``cluster`` (starting or joining it), ``cases`` (from the first case
    #: submitted to the last row received)
    timings: dict | None = None
    #: why the cluster was lost (``ClusterLost``: its scheduler or every worker gone), or ""
    lost: str = ""


def spec_from_meta(meta: dict) -> SweepSpec:
    """The spec of a sweep folder, rebuilt from the text it was made from."""
    source = meta.get("source") or {}
    text = source.get("text")
    if not text:
        raise ValueError("sweep.json has no source text: the sweep cannot be resumed")
    if source.get("kind") == "file":
        spec = parse_sweep(text, source.get("path", "<sweep>"))
    else:
        from dataclasses import replace

        spec = parse_sweep(text, COMMAND_LINE)
        spec = replace(spec, name=meta.get("name", spec.name), path=COMMAND_LINE,
                       source=source, locator=None)  # fmt: skip
    return spec


def run_sweep(
    spec: SweepSpec | None = None,
    *,
    out: str | Path | None = None,
    resume: str | Path | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    fmu_dir: str | Path | None = None,
    progress: bool = True,
    plots: bool = True,
    sweep_id: str | None = None,
    on_start=None,
    security=None,
    insecure: bool = False,
    dashboard: bool = False,
) -> SweepResult:
    """Run ``spec`` into ``out`` (default ``<spec.output>/<sweep id>``), or resume the sweep
    folder ``resume``. ``on_start(folder)`` is called once ``sweep.json`` exists.
    ``security``, ``insecure``, ``dashboard``: as ``cosim.sweep.engine.Executor`` (the
    scheduler's address is checked before anything is written)."""
    from cosim.run.master import make_run_id

    # a refused scheduler address or bad credentials: one line, before the FMUs are checked
    ex = Executor(workers, scheduler, None, security=security, insecure=insecure,
                  dashboard=dashboard)  # fmt: skip

    if resume is not None:
        folder = SweepFolder(resume)
        meta = folder.read_meta()
        spec = spec_from_meta(meta)
    elif spec is None:
        raise ValueError("run_sweep needs a spec or a folder to resume")
    values = designs.cases(spec)
    digest = designs.design_hash(spec, values)
    from cosim.sweep.runner import prepare

    runner = prepare(spec, fmu_dir, values)
    types = {p.name: param_type([case[j] for case in values])
             for j, p in enumerate(spec.parameters)}  # fmt: skip
    schema = arrow_schema(spec.parameters, types, runner.metrics)
    if resume is not None:
        if meta.get("design") != digest:
            raise ValueError(f"{folder.meta_path}: the design changed since the sweep started "
                             f"(digest {meta.get('design')} then, {digest} now): the scenario "
                             "or the sweep file was edited; start a new sweep")  # fmt: skip
        done = folder.done_cases()
        meta.update(status="running", error="", ended="")
    else:
        sweep_id = sweep_id or make_run_id(spec.name)
        folder = SweepFolder(Path(out) if out is not None else spec.output / sweep_id)
        if folder.meta_path.exists():
            raise ValueError(f"{folder.path} holds a sweep already (resume it with --resume)")
        meta = new_meta(spec, folder.path.name, len(values), digest, {}, runner.metrics,
                        {"backend": spec.backend, "signals": list(runner.signals),
                         "signal_stride": runner.stride, "units": runner.units,
                         "fmus": {c: d for c, (d, _) in runner.fmus.items()}})  # fmt: skip
        done = set()
    todo = [i for i in range(len(values)) if i not in done]
    ex.batch = spec.batch
    meta["cluster"] = {"kind": "in-process" if ex.inline else ("scheduler" if scheduler else
                                                               "local"),
                       "workers": ex.workers, "address": scheduler or "",
                       "security": ex.security.description if ex.security else ""}  # fmt: skip
    folder.create(meta)
    if on_start:
        on_start(folder.path)
    counts = {"ok": 0, "failed": 0}
    if done:
        from cosim.sweep.store import read_cases

        table = read_cases(folder.path)
        statuses = table.column("status").to_pylist()
        counts = {"ok": statuses.count("ok"), "failed": len(statuses) - statuses.count("ok")}

    def update_counts() -> None:
        ok, failed = counts["ok"] + writer.ok, counts["failed"] + writer.failed
        meta["counts"] = {"done": ok + failed, "ok": ok, "failed": failed}
        folder.write_meta(meta)

    writer = CaseWriter(folder, schema, on_flush=update_counts)
    bar = _bar(len(values), len(done), counts["failed"], spec.name) if progress else None

    def received(items) -> None:
        for _, row, _, worker in items:
            row["worker"] = worker
            writer.add(row)
        if bar is not None:
            bar.update(len(items))
            bar.set_postfix(failed=counts["failed"] + writer.failed, refresh=False)

    status, error, lost = "running", "", ""
    previous = _install_sigterm()
    timings = {}
    try:
        t0 = time.perf_counter()
        with ex:
            t1 = time.perf_counter()
            timings["cluster"] = t1 - t0
            meta["cluster"] = ex.info.as_dict()
            folder.write_meta(meta)
            if ex.info.dashboard:
                print(f"cosim sweep: Dask dashboard at {ex.info.dashboard} (this machine only)",
                      file=sys.stderr, flush=True)  # fmt: skip
            ex.map(runner, [(i, values[i]) for i in todo], received, indices=todo,
                   tick=writer.tick)  # fmt: skip
            timings["cases"] = time.perf_counter() - t1
    except ClusterLost as exc:  # the rows so far are kept; --resume runs the others
        status, error = "failed", str(exc)
        lost = error
    except Terminated:
        status, error = "terminated", "terminated (SIGTERM)"
    except KeyboardInterrupt:
        status, error = "interrupted", "interrupted (SIGINT)"
    finally:
        _restore_sigterm(previous)
        if bar is not None:
            bar.close()
        writer.flush()
    ok, failed = counts["ok"] + writer.ok, counts["failed"] + writer.failed
    if status == "running":
        status = "ok" if failed == 0 and ok + failed == len(values) else "failed"
        if failed:
            error = f"{failed} of {len(values)} cases failed"
    from cosim.runfolder import now_iso

    meta.update(status=status, error=error, ended=now_iso(),
                counts={"done": ok + failed, "ok": ok, "failed": failed})  # fmt: skip
    folder.write_meta(meta)
    if status in ("ok", "failed"):
        folder.compact(schema)
        from cosim.sweep.report import write_report

        write_report(folder.path, plots=plots)
    return SweepResult(folder.path, status, len(values), ok, failed, len(todo), timings, lost)


def _bar(total: int, initial: int, failed: int, name: str):
    from tqdm import tqdm

    bar = tqdm(total=total, initial=initial, unit="case", desc=f"sweep {name}", leave=True,
               dynamic_ncols=True)  # fmt: skip
    bar.set_postfix(failed=failed)
    return bar


def _install_sigterm():
    if threading.current_thread() is not threading.main_thread():
        return None

    def handler(signum, frame):
        raise Terminated()

    return signal.signal(signal.SIGTERM, handler)


def _restore_sigterm(previous) -> None:
    if previous is not None and threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, previous)


def exit_code(status: str) -> int:
    return {"ok": 0, "failed": 1, "interrupted": 130, "terminated": 143}.get(status, 1)


def report_line(result: SweepResult) -> str:
    lost = f"{result.lost}; " if result.lost else ""
    return (f"sweep {result.status}: {lost}{result.ok} ok, {result.failed} failed of "
            f"{result.cases} cases ({result.ran} run now) -> {result.folder}")  # fmt: skip


__all__ = ["SweepResult", "exit_code", "report_line", "run_sweep", "spec_from_meta"]
