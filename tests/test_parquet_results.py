"""`cosim run --format parquet`: the folder results.parquet, one Parquet file (one row group) per
flush, float64 columns named as the CSV's (time first), every file whole once it appears, so a
reader reads a run while it goes and after a kill; `cosim report` reads it and compares it with
a CSV run; the same rows as the CSV, bit for bit."""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys

import numpy as np
import pyarrow.parquet as pq
import pytest
from conftest import wait_for
from test_master_fixtures import fixture_fmus, loop_scenario  # noqa: F401

from cosim.bus import free_port
from cosim.results import PARQUET_NAME, load_run
from cosim.runfolder import (
    ParquetStream,
    WriteFailure,
    part_name,
    read_parts,
)

HEADER = "time,a.x,b.y"


def _rows(start: int, n: int) -> np.ndarray:
    k = np.arange(start, start + n, dtype=np.float64)
    return np.column_stack([k * 1e-3, np.sin(k) / 3.0, np.exp(-k / 7.0)])


def test_one_file_and_row_group_per_batch_readable_while_the_stream_goes(tmp_path):
    folder = tmp_path / PARQUET_NAME
    s = ParquetStream(folder, flush_interval=3600.0, flush_rows=4, fsync=False)
    s.open(HEADER, _rows(0, 1))
    rows, torn, header = read_parts(folder)  # before any step: the schema and row 0
    assert header == HEADER.split(",") and torn == 0
    np.testing.assert_array_equal(rows, _rows(0, 1))
    s.hand(_rows(1, 4))
    wait_for(lambda: s.written == 5, 30, "the first batch written")
    rows, torn, _ = read_parts(folder)  # the stream is still open
    np.testing.assert_array_equal(rows, _rows(0, 5))
    s.hand(_rows(5, 4))
    s.close(_rows(9, 2))
    assert s.failure is None
    rows, torn, header = read_parts(folder)
    np.testing.assert_array_equal(rows, _rows(0, 11))  # bit for bit
    files = sorted(folder.iterdir())
    assert [f.name for f in files] == [part_name(i) for i in range(len(files))]
    sizes = []
    for f in files:
        meta = pq.ParquetFile(f).metadata
        assert meta.num_row_groups == 1
        sizes.append(meta.num_rows)
        schema = pq.read_schema(f)
        assert schema.names == HEADER.split(",")
        assert {str(t) for t in schema.types} == {"double"}
    assert sizes[0] == 1 and sum(sizes) == 11 and sizes[1] == 4


def test_a_killed_writer_leaves_every_whole_file_readable(tmp_path):
    folder = tmp_path / PARQUET_NAME
    s = ParquetStream(folder, flush_interval=3600.0, flush_rows=3, fsync=False)
    s.open(HEADER, _rows(0, 1))
    s.hand(_rows(1, 3))
    s.close()
    (folder / f".{part_name(2)}.tmp").write_bytes(b"PAR1 half a file")  # the writer's last
    rows, torn, _ = read_parts(folder)
    assert torn == 1
    np.testing.assert_array_equal(rows, _rows(0, 4))
    (folder / part_name(2)).write_bytes(b"not parquet")  # renamed, never reached the disk
    rows, torn, _ = read_parts(folder)
    assert torn == 1 and len(rows) == 4
    (folder / part_name(3)).write_bytes(b"not parquet")  # now a bad file before the last
    with pytest.raises(ValueError, match=rf"{part_name(2)}: unreadable Parquet file"):
        read_parts(folder)
    (folder / part_name(2)).unlink()
    with pytest.raises(ValueError, match=rf"{part_name(2)}: missing"):
        read_parts(folder)


def test_a_reused_folder_starts_empty(tmp_path):
    folder = tmp_path / PARQUET_NAME
    for n in (9, 2):
        s = ParquetStream(folder, flush_interval=3600.0, flush_rows=2, fsync=False)
        s.open(HEADER, _rows(0, 1))
        s.close(_rows(1, n))
    rows, torn, _ = read_parts(folder)
    np.testing.assert_array_equal(rows, _rows(0, 3))


