"""A sweep's case records only its kept signals (cosim/sweep/runner.py, the C loop's
``rec_cols`` in fmus/master/master_loop.c): column-major, in an array reused from case to case;
its metrics are reduced by the C loop as it steps (fmus/master/metrics.c through the loop's
``row_hook``), so a case without kept signals records no column but time. Its columns, its
metrics and its signals are those of the same case recorded whole, bit for bit; a non-finite
output fails the case with the line the scan of the whole record gives, in a column it records
or not."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.fmi.cs2 import Fmi2CoSimulation as Cs2
from cosim.results import metrics
from cosim.sweep import design
from cosim.sweep.runner import prepare
from cosim.sweep.spec import WALL_METRICS, spec_from_flags

STOP = 0.3  # s of the cube mission per case
VARY = ["motor_*.R_e=0.08,0.12", "body.mass=1.9,2.1"]


def runner_for(**kw):
    spec = spec_from_flags("quad_cube", VARY, stop_time=STOP, **kw)
    values = design.cases(spec)
    return prepare(spec, values=values), values


def bits(x: float) -> bytes:
    return np.float64(x).tobytes()


def model_metrics(m: dict) -> dict:
    return {k: bits(v) for k, v in m.items() if k not in WALL_METRICS}


def test_a_case_records_its_signals_and_reduces_its_metrics_with_the_whole_records_bits():
    runner, values = runner_for(signals=["controller.omega_ref_2", "body.z"], every=0.01)
    recorded = runner._prepare()["recorded"]
    assert sorted(recorded) == ["body.z", "controller.omega_ref_2"]  # of the 54 outputs
    for case, v in enumerate(values):
        whole = runner.run_record(v, keep=False)  # every column, as `cosim run` records it
        lean, stepper = runner._run(v, "lean", True, True)
        assert lean.ok and lean.columns == recorded and lean.data.flags.f_contiguous
        assert lean.rows[:, 0].tobytes() == whole.rows[:, 0].tobytes()
        for c in recorded:
            assert lean.column(c).tobytes() == whole.column(c).tobytes(), c
        assert stepper.reductions.rows == len(whole.rows)
        assert model_metrics(metrics(lean, stepper.reductions)) == model_metrics(metrics(whole))
        row = runner((case, v))  # the sweep's row: the lean record, reduced
        assert row["status"] == "ok"
        expected = metrics(whole)
        assert {m: bits(row[m]) for m in runner.metrics} == {
            m: bits(expected[m]) for m in runner.metrics}  # fmt: skip
        signals = row["_signals"]  # kept whole: every 10th row, every signal
        assert signals["time"].tobytes() == whole.rows[::10, 0].tobytes()
        for s in ("controller.omega_ref_2", "body.z"):
            assert signals[s].tobytes() == whole.column(s)[::10].tobytes()
    [arrays] = runner._state["buffers"].values()  # this thread's
    assert len(arrays) == 1  # one array, reused by every case


def test_a_case_without_kept_signals_records_no_metric_column():
    runner, values = runner_for()
    assert runner._prepare()["recorded"] == []
    lean, stepper = runner._run(values[1], "lean", True, True)
    assert lean.ok and lean.columns == [] and lean.data.shape == (len(lean.rows), 1)
    whole = runner.run_record(values[1], keep=False)
    assert model_metrics(metrics(lean, stepper.reductions)) == model_metrics(metrics(whole))
    row = runner((1, values[1]))
    expected = metrics(whole)
    assert row["status"] == "ok" and runner.metrics
    assert {m: bits(row[m]) for m in runner.metrics} == {
        m: bits(expected[m]) for m in runner.metrics}  # fmt: skip
    with pytest.raises(ValueError, match="reductions of 3 rows for a record of"):
        stepper.reductions.c.rows = 3
        metrics(lean, stepper.reductions)  # reductions of another run: refused


def test_cases_run_at_once_in_threads_give_the_rows_of_the_cases_run_one_by_one():
    """A worker with several threads (another cluster's) runs cases at once in one process:
    each thread records into its own array."""
    from concurrent.futures import ThreadPoolExecutor

    runner, values = runner_for()
    cases = list(enumerate(values))
    alone = [runner(c) for c in cases]
    with ThreadPoolExecutor(2) as pool:
        together = list(pool.map(runner, cases + cases))
    for row, again in zip(alone + alone, together, strict=True):
        assert row["status"] == again["status"] == "ok"
        assert {m: bits(row[m]) for m in runner.metrics} == {
            m: bits(again[m]) for m in runner.metrics}  # fmt: skip


def test_the_python_backend_and_events_record_every_column():
    from dataclasses import replace

    python, _ = runner_for(backend="python")
    assert python._prepare()["recorded"] is None
    native, _ = runner_for()
    assert native.recorded_columns() is not None
    events = replace(native.scenario, events=native.scenario.events + (object(),))
    assert replace(native, scenario=events).recorded_columns() is None  # they read every output


@pytest.mark.parametrize("column", ["body.yaw", "motor_1.energy"])
def test_a_non_finite_output_fails_the_case_as_the_whole_records_scan_does(monkeypatch, column):
    """The component stepped through the host callback, an output that no input reads made
    NaN from t = 0.1 s: recorded by the case (``motor_1.energy``) or not (``body.yaw``), the
    row's error is the one the scan of the whole record gives."""
    name, output = column.split(".")
    real_native, real_step = Cs2.native, Cs2.do_step
    monkeypatch.setattr(Cs2, "native", lambda self: self.name != name and real_native(self))

    def step(self, t, h, inputs):
        out = real_step(self, t, h, inputs)
        if self.name == name and t >= 0.1 - 1e-12:
            out = list(out)
            out[self._out_names.index(output)] = math.nan
        return out

    monkeypatch.setattr(Cs2, "do_step", step)
    runner, values = runner_for(signals=["motor_1.energy"])
    assert (column in runner._prepare()["recorded"]) == (column == "motor_1.energy")
    row = runner((0, values[0]))
    assert row["status"] == "failed"
    whole = runner.run_record(values[0], keep=False)
    scanned = runner.reduce(runner.empty_row(0, values[0]), whole)
    assert row["error"] == scanned["error"]
    assert row["error"].startswith("non-finite value of ")
    assert all(math.isnan(row[m]) for m in runner.metrics)
