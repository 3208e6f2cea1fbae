"""The native backend (cosim/run/native.py: the one host's FMU instances stepped by the C loop
fmus/master/master_loop.c): bit for bit the local backend's results, for both couplings, and
the same faults — an FMU error names its component with the same line and keeps the rows
done, a hung FMU is named by the watchdog, Ctrl-C and SIGTERM stop cleanly."""

from __future__ import annotations

import signal
import subprocess
import sys

import numpy as np
import pytest
from test_master import _scenario, wait_for_file
from test_master_fixtures import fixture_fmus  # noqa: F401

from cosim.results import load_run
from cosim.run import LocalBackend, Master, NativeBackend, RunSession
from cosim.spec import load_scenario, parse_scenario


def _both(sc, fmu_paths=None, **kw):
    """The same scenario through the local and the native backend."""
    with RunSession(sc, fmu_paths=fmu_paths) as s:
        return (s.run(publish_every=0, **kw), s.run(publish_every=0, backend="native", **kw))


def test_quad_is_bitwise_the_local_run():
    sc = load_scenario("quad_cube").with_overrides(stop_time=1.0)
    local, native = _both(sc)
    assert local.ok and native.ok, (local.error, native.error)
    assert native.mode == "native" and native.steps_done == sc.n_steps == 1000
    assert native.data.tobytes() == local.data.tobytes()
    assert np.ptp(native.column("body.z")) > 0  # it flew


def test_whole_mission_is_bitwise_the_local_run():
    """The whole 34 s quad_cube mission (34 000 steps): native = local, every value of every
    step; the tracking over it is checked in tests/test_master.py."""
    sc = load_scenario("quad_cube")
    assert sc.stop_time == 34.0
    local, native = _both(sc)
    assert local.ok and native.ok, (local.error, native.error)
    assert native.steps_done == local.steps_done == sc.n_steps == 34000
    assert native.data.tobytes() == local.data.tobytes()
    assert np.max(native.column("trajectory.x")) == pytest.approx(64.0, abs=1e-6)  # the cube


def test_cli_results_csv_is_byte_for_byte_the_local_one(tmp_path):
    outs = {}
    for backend in ("python", "native"):
        outs[backend] = tmp_path / backend
        proc = subprocess.run(
            [sys.executable, "-m", "cosim.cli", "run", "--stop-time", "0.3", "--backend",
             backend, "--out", str(outs[backend]), "--publish-every", "0", "--no-plots",
             "--no-progress"],
            capture_output=True, text=True, timeout=120,
        )  # fmt: skip
        assert proc.returncode == 0, proc.stderr
    csv = [(outs[b] / "results.csv").read_bytes() for b in ("python", "native")]
    assert csv[0] == csv[1] and csv[0].count(b"\n") == 1 + 301  # header, t_0 .. t_300
    assert load_run(outs["native"]).meta["mode"] == "native"


@pytest.mark.parametrize(
    "coupling, delayed, initial",
    [("jacobi", False, "outputs"), ("gauss-seidel", False, "outputs"),
     ("gauss-seidel", True, "zero"), ("jacobi", False, "zero")],
)  # fmt: skip
def test_both_couplings_are_bitwise_the_local_run(fixture_fmus, tmp_path, coupling, delayed,  # noqa: F811
                                                  initial):  # fmt: skip
    """The fixture loop (pythonfmu FMUs: the C loop steps any FMI 2.0 FMU of the host);
    Gauss-Seidel with direct and delayed inputs."""
    sc = _scenario(fixture_fmus, tmp_path, coupling=coupling)
    if delayed:
        text = sc.path.read_text().replace('"amp.y -> integ.u"', '"amp.y ~> integ.u"')
        sc = parse_scenario(text, sc.path)
    local, native = _both(sc, initial_inputs=initial)
    assert local.ok and native.ok
    assert native.data.tobytes() == local.data.tobytes()


def test_rows_that_are_not_one_strided_block_are_filled_too(fixture_fmus, tmp_path):  # noqa: F811
    """advance() into a column-major array (not rows of doubles side by side) gives the same
    rows through a scratch buffer."""
    sc = _scenario(fixture_fmus, tmp_path)
    with RunSession(sc) as s:
        expected = s.run(publish_every=0).data[1:11, 1:]
        b = NativeBackend(sc, s.fmu_paths, s.descriptions)
    try:
        b.start()
        out = np.asfortranarray(np.zeros((10, len(b.w.columns))))
        b.advance(0, 10, sc.step, out)
    finally:
        b.close()
    assert b.completed == 10 and np.array_equal(out, expected)


def test_fmu_error_is_the_local_line_with_the_rows_done(fixture_fmus, tmp_path):  # noqa: F811
    sc = _scenario(fixture_fmus, tmp_path, fail_at=0.5)
    local, native = _both(sc)
    assert native.status == local.status == "failed"
    assert native.failed_component == "amp" and native.error == local.error
    assert "'amp'" in native.error and "t = 0.5 s: fmi2DoStep returned fatal" in native.error
    assert native.steps_done == 50 and native.data.tobytes() == local.data.tobytes()


