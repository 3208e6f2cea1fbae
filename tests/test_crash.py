"""What survives a crash of ``cosim run``, for real: SIGKILL of the master (local and
distributed), a disk that fills up during the run, a read-only folder.

No fixed sleep decides an outcome: the tests wait for observable progress (rows in the file,
the steps the progress bar has shown) with generous timeouts, and the bound they check is a
count of rows, not of seconds, so a loaded machine changes how long they take, not whether
they pass. The bound: the progress bar is a row sink after the results stream, so when it
shows N steps, rows 0..N had been handed to the stream, and a hand-over returns only once at
most ``2 * FLUSH_ROWS`` rows are not yet written (``cosim.runfolder.RowStream``); so after
the kill at least N + 1 - 2 * FLUSH_ROWS rows are on disk, whatever the load.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from conftest import data_lines, mount_namespace, unavailable
from test_master import wait_for_file
from test_master_fixtures import fixture_fmus, loop_scenario  # noqa: F401

from cosim.bus import free_port
from cosim.results import CSV_NAME, META_NAME
from cosim.run import run_local
from cosim.run.faults import ExitCode
from cosim.runfolder import FLUSH_ROWS, read_rows

PROGRESS = re.compile(rb"(\d+)/\d+ \[")


class Stderr:
    """Reads a child's stderr as it comes: the text, and the largest step count its progress
    bar has shown."""

    def __init__(self, pipe):
        self.pipe, self.text, self.shown = pipe, b"", 0
        self._lock = threading.Lock()
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def _read(self):
        while chunk := os.read(self.pipe.fileno(), 65536):
            with self._lock:
                self.text += chunk
                counts = [int(n) for n in PROGRESS.findall(self.text[-4096:])]
                self.shown = max([self.shown, *counts])

    def steps_shown(self) -> int:
        with self._lock:
            return self.shown


def wait_until(predicate, proc, err: Stderr, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if proc.poll() is not None:
            raise AssertionError(f"the run ended ({proc.returncode}) first: {err.text[-2000:]}")
        if time.monotonic() > deadline:
            raise AssertionError(f"{what} not reached within {timeout:g} s")
        time.sleep(0.02)


def _pid_gone(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            return f.read().rsplit(b")", 1)[1].split()[0] == b"Z"  # ended, not yet reaped
    except OSError:
        return True


def _children(parent: int, run_id: str) -> list[int]:
    pids = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            with open(f"/proc/{pid}/stat", "rb") as f:
                ppid = int(f.read().rsplit(b")", 1)[1].split()[1])
            with open(f"/proc/{pid}/cmdline", "rb") as f:
                args = f.read().split(b"\0")
        except OSError:
            continue
        if ppid == parent and b"node" in args and run_id.encode() in args:
            pids.append(int(pid))
    return pids


@pytest.mark.parametrize("distributed", [False, True], ids=["local", "distributed"])
def test_sigkill_leaves_a_readable_prefix_and_the_report_says_incomplete(
    fixture_fmus,  # noqa: F811
    tmp_path,
    distributed,
):
    sc = loop_scenario(fixture_fmus, tmp_path, stop=1000.0, step=0.001)
    out, ready, run_id = tmp_path / "run", tmp_path / "stepping", "killed-run"
    env = dict(os.environ, COSIM_ZENOH_MODE="peer", COSIM_ZENOH_CONNECT="",
               COSIM_ZENOH_LISTEN=f"tcp/127.0.0.1:{free_port()}")  # fmt: skip
    cmd = [sys.executable, "-m", "cosim.cli", "run", str(sc.path), "--out", str(out),
           "--run-id", run_id, "--no-plots", "--publish-every", "0", "--progress",
           "--ready-file", str(ready)]  # fmt: skip
    if distributed:
        cmd.append("--distributed")
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)
    err = Stderr(proc.stderr)
    nodes: list[int] = []
    csv = out / CSV_NAME
    try:
        wait_for_file(ready, proc, timeout=180)
        if distributed:
            nodes = _children(proc.pid, run_id)
            assert len(nodes) == len(sc.components), nodes
        # observable progress: three batches on disk, and the bar past them
        wait_until(lambda: data_lines(csv) >= 3 * FLUSH_ROWS and err.steps_shown() >= 3500,
                   proc, err, timeout=300, what="3 000 rows on disk")  # fmt: skip
        if not distributed:  # a report while it runs says so, and leaves run.json alone
            before = (out / META_NAME).read_bytes()
            live = subprocess.run(
                [sys.executable, "-m", "cosim.cli", "report", str(out), "--no-plots"],
                capture_output=True, text=True, timeout=120,
            )  # fmt: skip
            assert live.returncode == 0, live.stderr
            assert f"running (process {proc.pid} is still running: partial" in live.stdout
            assert (out / META_NAME).read_bytes() == before
        shown = err.steps_shown()
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGKILL

    rows, torn, header = read_rows(csv)
    assert header[0] == "time" and torn in (0, 1)
    # every row handed over more than 2 * FLUSH_ROWS rows before the kill is on disk
    assert len(rows) >= shown + 1 - 2 * FLUSH_ROWS, (len(rows), shown)
    # a valid prefix: the time grid from t = 0, and the very rows of a run that long
    n = len(rows) - 1
    np.testing.assert_array_equal(rows[:, 0], np.arange(n + 1) * sc.step)
    # (one step longer: a run's last step ends exactly at its stop time, so its last row can
    # differ in the last bits from the same row in the middle of a longer run)
    whole = run_local(sc.with_overrides(stop_time=(n + 1) * sc.step))
    np.testing.assert_array_equal(rows[:, 1:], whole.rows[: n + 1, 1:])
    meta = json.loads((out / META_NAME).read_text())
    assert meta["status"] == "running" and meta["process"]["pid"] == proc.pid

    # the report reads it and says where it ends; a torn last line is ignored, never an error
    with open(csv, "ab") as f:
        f.write(b"9.99,0.1")
    rep = subprocess.run([sys.executable, "-m", "cosim.cli", "report", str(out), "--no-plots"],
                         capture_output=True, text=True, timeout=120)  # fmt: skip
    assert rep.returncode == 0, rep.stderr
    t_end = f"{rows[-1, 0]:.6g}"
    assert f"status: **incomplete (process ended at t = {t_end} s)**" in rep.stdout
    assert "1 torn last line(s) (cut by the end of the process) ignored" in rep.stdout
    assert f"rows: {len(rows)}" in rep.stdout

    if distributed:  # the nodes see the master's liveliness token go and exit by themselves
        deadline = time.monotonic() + 120
        while not all(_pid_gone(p) for p in nodes):
            assert time.monotonic() < deadline, "nodes still running after the master's kill"
            time.sleep(0.05)
        for name in (c.name for c in sc.components):
            log = (out / "nodes" / f"node-{name}.log").read_text()
            assert "the master went away; stopping" in log, log


#: mounts a tmpfs ($3 = its options) on $1, runs the command, copies what it wrote to $2
IN_TMPFS = ('mnt=$1; keep=$2; opts=$3; shift 3; mount -t tmpfs -o "$opts" cosim-test "$mnt" '
            '|| exit 99; "$@"; rc=$?; cp -a "$mnt/." "$keep/"; exit $rc')  # fmt: skip


def _run_in_tmpfs(unshare, tmp_path, opts: str, *args, env=None):
    mnt, keep = tmp_path / "mnt", tmp_path / "kept"
    mnt.mkdir()
    keep.mkdir()
    cmd = [unshare, "-m", "sh", "-c", IN_TMPFS, "sh", str(mnt), str(keep), opts,
           sys.executable, "-m", "cosim.cli", "run", *map(str, args)]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode != 99, f"cannot mount the tmpfs: {proc.stderr}"
    return proc, mnt, keep


def test_disk_full_stops_the_run_with_one_line_and_keeps_the_rows(fixture_fmus, tmp_path):  # noqa: F811
    """The run folder on a 256 kB tmpfs (a private mount namespace): it fills up a few
    thousand rows into the run; one line names the file and the OS error, exit code 6, and the
    rows written until then stay on disk, readable, without a torn line."""
    unshare = mount_namespace()
    if unshare is None:
        unavailable("cannot mount a tmpfs in a private mount namespace (needs unshare, root)")
    sc = loop_scenario(fixture_fmus, tmp_path, stop=1000.0, step=0.001)
    proc, mnt, keep = _run_in_tmpfs(unshare, tmp_path, "size=256k", sc.path, "--out",
                                    tmp_path / "mnt" / "run", "--no-progress", "--no-plots",
                                    "--publish-every", "0")  # fmt: skip
    assert proc.returncode == ExitCode.WRITE, proc.stderr
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, lines
    line = lines[0]
    m = re.fullmatch(
        rf"cosim run: error: cannot write {re.escape(str(mnt / 'run' / CSV_NAME))}: No space left "
        rf"on device; the run stopped at t = ([0-9.]+) s; its (\d+) rows up to t = ([0-9.]+) s "
        rf"stay readable \(cosim report {re.escape(str(mnt / 'run'))}\)",
        line,
    )
    assert m, line
    rows, torn, _ = read_rows(keep / "run" / CSV_NAME)
    assert torn == 0 and len(rows) == int(m.group(2)) > FLUSH_ROWS  # it ran until the disk was full
    np.testing.assert_array_equal(rows[:, 0], np.arange(len(rows)) * sc.step)
    assert f"{rows[-1, 0]:.6g}" == m.group(3)
    assert rows[-1, 0] <= float(m.group(1)) < sc.stop_time
    meta = json.loads((keep / "run" / META_NAME).read_text())
    assert meta["status"] in ("write-failed", "running")  # the final one, if the disk took it
    if meta["status"] == "write-failed":  # and it describes what is on disk
        assert meta["steps_done"] == len(rows) - 1 and "No space left" in meta["error"]


@pytest.mark.parametrize("distributed", [False, True], ids=["local", "distributed"])
def test_read_only_folder_is_one_line_before_the_first_step(fixture_fmus, tmp_path, distributed):  # noqa: F811
    unshare = mount_namespace()
    if unshare is None:
        unavailable("cannot mount a tmpfs in a private mount namespace (needs unshare, root)")
    sc = loop_scenario(fixture_fmus, tmp_path, stop=1.0, step=0.001)
    env = dict(os.environ, COSIM_ZENOH_MODE="peer", COSIM_ZENOH_CONNECT="",
               COSIM_ZENOH_LISTEN=f"tcp/127.0.0.1:{free_port()}")  # fmt: skip
    extra = ["--distributed"] if distributed else []
    out = tmp_path / "mnt" / "run"
    proc, _, _ = _run_in_tmpfs(unshare, tmp_path, "ro", sc.path, "--out", out, "--no-progress",
                               "--publish-every", "0", *extra, env=env)  # fmt: skip
    assert proc.returncode == ExitCode.WRITE, proc.stderr
    line = proc.stderr.strip()
    where = out / "nodes" / "node-src.log" if distributed else out
    assert line == f"cosim run: error: cannot write {where}: Read-only file system; no step was run"
