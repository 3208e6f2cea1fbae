"""Every command's user errors are one line on stderr with an exit code, never a traceback:
bad paths, places that cannot be written (under a file: refused for root too), bad values, and
a reader of stdout that goes away (`| head -1`: the command ends quietly, as Unix tools do).
A fault of the program itself is one line too; COSIM_DEBUG=1 shows its traceback."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import warnings

import pytest

CASES = [
    (["run", "{tmp}/missing.toml"], 2, "does not exist"),
    (["run", "quad_cube", "--stop-time", "nan"], 2, "--stop-time"),
    (["run", "quad_cube", "--out", "{blocker}/run", "--stop-time", "0.01", "--no-progress"],
     6, "{blocker}"),
    (["report", "{tmp}/missing"], 2, "no such folder"),
    (["report", "{blocker}"], 2, "not a folder"),
    (["plan", "--distance", "1", "--period", "0.1", "--csv", "{blocker}/x.csv"], 2, "{blocker}"),
    (["plan", "--distance", "1", "--period", "0.1", "--plot", "{blocker}/x.png"], 2, "{blocker}"),
    (["plan", "--distance", "abc"], 2, "--distance"),
    (["export-ssp", "quad_cube", "{blocker}/q.ssp"], 2, "{blocker}"),
    (["fmus", "info", "{tmp}/missing.fmu"], 2, "missing.fmu"),
    (["fmus", "build", "--out", "{blocker}/fmus", "gain"], 2, "{blocker}"),
    (["watch", "--duration", "soon"], 2, "--duration"),
    (["bus", "certs", "{blocker}/certs", "--scenario", "quad_cube"], 2, "{blocker}"),
]  # fmt: skip


@pytest.fixture
def cli(monkeypatch, capsys):
    """``cosim ARGS`` in this process (fast): (exit code, stderr lines)."""
    from cosim.cli import main

    monkeypatch.setattr(sys, "_cosim_no_hard_exit", True, raising=False)
    monkeypatch.delenv("COSIM_DEBUG", raising=False)
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}

    def call(args):
        capsys.readouterr()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # a stale-build warning is not the error line
            try:
                code = main(args)
            except SystemExit as exc:  # argparse
                code = exc.code
        return code, capsys.readouterr().err.strip().splitlines()

    yield call
    for sig, handler in saved.items():
        signal.signal(sig, handler)


@pytest.mark.parametrize("args, code, needle", CASES, ids=[" ".join(c[0][:2]) for c in CASES])
def test_user_errors_are_one_line(args, code, needle, tmp_path, cli, monkeypatch):
    monkeypatch.chdir(tmp_path)
    blocker = tmp_path / "blocker"
    blocker.write_text("a file, not a folder\n")
    fill = {"tmp": tmp_path, "blocker": blocker}
    rc, lines = cli([a.format(**fill) for a in args])
    assert not any("Traceback" in line for line in lines), lines
    assert len(lines) == 1, lines
    assert rc == code, (rc, lines)
    assert lines[0].startswith(f"cosim {args[0]}"), lines
    assert needle.format(**fill) in lines[0], lines


def _cosim(args, cwd, stdout=subprocess.PIPE, **env):
    env = {**{k: v for k, v in os.environ.items() if k != "COSIM_DEBUG"}, **env}
    return subprocess.run([sys.executable, "-W", "ignore", "-m", "cosim.cli", *args],
                          stdout=stdout, stderr=subprocess.PIPE, text=True, timeout=120,
                          cwd=cwd, env=env)  # fmt: skip


@pytest.mark.parametrize("args", [["run", "--list"], ["fmus", "cache"], ["--help"]])
def test_a_closed_stdout_ends_quietly(args, tmp_path):
    r, w = os.pipe()
    os.close(r)  # the reader is gone before the first byte: every write is EPIPE
    try:
        p = _cosim(args, tmp_path, stdout=w)
    finally:
        os.close(w)
    assert "Traceback" not in p.stderr and "BrokenPipe" not in p.stderr, p.stderr
    assert p.returncode == 0, (p.returncode, p.stderr)


def test_an_internal_error_is_one_line_and_its_traceback_on_request(tmp_path):
    """A fault of the program (here a report of a folder whose run.json is a list, which no
    run writes): one line naming the exception; COSIM_DEBUG=1 re-raises it."""
    run = tmp_path / "run"
    run.mkdir()
    (run / "run.json").write_text("[]")
    (run / "results.csv").write_text("time,a.y\n0,1\n")
    p = _cosim(["report", str(run), "--no-plots"], tmp_path)
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 1 and len(lines) == 1 and "internal error" in lines[0], p.stderr
    assert "COSIM_DEBUG=1" in lines[0]
    q = _cosim(["report", str(run), "--no-plots"], tmp_path, COSIM_DEBUG="1")
    assert "Traceback" in q.stderr and q.returncode == 1
