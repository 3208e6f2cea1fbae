"""The command line as a newcomer meets it (issue 40's item 5): a reused --run-id is refused
unless --force; progress bars only on a terminal; `cosim run px4_cube` without PX4 says at once
what it waits for and leaves no minute of zeros; --help shows the defaults; `cosim sweep
--list`; `cosim plan --csv/--plot` say what they wrote."""

from __future__ import annotations

import io
import os

import pytest

from cosim.bus import free_port
from cosim.cli import build_parser, run_command
from cosim.commands.run import progress_wanted


def _run(*argv: str) -> int:
    args = build_parser(argv[0]).parse_args(list(argv))
    return run_command(args)


def test_a_reused_run_id_is_refused_unless_forced(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)  # the scenario's output folder (out/) is relative
    flags = ("--stop-time", "0.01", "--no-plots", "--publish-every", "0", "--run-id", "again")
    assert _run("run", *flags) == 0
    first = (tmp_path / "out" / "again" / "run.json").read_text()
    capsys.readouterr()
    assert _run("run", *flags) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--run-id again: out/again holds a run already" in err, err
    assert "--force" in err
    assert (tmp_path / "out" / "again" / "run.json").read_text() == first  # left as it was
    assert _run("run", *flags, "--force") == 0
    assert (tmp_path / "out" / "again" / "run.json").read_text() != first


def test_progress_bars_only_on_a_terminal(tmp_path, capsys):
    main, other = os.openpty()
    try:
        with open(other, "w", closefd=False) as tty:
            assert progress_wanted(False, tty) and not progress_wanted(True, tty)
    finally:
        os.close(main)
        os.close(other)
    assert not progress_wanted(False, io.StringIO())  # a pipe or a file: no bar
    assert progress_wanted(False, io.StringIO(), force=True)  # unless --progress
    assert not progress_wanted(True, io.StringIO(), force=True)
    assert _run("run", "--stop-time", "0.05", "--no-plots", "--publish-every", "0",
                "--out", str(tmp_path / "r")) == 0  # fmt: skip
    err = capsys.readouterr().err  # (captured: not a terminal)
    assert "\r" not in err and "step/s" not in err


def test_px4_cube_without_px4_says_it_waits_and_writes_no_zeros(tmp_path, capsys):
    """Without PX4: the first line says where it waits, how long and how to start PX4; the
    run ends after that time (here 1 s: px4.connect_timeout) with row 0 alone on disk."""
    port = free_port()
    out = tmp_path / "px4"
    code = _run("run", "px4_cube", "--stop-time", "5", "--no-plots", "--out", str(out),
                "--publish-every", "0", "--set", f"px4.port={port}",
                "--set", "px4.connect_timeout=1")  # fmt: skip
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith("cosim run:")]
    assert lines[0].startswith(f"cosim run: waiting for PX4 SITL to connect to 127.0.0.1:{port}")
    assert "gives up after 1 s" in lines[0] and "flightstack hil --px4" in lines[0]
    assert code == 1 and f"did not connect to 127.0.0.1:{port} within 1 s" in lines[1]
    assert "\r" not in err  # no progress bar when stderr is not a terminal
    csv = (out / "results.csv").read_text().splitlines()
    assert len(csv) == 2 and (out / "results.csv").stat().st_size < 10_000  # header, row 0


def test_help_shows_the_defaults(capsys):
    with pytest.raises(SystemExit):
        build_parser("run").parse_args(["run", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "(default: python)" in text  # --backend
    assert "counts as stalled (the run then ends with exit code 3) (default: 4.0)" in text
    assert "(default: csv)" in text or "the default" in text  # --format says it itself
    assert "(default: None)" not in text and "(default: False)" not in text


def test_sweep_list_names_the_shipped_sweeps(capsys):
    from cosim.sweep.spec import shipped_sweeps

    assert _run("sweep", "--list") == 0
    lines = capsys.readouterr().out.splitlines()
    assert sorted(ln.split()[0] for ln in lines) == sorted(shipped_sweeps())
    assert all(" cases " in ln for ln in lines)


def test_a_misspelt_sweep_is_named_with_the_shipped_ones(capsys):
    """Neither a shipped sweep, a scenario nor a file: one line naming the closest shipped
    sweep and all of them (not "needs at least one --vary"); a scenario without --vary still
    says what it needs."""
    from cosim.sweep.spec import shipped_sweeps

    assert _run("sweep", "motor_resistanc") == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert "unknown sweep 'motor_resistanc'" in err and "did you mean motor_resistance?" in err
    assert all(name in err for name in shipped_sweeps())
    assert _run("sweep", "quad_cube") == 2
    assert "needs at least one --vary" in capsys.readouterr().err


def test_plan_says_what_it_wrote(tmp_path, capsys):
    csv, png = tmp_path / "p.csv", tmp_path / "p.png"
    assert _run("plan", "--distance", "1", "--velocity", "1", "--acceleration", "2",
                "--jerk", "10", "--period", "0.25", "--csv", str(csv),
                "--plot", str(png)) == 0  # fmt: skip
    out = capsys.readouterr().out.splitlines()
    rows = len(csv.read_text().splitlines()) - 1
    assert out[0].startswith(f"wrote {csv}: profile smooth, {rows} rows") and png.is_file()
    assert out[1] == f"wrote {png}: profile smooth, plot of the derivatives (PNG)"