def test_a_failed_write_is_one_failure_and_leaves_no_partial_file(tmp_path):
    folder = tmp_path / PARQUET_NAME
    s = ParquetStream(folder, flush_interval=3600.0, flush_rows=2, fsync=False)
    real = s.formatter
    calls = []

    def disk_full_on_the_third(rows):
        calls.append(len(rows))
        if len(calls) == 3:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(rows)

    s.formatter = disk_full_on_the_third
    s.open(HEADER, _rows(0, 1))
    s.hand(_rows(1, 2))
    wait_for(lambda: s.written == 3, 30, "the first batch written")
    s.hand(_rows(3, 2))
    wait_for(lambda: s.failure is not None, 30, "the failed write")
    with pytest.raises(WriteFailure, match="No space left on device"):
        s.hand(_rows(5, 2))
    s.close()
    assert not list(folder.glob(".part-*"))
    rows, torn, _ = read_parts(folder)
    assert torn == 0
    np.testing.assert_array_equal(rows, _rows(0, 3))


def _cosim(*args) -> list[str]:
    return [sys.executable, "-m", "cosim.cli", *args]


def _env() -> dict[str, str]:
    return dict(os.environ, COSIM_ZENOH_MODE="peer", COSIM_ZENOH_CONNECT="",
                COSIM_ZENOH_LISTEN=f"tcp/127.0.0.1:{free_port()}")  # fmt: skip


@pytest.mark.parametrize("distributed", [False, True])
def test_cosim_run_parquet_is_the_csv_run_bit_for_bit(fixture_fmus, tmp_path, distributed):  # noqa: F811
    sc = loop_scenario(fixture_fmus, tmp_path, stop=2.5)
    extra = ["--distributed"] if distributed else []
    outs = {}
    for fmt in ("csv", "parquet"):
        outs[fmt] = tmp_path / fmt
        run = subprocess.run(_cosim("run", str(sc.path), "--format", fmt, "--out", str(outs[fmt]),
                                    "--no-progress", "--no-plots", *extra),
                             env=_env(), capture_output=True, text=True, timeout=300)  # fmt: skip
        assert run.returncode == 0, run.stderr
    assert not (outs["parquet"] / "results.csv").exists()
    assert json.loads((outs["parquet"] / "run.json").read_text())["results"] == PARQUET_NAME
    a, b = load_run(outs["csv"]), load_run(outs["parquet"])
    assert a.columns == b.columns and a.status == b.status == "ok"
    np.testing.assert_array_equal(a.rows, b.rows)
    assert len(list((outs["parquet"] / PARQUET_NAME).iterdir())) >= 2
    compare = subprocess.run(_cosim("report", str(outs["parquet"]), str(outs["csv"])),
                             capture_output=True, text=True, timeout=300)  # fmt: skip
    assert compare.returncode == 0 and "identical (bitwise)" in compare.stdout, compare.stdout
    report = subprocess.run(_cosim("report", str(outs["parquet"]), "--no-plots"),
                            capture_output=True, text=True, timeout=300)  # fmt: skip
    assert report.returncode == 0 and "status: **ok**" in report.stdout, report.stderr


def test_a_parquet_run_is_read_while_it_goes_and_after_an_interrupt(fixture_fmus, tmp_path):  # noqa: F811
    sc = loop_scenario(fixture_fmus, tmp_path, stop=1000.0, step=0.001)
    out, ready = tmp_path / "run", tmp_path / "stepping"
    proc = subprocess.Popen(_cosim("run", str(sc.path), "--format", "parquet", "--out", str(out),
                                   "--no-progress", "--no-plots", "--publish-every", "0",
                                   "--ready-file", str(ready)),
                            env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)  # fmt: skip
    folder = out / PARQUET_NAME
    try:
        wait_for(lambda: ready.exists() or proc.poll() is not None, 180, "the first step")
        assert proc.poll() is None, proc.stderr.read()
        wait_for(lambda: len(list(folder.glob("part-*"))) >= 4, 300, "three flushes on disk")
        live = load_run(out)  # while it runs: the files complete so far
        assert live.status == "running" and len(live.rows) >= 1 + 3 * 1000 - 1000
        np.testing.assert_array_equal(live.rows[:, 0], np.arange(len(live.rows)) * sc.step)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, err
    done = load_run(out)
    assert done.status == "interrupted" and len(done.rows) >= len(live.rows)
    np.testing.assert_array_equal(done.rows[: len(live.rows)], live.rows)
