"""Build the report: resolve the sections and what they need, run every crane case in one batch,
compute, render, write ``report.md``, ``report.html``, the PNG figures and CSV tables.

A section that fails is named in the report with its error; the others are still written, and
:func:`build` reports the failure (``cosim paper`` then exits with code 1).
"""

from __future__ import annotations

import importlib
import json
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

from cosim.crane_table import run_cases

from . import SECTIONS
from .context import Context, CraneSetup, merge_cases
from .document import Heading, Section, Text, html, markdown

TITLE = "The paper, regenerated: smooth, feasible, time-optimal trajectories"


@dataclass
class BuildResult:
    out: Path
    sections: list[str]
    files: list[str]
    failures: dict[str, str] = field(default_factory=dict)
    #: wall time per stage [s] (also written to timings.json, never into the report)
    timings: dict[str, float] = field(default_factory=dict)
    crane_runs: int = 0
    crane_samples: int = 0
    #: the runs of the sections' ``jobs`` (the disturbance flights)
    flights: int = 0


def module(name: str):
    return importlib.import_module(SECTIONS[name])


def resolve(only) -> tuple[list[str], list[str]]:
    """(selected sections, every section to compute), both in report order."""
    names = list(SECTIONS)
    selected = names if not only else list(dict.fromkeys(only))
    unknown = [n for n in selected if n not in SECTIONS]
    if unknown:
        raise ValueError(f"--only: unknown section {unknown[0]!r}; accepted: {', '.join(names)}")
    needed: set[str] = set()
    todo = list(selected)
    while todo:
        name = todo.pop()
        if name not in needed:
            needed.add(name)
            todo += list(getattr(module(name), "NEEDS", ()))
    return [n for n in names if n in selected], [n for n in names if n in needed]


def prepare(
    out,
    names,
    *,
    setup: CraneSetup | None = None,
    workers: int | None = None,
    progress=None,
    expect=None,
    timings: dict[str, float] | None = None,
    failures: dict[str, str] | None = None,
    run: bool = True,
    hil=None,
    disturbances=None,
) -> Context:
    """The context of a run for the sections ``names`` (and what they need): every crane case
    they ask for run in one batch, then every case of the sections' ``jobs(ctx)`` (a runner
    and its cases, e.g. the disturbance flights) in one batch per section, ready for
    ``ctx.data(name)``. ``expect(n)`` is told the number of runs before they start,
    ``progress()`` once per finished run. ``run=False`` only lists the runs (``ctx.cases``,
    ``ctx.job_cases``). ``hil``: a ``flightstack hil`` folder for the PX4 section;
    ``disturbances``: what the disturbance section flies (a
    ``cosim.paper.disturbances.DisturbanceSetup``, None: all of it). ``workers``: processes
    for both kinds of runs (None: one per core when there are several runs)."""
    _, needed = resolve(names)
    timings = {} if timings is None else timings
    failures = {} if failures is None else failures

    def compute(ctx: Context, name: str):
        start = time.perf_counter()
        try:
            return module(name).compute(ctx)
        finally:
            key = f"compute {name}"
            timings[key] = timings.get(key, 0.0) + time.perf_counter() - start

    ctx = Context(Path(out), setup or CraneSetup(), compute, hil, disturbances)
    case_lists = {}
    for name in needed:
        get = getattr(module(name), "cases", None)
        get_jobs = getattr(module(name), "jobs", None)
        try:
            case_lists[name] = list(get(ctx)) if get else []
            if get_jobs:
                runner, jobs = get_jobs(ctx)
                ctx.job_cases[name] = (runner, list(jobs))
        except Exception as exc:  # noqa: BLE001 - reported in the report, the rest goes on
            failures[name] = _describe(exc)
            case_lists[name] = []
    cases = merge_cases(c for name in needed for c in case_lists[name])
    ctx.cases = cases
    if expect:
        expect(len(cases) + sum(len(j) for _, j in ctx.job_cases.values()))
    if cases and run:
        start = time.perf_counter()
        results = run_cases(cases, workers=workers, progress=progress)
        timings["crane runs"] = time.perf_counter() - start
        ctx.results = {r.key: r for r in results}
    for name, (runner, jobs) in ctx.job_cases.items() if run else ():
        from cosim.sweep.engine import default_workers, execute

        start = time.perf_counter()
        # a section's JOB_WORKERS: its runs' processes unless --workers says (None: one per core)
        n = workers if workers is not None else getattr(module(name), "JOB_WORKERS", None)
        n = n if n is not None else min(default_workers(), max(1, len(jobs)))
        ctx.jobs[name] = execute(runner, jobs, workers=n, progress=progress)
        timings[f"runs {name}"] = time.perf_counter() - start
    return ctx


