"""The run folder's pieces (``cosim.runfolder``): the ``%.17g`` row formatter (C and Python,
the same bytes as ``np.savetxt``), the streaming writer's flush rules and its bound, write
failures, the torn-line-tolerant reader, and who is still writing a record."""

from __future__ import annotations

import errno
import io
import os
import shutil
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import data_lines, quiet_until, require, unavailable, wait_for

from cosim import runfolder
from cosim.runfolder import (
    RowStream,
    WriteFailure,
    format_rows,
    format_rows_python,
    process_identity,
    read_rows,
    write_json_atomic,
    writer_alive,
)


def awkward_doubles(n: int, cols: int, seed: int = 7) -> np.ndarray:
    """Random bit patterns (every exponent, subnormals, NaNs with either sign, infinities),
    dyadic fractions (exact decimal expansions: rounding ties at the 17th digit), integers
    around 2^53, powers of ten and their neighbours (where the exponent estimate is off by
    one), round decimals, and plain numbers from 1e-12 to 1e40 (both sides of the C fast
    path's range, 1e-6 .. 2^127)."""
    rng = np.random.default_rng(seed)
    bits = rng.integers(0, 2**64, size=n, dtype=np.uint64).view(np.float64)
    dyadic = rng.integers(1, 2**62, size=n).astype(np.float64) / 2.0 ** rng.integers(0, 90, n)
    near53 = 2.0**53 + rng.integers(-1000, 1000, size=n)
    p10 = 10.0 ** rng.integers(-12, 40, n)
    tens = np.concatenate([p10, np.nextafter(p10, 0), np.nextafter(p10, np.inf)])
    decimals = rng.integers(1, 10**6, n) * 10.0 ** rng.integers(-12, 30, n)
    plain = rng.normal(0, 10.0 ** rng.integers(-12, 40, n))
    special = [0.0, -0.0, np.nan, -np.nan, np.inf, -np.inf, 5e-324, -5e-324, 1e16, 1e17, 0.1,
               2.2250738585072014e-308, 1.7976931348623157e308, 1 / 3, 1e-5, 1e-4]  # fmt: skip
    values = np.concatenate([special, bits, dyadic, near53, tens, decimals, plain])
    return values[: len(values) // cols * cols].reshape(-1, cols)


def test_the_c_formatter_is_built():
    """``pip install`` builds ``cosim._rowformat``; without it the streamed runs fall back to
    the Python formatter, which holds the interpreter lock (benchmarks/stream_overhead.py)."""
    assert runfolder.FORMATTER == "c"


def test_c_and_python_formatters_write_the_same_bytes_as_percent_17g():
    values = awkward_doubles(60_000, 6)
    c = bytes(format_rows(values))
    assert c == format_rows_python(values)
    line = values[0]
    assert c.split(b"\n")[0] == ",".join(f"{v:.17g}" for v in line).encode()
    assert b"-nan" not in c  # Python writes a NaN without its sign
    # every value reads back exactly (NaN as NaN)
    back = np.loadtxt(io.BytesIO(c), delimiter=",", ndmin=2)
    np.testing.assert_array_equal(back, values)


def test_rows_are_np_savetxt_bytes(tmp_path):
    values = awkward_doubles(2_000, 4, seed=3)
    np.savetxt(tmp_path / "ref.csv", values, fmt="%.17g", delimiter=",", header="a,b,c,d",
               comments="")  # fmt: skip
    assert (tmp_path / "ref.csv").read_bytes() == b"a,b,c,d\n" + bytes(format_rows(values))


def test_formatter_refuses_bad_shapes():
    with pytest.raises(ValueError, match="2-D"):
        format_rows(np.zeros(3))
    assert format_rows(np.zeros((0, 3))) == b""


def opened(tmp_path, **kw) -> RowStream:
    s = RowStream(tmp_path / "rows.csv", **kw)
    s.open("time,y", np.array([[0.0, 1.0]]))
    return s


def rows(k0: int, n: int) -> np.ndarray:
    k = np.arange(k0, k0 + n, dtype=float)
    return np.column_stack([k * 0.001, np.sin(k)])


def test_header_and_first_row_are_on_disk_at_once(tmp_path):
    s = opened(tmp_path, flush_interval=3600.0)
    assert (tmp_path / "rows.csv").read_bytes() == b"time,y\n0,1\n"
    assert s.written == 1
    s.close()


def test_rows_are_written_after_flush_rows_without_waiting_for_the_interval(tmp_path):
    s = opened(tmp_path, flush_interval=3600.0, flush_rows=10)
    csv = tmp_path / "rows.csv"
    for k in range(1, 26):
        s.hand(rows(k, 1))
    wait_for(lambda: data_lines(csv) >= 21, what="two batches of 10 rows on disk")
    assert data_lines(csv) <= 26
    s.close()
    assert s.failure is None and s.written == 26
    got, torn, header = read_rows(csv)
    assert header == ["time", "y"] and torn == 0
    np.testing.assert_array_equal(got[1:], rows(1, 25))


INTERVAL = 1.0  # s: the interval of the two-sided checks (nothing before half, there after)


def test_rows_are_written_after_the_interval_without_reaching_flush_rows(tmp_path):
    """Both sides of the time rule: nothing written before half the interval (the writer
    waits flush_interval after the oldest row), the rows there within a few intervals."""
    csv = tmp_path / "rows.csv"
    t0 = time.monotonic()  # before the stream exists: its clock starts later
    s = opened(tmp_path, flush_interval=INTERVAL, flush_rows=1_000_000)
    s.hand(rows(1, 7))
    checks = quiet_until(lambda: data_lines(csv) == 1 and s.batches == 0, t0, INTERVAL / 2)
    wait_for(lambda: data_lines(csv) == 8, timeout=10 * INTERVAL,
             what="7 rows on disk by the time rule")  # fmt: skip
    assert s.batches == 1
    s.close()
    assert checks >= 1  # the lower side was looked at (50 chances in 0.5 s)


def test_fsync_follows_its_own_interval_not_every_write(tmp_path):
    s = opened(tmp_path, flush_interval=3600.0, flush_rows=5, fsync_interval=3600.0)
    s.hand(rows(1, 20))
    wait_for(lambda: s.written == 21, what="20 rows written")
    for k in range(21, 41):
        s.hand(rows(k, 1))
    wait_for(lambda: s.written == 41, what="the single rows written")
    assert s.batches >= 2 and s.fsyncs == 0  # written (a kill keeps them), not yet fsynced
    s.close()
    assert s.fsyncs == 1  # the close makes it durable
    t0 = time.monotonic()
    quick = RowStream(tmp_path / "quick.csv", flush_interval=3600.0, flush_rows=3,
                      fsync_interval=INTERVAL)  # fmt: skip
    quick.open("time,y", np.array([[0.0, 1.0]]))
    quick.hand(rows(1, 3))
    wait_for(lambda: quick.written == 4, what="the 3 rows written at once (flush_rows)")
    checks = quiet_until(lambda: quick.fsyncs == 0, t0, INTERVAL / 2)
    wait_for(lambda: quick.fsyncs == 1, timeout=10 * INTERVAL,
             what="the fsync an interval after the last one, no new rows")  # fmt: skip
    quick.close()
    assert checks >= 1


def test_the_producer_waits_when_the_writer_is_two_batches_behind(tmp_path):
    """A disk slower than the run: the producer is held at 2 x flush_rows unwritten rows, so a
    kill never loses more, however loaded the machine."""
    entered, release = threading.Event(), threading.Event()

    def slow(block):
        if threading.current_thread().name == "cosim-row-writer":  # not the header at open
            entered.set()
            release.wait(60)
        return format_rows(block)

    s = opened(tmp_path, flush_interval=3600.0, flush_rows=5, formatter=slow)
    assert s.max_behind == 10
    returned = []

    def produce():
        for k in range(1, 31):
            s.hand(rows(k, 1))
            returned.append(k)

    th = threading.Thread(target=produce)
    th.start()
    try:
        wait_for(entered.is_set, what="the writer busy with its first batch")
        # the 11th unwritten row (in the writer's hands or waiting) holds the producer
        wait_for(lambda: s._pending_rows + s._inflight_rows == 11, what="the producer held")
        assert len(returned) == 10 and th.is_alive()
    finally:
        release.set()
        th.join(60)
    s.close()
    assert len(returned) == 30 and s.written == 31


def test_a_failed_write_is_kept_cut_back_and_raised_to_the_producer(tmp_path, monkeypatch):
    s = opened(tmp_path, flush_interval=3600.0, flush_rows=3)
    csv = tmp_path / "rows.csv"
    s.hand(rows(1, 3))
    wait_for(lambda: s.written == 4, what="the first batch")
    real_write = os.write

    def half_then_full(fd, data):  # the disk fills half-way through a batch
        real_write(fd, bytes(data[: len(data) // 2]))
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(runfolder.os, "write", half_then_full)
    s.hand(rows(4, 3))
    wait_for(lambda: s.failure is not None, what="the failure noted")
    monkeypatch.setattr(runfolder.os, "write", real_write)
    with pytest.raises(WriteFailure) as info:
        s.hand(rows(7, 1))
    assert str(info.value) == f"cannot write {csv}: No space left on device"
    assert info.value.errno == errno.ENOSPC and info.value.filename == str(csv)
    s.close()
    got, torn, _ = read_rows(csv)  # cut back to the last complete row: nothing torn
    assert torn == 0 and len(got) == 4 and s.written == 4


def test_a_file_that_cannot_be_created_is_one_write_failure(tmp_path):
    (tmp_path / "rows.csv").symlink_to("/dev/full")  # every write: ENOSPC
    s = RowStream(tmp_path / "rows.csv")
    with pytest.raises(WriteFailure, match=r"rows.csv: No space left on device"):
        s.open("time,y", np.zeros((1, 2)))
    with pytest.raises(WriteFailure, match=r"cannot write .*run.json: No such file"):
        write_json_atomic(tmp_path / "missing" / "run.json", {})


def test_json_is_replaced_atomically(tmp_path):
    path = tmp_path / "run.json"
    write_json_atomic(path, {"status": "running"})
    write_json_atomic(path, {"status": "ok"})
    assert path.read_text() == '{\n  "status": "ok"\n}\n'
    assert [p.name for p in tmp_path.iterdir()] == ["run.json"]


def test_torn_last_line_is_ignored_and_counted(tmp_path):
    csv = tmp_path / "r.csv"
    csv.write_text("time,y\n0,1\n0.001,2\n0.002,3")  # the last line cut by a kill
    got, torn, header = read_rows(csv)
    assert torn == 1 and got.tolist() == [[0, 1], [0.001, 2]]
    csv.write_text("time,y\n0,1\n0.001,2\n0.0")  # cut inside a number: still torn
    assert read_rows(csv)[1] == 1 and len(read_rows(csv)[0]) == 2
    csv.write_text("time,y\n0,1\n0.001,2\n")
    assert read_rows(csv)[1] == 0 and len(read_rows(csv)[0]) == 2
    csv.write_text("time,y\n")
    got, torn, _ = read_rows(csv)
    assert got.shape == (0, 2) and torn == 0


def test_a_bad_line_inside_the_file_names_file_and_line(tmp_path):
    csv = tmp_path / "r.csv"
    csv.write_text("time,y\n0,1\nbad,row\n0.002,3\n")
    with pytest.raises(ValueError, match=r"r.csv:3: bad row"):
        read_rows(csv)


def test_who_is_still_writing(tmp_path):
    me = process_identity()
    assert me["pid"] == os.getpid() and me["host"] == socket.gethostname()
    assert writer_alive(me) is False  # a record read by its own writer is finished
    child = subprocess.Popen([sys.executable, "-c", "import sys; sys.stdin.read()"],
                             stdin=subprocess.PIPE)  # fmt: skip
    try:
        ticks = runfolder._start_ticks(child.pid)
        alive = {"pid": child.pid, "host": socket.gethostname(), "start_ticks": ticks}
        assert writer_alive(alive) is True
        assert writer_alive({"pid": child.pid}) is True  # a record with a pid only
        assert writer_alive({**alive, "start_ticks": ticks + 1}) is False  # a reused pid
        assert writer_alive({**alive, "host": "elsewhere.example"}) is None  # cannot tell
        child.stdin.close()
        wait_for(lambda: runfolder._state(child.pid) in ("Z", ""), what="the child ended")
        assert writer_alive(alive) is False  # ended, not yet reaped
    finally:
        child.kill()
        child.wait()
    assert writer_alive(alive) is False  # gone
    assert writer_alive({}) is False and writer_alive({"pid": "x"}) is False


def test_c_formatter_driver_is_clean_under_valgrind_or_sanitizers(tmp_path):
    """cosim/csrc/tests/test_rowformat.c: 800 000 CSV fields against snprintf's "%.17g", and
    10 000 JSON numbers of cosim_format_json."""
    require("gcc", "builds the C test driver")
    from cosim._csources import CFLAGS

    src = Path(runfolder.__file__).parent / "csrc"
    if not (src / "tests" / "test_rowformat.c").is_file():
        pytest.skip("the C test driver is not in this installation (source checkout only)")
    exe = tmp_path / "test_rowformat"

    def build(extra):
        sources = [str(src / "tests" / "test_rowformat.c"), str(src / "rowformat.c")]
        cmd = ["gcc", *CFLAGS, "-g", *extra, f"-I{src}", "-o", str(exe), *sources, "-lm"]
        subprocess.run(cmd, check=True, capture_output=True, text=True, timeout=300)

    if shutil.which("valgrind"):
        build([])
        cmd, tool = ["valgrind", "-q", "--error-exitcode=99", str(exe)], "valgrind memcheck"
    else:
        try:
            build(["-fsanitize=address,undefined", "-fno-sanitize-recover=all"])
        except subprocess.CalledProcessError as exc:
            unavailable(f"neither valgrind nor the sanitizer runtimes are available: {exc.stderr}")
        cmd, tool = [str(exe)], "ASan + UBSan"
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, f"{tool}: {run.stdout}\n{run.stderr}"
    assert run.stdout.strip() == "810000 checked, 0 failed", run.stdout
    assert run.stderr.strip() == "", f"{tool} reported: {run.stderr}"
