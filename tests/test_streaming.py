"""Results streamed as the run goes (``cosim.results.ResultsStream``), in this process: the run
folder before the first step, the same bytes as an in-memory run, a failed write that stops the
run, the master's chunks bounded in wall time, and the report of the folder a killed run left.
The kills themselves (SIGKILL, a full disk) are in test_crash.py."""

from __future__ import annotations

import errno
import json
import os

import numpy as np
import pytest
from test_master_fixtures import fixture_fmus, loop_scenario  # noqa: F401

from cosim.cli import main as cosim_main
from cosim.results import (
    CSV_NAME,
    META_NAME,
    ResultsStream,
    RunRecord,
    load_run,
    run_status,
    write_csv,
    write_results,
)
from cosim.run import Master, run_local
from cosim.run.faults import STATUS_EXIT, ExitCode
from cosim.runfolder import format_rows


class SeenAtOpen:
    """A sink after the stream: what is on disk when the first step is about to begin."""

    def __init__(self, out):
        self.out, self.meta, self.csv = out, None, None

    def open(self, record):
        self.meta = json.loads((self.out / META_NAME).read_text())
        self.csv = (self.out / CSV_NAME).read_text()

    def rows(self, record, start, stop):
        pass

    def close(self, record):
        pass


def test_the_folder_exists_before_the_first_step_and_ends_byte_identical(fixture_fmus, tmp_path):  # noqa: F811
    sc = loop_scenario(fixture_fmus, tmp_path, stop=3.0, step=0.001)
    out = tmp_path / "streamed"
    seen = SeenAtOpen(out)
    rec = run_local(sc, sinks=[ResultsStream(out, flush_rows=100), seen])
    assert rec.ok, rec.error
    # before the first step: run.json says running, with the scenario and every parameter
    m = seen.meta
    assert m["status"] == "running" and m["scenario"] == "fixture_loop"
    assert m["components"]["integ"]["parameters"] == {"k": 0.5, "y0": 1.0}
    assert m["process"]["pid"] == os.getpid() and m["started"]
    assert m["flush"] == {"interval_s": 1.0, "rows": 100, "fsync_interval_s": 1.0}
    assert seen.csv == "time," + ",".join(rec.columns) + "\n" + format_rows(rec.data[:1]).decode()
    # at the end: the rest of the folder, results.csv as an in-memory run writes it
    write_results(rec, out, plots=False, csv=False)
    write_csv(tmp_path / "memory.csv", rec.columns, run_local(sc).rows)
    assert (out / CSV_NAME).read_bytes() == (tmp_path / "memory.csv").read_bytes()
    final = json.loads((out / META_NAME).read_text())
    assert final["status"] == "ok" and final["steps_done"] == sc.n_steps
    assert final["ended"] >= final["started"] == m["started"]
    assert final["metrics"]["simulated_time_s"] == pytest.approx(3.0)


def test_a_failed_write_stops_the_run_and_keeps_the_rows_written(fixture_fmus, tmp_path):  # noqa: F811
    sc = loop_scenario(fixture_fmus, tmp_path, stop=400.0, step=0.001, every=0)
    out = tmp_path / "full"
    stream = ResultsStream(out, flush_rows=200)
    batches = []

    def disk_fills_after_two_batches(block):  # header and row 0, then two batches
        if len(batches) == 3:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        batches.append(len(block))
        return format_rows(block)

    stream.stream.formatter = disk_fills_after_two_batches
    rec = run_local(sc, sinks=[stream])
    assert rec.status == "write-failed"
    assert STATUS_EXIT[rec.status] == ExitCode.WRITE == 6
    assert rec.error == f"cannot write {out / CSV_NAME}: No space left on device"
    assert rec.steps_done < sc.n_steps  # stopped, not run to the end
    rd = load_run(out)
    assert len(rd.rows) == stream.written == sum(batches) and rd.torn_lines == 0
    np.testing.assert_array_equal(rd.rows, rec.rows[: len(rd.rows)])


class FakeClockBackend:
    """Steps cost ``cost`` s of a fake clock; records the chunk sizes the master asks for."""

    mode = "fake"

    def __init__(self, sc, clock, cost):
        from cosim.run.wiring import Wiring

        self.w = Wiring.from_scenario(sc)
        self.completed, self.clock, self.cost, self.chunks = 0, clock, cost, []

    def start(self, initial_inputs="outputs"):
        return [0.0] * len(self.w.columns)

    def advance(self, k, n, h, out):
        self.chunks.append(n)
        self.clock[0] += n * self.cost
        out[:] = k
        self.completed += n

    def busy(self):
        return None

    def stats(self):
        return {}

    def close(self, failed=False):
        pass


