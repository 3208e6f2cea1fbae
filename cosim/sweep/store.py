"""The sweep folder, durable while the sweep runs: ``out/<sweep id>/``.

- ``sweep.json``: the spec (and the text it came from, so ``--resume`` rebuilds the same
  design), the cluster, the versions of Python, this package, Dask, pyarrow, numpy, scipy and
  FMPy, the status (``running`` → ``ok`` / ``failed`` / ``interrupted`` / ``terminated``) and
  the counts; written (atomically) before the first case and rewritten at every flush.
- ``cases.parquet/``: a Parquet dataset, one row per case (``case``, ``status``, ``error``,
  the parameters, the metrics, ``wall_time_s``, ``worker``), as part files
  ``part-<n>.parquet``, each written whole to a temporary name and renamed: a driver killed at
  any moment leaves complete parts only. ``pyarrow.parquet.read_table`` reads the folder;
  :func:`read_cases` also drops repeated case ids (a part rewritten by the final compaction)
  and sorts by case. :class:`CaseWriter` writes a part at most ``FLUSH_AFTER`` s after the
  oldest row it holds arrived (or every ``FLUSH_ROWS`` rows); at the end the parts are
  compacted into one.
- ``signals/case-<id>.parquet``: the kept signals of a case (time first), when asked.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

from cosim.runfolder import fsync_dir, now_iso, process_identity, write_json_atomic

META_NAME = "sweep.json"
CASES_NAME = "cases.parquet"
SIGNALS_NAME = "signals"
#: a part is written at most this long after its oldest row arrived [s]
FLUSH_AFTER = 0.75
#: ... or when this many rows wait
FLUSH_ROWS = 2000
#: columns that describe where and how long, not what (left out of comparisons of results)
RUN_COLUMNS = ("wall_time_s", "worker")
SWEEP_STATUSES = ("running", "ok", "failed", "interrupted", "terminated")


def versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": sys.version.split()[0]}
    for dist in ("cosim-smooth", "dask", "distributed", "pyarrow", "numpy", "scipy", "fmpy"):
        try:
            out[dist] = version(dist)
        except PackageNotFoundError:
            out[dist] = "not installed"
    return out


def arrow_schema(parameters, param_types: dict[str, str], metrics):
    """Columns of ``cases.parquet``: case, status, error, parameters, metrics, wall time,
    worker."""
    import pyarrow as pa

    kinds = {"float": pa.float64(), "int": pa.int64(), "bool": pa.bool_(), "str": pa.string()}
    fields = [pa.field("case", pa.int64()), pa.field("status", pa.string()),
              pa.field("error", pa.string())]  # fmt: skip
    fields += [pa.field(p.name, kinds[param_types[p.name]]) for p in parameters]
    fields += [pa.field(m, pa.float64()) for m in metrics]
    fields += [pa.field("wall_time_s", pa.float64()), pa.field("worker", pa.string())]
    return pa.schema(fields)


def param_type(values) -> str:
    if all(isinstance(v, bool) for v in values):
        return "bool"
    if all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return "int"
    if all(isinstance(v, str) for v in values):
        return "str"
    return "float"


class SweepFolder:
    """``out/<sweep id>/``: the metadata, the case table, the signals."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.cases_dir = self.path / CASES_NAME
        self.signals_dir = self.path / SIGNALS_NAME

    @property
    def meta_path(self) -> Path:
        return self.path / META_NAME

    def create(self, meta: dict) -> None:
        self.cases_dir.mkdir(parents=True, exist_ok=True)
        self.write_meta(meta)

    def read_meta(self) -> dict:
        try:
            return json.loads(self.meta_path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise ValueError(f"{self.path} is no sweep folder (no {META_NAME})") from None
        except (OSError, ValueError) as exc:
            raise ValueError(f"{self.meta_path}: unreadable ({exc})") from None

    def write_meta(self, meta: dict) -> None:
        write_json_atomic(self.meta_path, meta)

    def parts(self) -> list[Path]:
        if not self.cases_dir.is_dir():
            return []
        return sorted(p for p in self.cases_dir.iterdir()
                      if p.name.startswith("part-") and p.suffix == ".parquet")  # fmt: skip

    def write_part(self, table, name: str | None = None) -> Path:
        import pyarrow.parquet as pq

        if name is None:
            n = max((int(p.stem.split("-")[1]) for p in self.parts()
                     if p.stem.split("-")[1].isdigit()), default=-1) + 1  # fmt: skip
            name = f"part-{n:06d}.parquet"
        path = self.cases_dir / name
        tmp = self.cases_dir / f".{name}.{os.getpid()}.tmp"
        pq.write_table(table, tmp, compression="zstd")
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
        fsync_dir(self.cases_dir)
        return path

    def write_signals(self, case_id: int, signals: dict) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        self.signals_dir.mkdir(exist_ok=True)
        name = f"case-{case_id:06d}.parquet"
        tmp = self.signals_dir / f".{name}.tmp"
        pq.write_table(pa.table(signals), tmp, compression="zstd")
        os.replace(tmp, self.signals_dir / name)

    def done_cases(self) -> set[int]:
        table = read_cases(self.path)
        return set(table.column("case").to_pylist()) if table is not None else set()

    def compact(self, schema) -> None:
        """Every part into one (the rows sorted by case); the old parts removed after."""
        old = self.parts()
        if not old:
            return
        table = read_cases(self.path, schema)
        if len(old) == 1:
            import pyarrow.parquet as pq

            ids = pq.read_table(old[0], columns=["case"]).column("case").to_pylist()
            if ids == sorted(ids):
                return
        self.write_part(table, f"part-{int(old[-1].stem.split('-')[1]) + 1:06d}.parquet")
        for p in old:
            p.unlink()
        fsync_dir(self.cases_dir)


def read_cases(path: str | Path, schema=None):
    """The case table of a sweep folder (sorted by case, each case once), or None."""
    import pyarrow as pa
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    folder = SweepFolder(path)
    parts = folder.parts()
    if not parts:
        return None if schema is None else schema.empty_table()
    tables = [pq.read_table(p) for p in parts]
    table = pa.concat_tables(tables, promote_options="default")
    if schema is not None:
        table = table.select(schema.names).cast(schema)
    table = table.sort_by("case")
    ids = table.column("case").to_numpy()
    if len(ids) > 1:
        keep = [0] + [i for i in range(1, len(ids)) if ids[i] != ids[i - 1]]
        if len(keep) != len(ids):
            table = table.take(pa.array(keep))
    del pc
    return table


class CaseWriter:
    """Buffers finished rows and writes them as parts (see the module docstring); keeps the
    counts."""

    def __init__(self, folder: SweepFolder, schema, on_flush=None,
                 flush_after: float = FLUSH_AFTER, flush_rows: int = FLUSH_ROWS):  # fmt: skip
        self.folder, self.schema = folder, schema
        self.on_flush = on_flush
        self.flush_after, self.flush_rows = flush_after, flush_rows
        self.rows: list[dict] = []
        self.oldest = 0.0
        self.ok = 0
        self.failed = 0

    def add(self, row: dict) -> None:
        signals = row.pop("_signals", None)
        if signals is not None:
            self.folder.write_signals(row["case"], signals)
        if not self.rows:
            self.oldest = time.monotonic()
        self.rows.append(row)
        if row["status"] == "ok":
            self.ok += 1
        else:
            self.failed += 1
        if len(self.rows) >= self.flush_rows:
            self.flush()

    def tick(self) -> None:
        if self.rows and time.monotonic() - self.oldest >= self.flush_after:
            self.flush()

    def flush(self) -> None:
        if not self.rows:
            return
        import pyarrow as pa

        cols = {name: [r.get(name) for r in self.rows] for name in self.schema.names}
        self.folder.write_part(pa.table(cols, schema=self.schema))
        self.rows = []
        if self.on_flush:
            self.on_flush()


def new_meta(spec, sweep_id: str, n: int, design: str, cluster: dict, metrics, runner_info):
    from cosim.sweep.spec import n_cases

    return {
        "sweep_id": sweep_id,
        "name": spec.name,
        "description": spec.description,
        "status": "running",
        "error": "",
        "scenario": {"name": spec.scenario.name, "path": str(spec.scenario.path),
                     "stop_time": spec.scenario.stop_time, "step": spec.scenario.step},
        "spec": {
            "path": spec.path,
            "method": spec.method,
            "samples": spec.samples,
            "seed": spec.seed,
            "parameters": [{"name": p.name, "targets": [v if c.startswith("@") else f"{c}.{v}"
                                                       for c, v in p.targets],
                            "values": list(p.values) if p.values is not None else None,
                            "low": p.low, "high": p.high, "count": p.count, "log": p.log,
                            "integer": p.integer} for p in spec.parameters],
            "fixed": spec.fixed,
            "metrics": list(metrics),
            "signals": [f"{c}.{v}" for c, v in spec.signals],
            "every": spec.every,
            "limits": dict(spec.limits),
            "backend": spec.backend,
        },
        "source": spec.source,
        "design": design,
        "cases": n_cases(spec) if n is None else n,
        "counts": {"done": 0, "ok": 0, "failed": 0},
        "cluster": cluster,
        "runner": runner_info,
        "versions": versions(),
        "started": now_iso(),
        "ended": "",
        "process": process_identity(),
    }