GAIN_LOOP = """
name = "gain_loop"
step = 0.001
stop_time = 1.0
output = "{out}"
connections = ["a.y -> b.u", "b.y -> a.u"]

[components.a]
kind = "gain"
parameters = {{ k = 10.0, offset = 1.0 }}

[components.b]
kind = "gain"
parameters = {{ k = 10.0 }}
"""


def test_native_fmu_refusal_names_the_component_with_its_message(tmp_path):
    """Two native gains in a loop grow tenfold per step until an output overflows to inf; the
    next fmi2SetReal of it is refused by the FMU, which says why, in both backends alike."""
    path = tmp_path / "gain_loop.toml"
    path.write_text(GAIN_LOOP.format(out=(tmp_path / "out").as_posix()))
    sc = parse_scenario(path.read_text(), path)
    local, native = _both(sc)
    assert native.status == local.status == "failed"
    assert native.error == local.error and native.failed_component in ("a", "b")
    assert "fmi2SetReal failed" in native.error
    assert "input u must be a finite number, got inf" in native.error
    assert 300 < native.steps_done < sc.n_steps
    assert native.data.tobytes() == local.data.tobytes()
    assert np.isfinite(native.data[:-1, 1:]).all()  # every row but the last is finite


def test_hanging_fmu_is_named_by_the_watchdog(fixture_fmus, tmp_path):  # noqa: F811
    sc = _scenario(fixture_fmus, tmp_path, hang_at=0.2)
    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "cosim.cli", "run", str(sc.path), "--out", str(out),
         "--backend", "native", "--no-progress", "--publish-every", "0",
         "--step-timeout", "1.5"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert proc.returncode == 3, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, lines
    assert "component 'amp'" in lines[0] and "within 1.5 s" in lines[0] and "t = 0.2" in lines[0]
    rd = load_run(out)
    assert rd.meta["status"] == "stalled" and rd.meta["mode"] == "native" and len(rd.data) == 21


def test_busy_names_the_unit_inside_a_call_and_when_it_stopped_moving(fixture_fmus, tmp_path):  # noqa: F811
    """busy() from the C loop's counters: None between calls; inside one, the unit's name and
    the time of the first look at an unchanged call count (no clock in the loop)."""
    sc = _scenario(fixture_fmus, tmp_path)
    with RunSession(sc) as s:
        b = NativeBackend(sc, s.fmu_paths, s.descriptions)
    try:
        b.start()
        assert b.busy() is None
        b._loop.current, b._loop.calls = 1, 17  # as the loop leaves them inside amp's call
        first = b.busy()
        assert first[0] == "amp" and b.busy() == first  # no progress: the same "since"
        b._loop.calls = 18
        assert b.busy()[1] >= first[1]
        b._loop.current = -1
        assert b.busy() is None
    finally:
        b.close()


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_signal_stops_cleanly_with_partial_results(fixture_fmus, tmp_path, signum):  # noqa: F811
    sc = _scenario(fixture_fmus, tmp_path, stop=400.0, step=0.001)
    out, ready = tmp_path / "run", tmp_path / "stepping"
    proc = subprocess.Popen(
        [sys.executable, "-m", "cosim.cli", "run", str(sc.path), "--out", str(out),
         "--backend", "native", "--no-progress", "--no-plots", "--publish-every", "0",
         "--ready-file", str(ready)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        wait_for_file(ready, proc, timeout=120)
        proc.send_signal(signum)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    code, word = {signal.SIGINT: (130, "interrupted"), signal.SIGTERM: (143, "terminated")}[signum]
    assert proc.returncode == code, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and f"{word} ({signal.Signals(signum).name}) at t = " in lines[0]
    rd = load_run(out)
    assert rd.meta["status"] == word and 1 <= len(rd.data) < sc.n_steps


def test_native_is_refused_for_distributed_runs_in_one_line(fixture_fmus, tmp_path):  # noqa: F811
    sc = _scenario(fixture_fmus, tmp_path)
    proc = subprocess.run(
        [sys.executable, "-m", "cosim.cli", "run", str(sc.path), "--distributed", "--backend",
         "native"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "--backend native" in lines[0] and "distributed" in lines[0]
    with RunSession(sc) as s, pytest.raises(ValueError, match="backend must be one of"):
        s.run(backend="cython")


def test_master_sees_only_the_backend_protocol(fixture_fmus, tmp_path):  # noqa: F811
    """Master + NativeBackend directly, as with LocalBackend."""
    sc = _scenario(fixture_fmus, tmp_path)
    with RunSession(sc) as s:
        a = Master(sc, LocalBackend(sc, s.fmu_paths, s.descriptions)).run()
        b = Master(sc, NativeBackend(sc, s.fmu_paths, s.descriptions)).run()
    assert a.ok and b.ok and b.data.tobytes() == a.data.tobytes()