def build(
    out,
    only=None,
    *,
    setup: CraneSetup | None = None,
    workers: int | None = None,
    progress: bool = True,
    hil=None,
    disturbances=None,
) -> BuildResult:
    """Write the report for the sections ``only`` (default all) into ``out``; ``hil``: a
    ``flightstack hil`` folder for the PX4 section (None: the section says it was not run);
    ``disturbances``: what the disturbance section flies (None: all of it)."""
    from tqdm import tqdm

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    selected, needed = resolve(only)
    setup = setup or CraneSetup()
    timings: dict[str, float] = {}
    failures: dict[str, str] = {}
    start_all = time.perf_counter()
    tqdm.monitor_interval = 0  # no monitor thread
    with tqdm(desc="cosim paper", unit="step", disable=not progress, leave=False) as bar:
        bar.set_description("crane runs and flights")

        def expect(n: int) -> None:
            bar.total = n + len(needed) + len(selected)
            bar.refresh()

        ctx = prepare(out, selected, setup=setup, workers=workers, progress=bar.update,
                      expect=expect, timings=timings, failures=failures, hil=hil,
                      disturbances=disturbances)  # fmt: skip
        for name in needed:
            bar.set_description(f"compute {name}")
            if name not in failures:
                try:
                    ctx.data(name)
                except Exception as exc:  # noqa: BLE001
                    failures[name] = _describe(exc)
            bar.update()
        sections: list[Section] = []
        for name in selected:
            bar.set_description(f"render {name}")
            mod = module(name)
            section = Section(name, mod.TITLE)
            start = time.perf_counter()
            if name not in failures:
                try:
                    section.blocks = [Heading(mod.TITLE, 2, name)] + list(
                        mod.render(ctx, ctx.data(name))
                    )
                except Exception as exc:  # noqa: BLE001
                    failures[name] = _describe(exc)
            if name in failures:
                section.blocks = [
                    Heading(mod.TITLE, 2, name),
                    Text(f"**This section failed:** `{failures[name]}`"),
                ]
            timings[f"render {name}"] = time.perf_counter() - start
            sections.append(section)
            bar.update()
    intro = _intro(setup, selected)
    (out / "report.md").write_text(markdown(TITLE, intro, sections), encoding="utf-8")
    (out / "report.html").write_text(html(TITLE, intro, sections), encoding="utf-8")
    timings["total"] = time.perf_counter() - start_all
    (out / "timings.json").write_text(json.dumps(timings, indent=1) + "\n", encoding="utf-8")
    files = sorted(p.name for p in out.iterdir() if p.is_file())
    cases = ctx.cases
    return BuildResult(out, selected, files, failures, timings, len(cases),
                       sum(c.samples for c in cases),
                       sum(len(j) for _, j in ctx.job_cases.values()))  # fmt: skip


def _describe(exc: BaseException) -> str:
    root = exc
    while root.__cause__ is not None:  # where the original error was raised
        root = root.__cause__
    frame = traceback.extract_tb(root.__traceback__)[-1] if root.__traceback__ else None
    where = f" ({Path(frame.filename).name}:{frame.lineno})" if frame else ""
    return f"{type(exc).__name__}: {exc}{where}"


def _intro(setup: CraneSetup, selected: list[str]) -> list:
    links = ", ".join(f"[{module(n).TITLE}](#{n})" for n in selected)
    return [
        Text(
            "Every figure and table of the paper, regenerated from this project's planner "
            "(`cosim/trajectory`), physics models (`cosim/models`) and FMUs, beside the paper's "
            "own numbers, and each of its claims checked against them. The same command writes "
            "the same numbers on every run (no randomness); `docs/paper.md` explains how to read "
            "it. Units are SI throughout (angles in rad)."
        ),
        Text(f"Crane set-up assumed for section 7: {setup.describe()}."),
        Text(f"Sections: {links}."),
    ]