@pytest.mark.parametrize(("cost", "every", "largest"), [
    (0.05, 0, 2),      # slow steps: a chunk of CHUNK_TIME = 0.1 s is two steps
    (1e-6, 0, 250),    # fast steps: CHUNK
    (1e-6, 20, 250),   # publishing every 20 steps cuts no chunk (batches come from the rows)
    (0.5, 0, 1),       # a step longer than CHUNK_TIME: one step per chunk
])  # fmt: skip
def test_chunks_are_bounded_in_rows_and_wall_time(
    fixture_fmus,  # noqa: F811
    tmp_path,
    monkeypatch,
    cost,
    every,
    largest,
):
    import cosim.run.master as master

    clock = [0.0]
    monkeypatch.setattr(master.time, "perf_counter", lambda: clock[0])
    sc = loop_scenario(fixture_fmus, tmp_path, stop=3.0, step=0.001)
    backend = FakeClockBackend(sc, clock, cost)
    m = Master(sc, backend, publish_every=every)
    m.publish_every = every  # no bus here: only the chunking is tested
    m._publishers = lambda data: []
    rec = m.run()
    assert rec.ok and sum(backend.chunks) == sc.n_steps
    assert max(backend.chunks) == largest
    # the lower side (the clock is the test's): chunks grow from one step by doubling and, once
    # at the largest, stay there but for the last
    first = backend.chunks.index(largest)
    assert first <= largest.bit_length(), backend.chunks
    assert all(c <= 2**i for i, c in enumerate(backend.chunks[:first])), backend.chunks
    assert backend.chunks[first:-1] == [largest] * (len(backend.chunks) - first - 1), backend.chunks


def _killed_run_folder(sc, out) -> RunRecord:
    """What a run killed after 1234 steps leaves: run.json "running", the rows up to there."""
    rec = run_local(sc)
    killed = RunRecord.for_scenario(sc, "killed", rec.columns)
    killed.data[:] = rec.data
    stream = ResultsStream(out)
    stream.open(killed)
    stream.rows(killed, 1, 1235)
    stream.stream.close()  # the rows reach the disk; run.json is never finished
    return rec


def test_report_of_a_killed_run_says_incomplete_and_ignores_a_torn_line(
    fixture_fmus,  # noqa: F811
    tmp_path,
    capsys,
):
    sc = loop_scenario(fixture_fmus, tmp_path, stop=3.0, step=0.001)
    out = tmp_path / "killed"
    rec = _killed_run_folder(sc, out)
    with open(out / CSV_NAME, "a") as f:
        f.write("1.2350000000000001,0.5")  # the row the kill cut
    run_json = (out / META_NAME).read_bytes()
    rd = load_run(out)
    assert rd.status == "running" and rd.torn_lines == 1 and len(rd.rows) == 1235
    np.testing.assert_array_equal(rd.rows, rec.rows[:1235])
    assert run_status(rd) == "incomplete (process ended at t = 1.234 s)"
    assert cosim_main(["report", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "status: **incomplete (process ended at t = 1.234 s)**" in printed
    assert "1 torn last line(s) (cut by the end of the process) ignored" in printed
    assert "rows: 1235" in printed
    assert (out / "trajectory.png").is_file() and (out / "tracking_error.png").is_file()
    assert (out / META_NAME).read_bytes() == run_json  # the record is left as the run wrote it
    assert (out / CSV_NAME).read_text().endswith("0.5")  # torn line kept, never rewritten


def test_two_runs_compare_even_when_one_was_killed(fixture_fmus, tmp_path, capsys):  # noqa: F811
    sc = loop_scenario(fixture_fmus, tmp_path, stop=3.0, step=0.001)
    _killed_run_folder(sc, tmp_path / "killed")
    rec = run_local(sc)
    write_results(rec, tmp_path / "whole", plots=False)
    assert cosim_main(["report", str(tmp_path / "killed"), str(tmp_path / "whole")]) == 1
    assert "rows differ: 1235 vs 3001 (comparing 1235)" in capsys.readouterr().out
