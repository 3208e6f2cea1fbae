"""A sweep's worker keeps its FMU instances from case to case (cosim/sweep/instances.py:
fmi2Reset, then the case's parameters): every case's record equals, bit for bit, the same
case run alone with new instances — in any order, after a case that failed, on both backends;
an FMU of another tool is instantiated for every case."""

from __future__ import annotations

import pytest

from cosim.run.faults import StartupFailure
from cosim.sweep import design, instances
from cosim.sweep.runner import prepare
from cosim.sweep.spec import spec_from_flags

STOP = 0.3  # s of the cube mission per case


def runner_for(vary, backend="native"):
    spec = spec_from_flags("quad_cube", vary, stop_time=STOP, backend=backend)
    values = design.cases(spec)
    return prepare(spec, values=values), values


def same(a, b) -> bool:
    return a.status == b.status and a.columns == b.columns and (
        a.rows.tobytes() == b.rows.tobytes())  # fmt: skip


@pytest.mark.parametrize("backend", ["native", "python"])
def test_kept_instances_give_each_case_run_alone_bit_for_bit(backend):
    runner, values = runner_for(["motor_*.R_e=0.08,0.12", "body.mass=1.9,2.1"], backend)
    order = [values[3], values[0], values[3], values[2], values[1]]  # a repeat, any order
    kept = [runner.run_record(v) for v in order]
    pool = runner._state["pool"]
    assert (pool.made, pool.reused) == (7, 7 * (len(order) - 1))
    alone = prepare(runner_spec(runner, backend), values=values)
    for v, rec in zip(order, kept, strict=True):
        assert rec.ok
        assert same(rec, alone.run_record(v, keep=False)), v
    assert not same(kept[0], kept[1])  # the parameters reached the kept instances


@pytest.mark.parametrize("backend", ["native", "python"])
def test_a_case_row_has_the_metrics_of_cosim_run_bit_for_bit(backend):
    """A case reduced by the C loop as it steps, with instances kept from the case before, and
    `cosim run` of the same scenario (its record reduced after the run), on either backend."""
    import numpy as np

    from cosim.results import metrics
    from cosim.run import run_local
    from cosim.sweep.spec import WALL_METRICS

    runner, values = runner_for(["motor_*.R_e=0.08,0.12", "body.mass=1.9,2.1"])
    rows = [runner((k, v)) for k, v in enumerate(values)]  # kept instances from case 2 on
    for k in (0, 3):
        run = metrics(run_local(runner.case_scenario(values[k]), backend=backend))
        assert rows[k]["status"] == "ok"
        assert len(runner.metrics) > 10 and not set(runner.metrics) & set(WALL_METRICS)
        for m in runner.metrics:
            assert np.float64(rows[k][m]).tobytes() == np.float64(run[m]).tobytes(), (k, m)


def runner_spec(runner, backend):
    return spec_from_flags("quad_cube", ["motor_*.R_e=0.08,0.12", "body.mass=1.9,2.1"],
                           stop_time=STOP, backend=backend)  # fmt: skip


def test_a_rejected_parameter_closes_the_instances_and_the_next_case_is_clean():
    runner, values = runner_for(["motor_1.R_e=0.1,0.11"])
    assert runner.run_record(values[0]).ok
    pool = runner._state["pool"]
    row = runner((1, (-1.0,)))  # the model rejects a negative resistance (initialisation)
    assert row["status"] == "failed" and "R_e must be a finite number > 0" in row["error"]
    assert pool.reused == 7 and not pool._kept  # the failed case's instances are closed
    with pytest.raises(StartupFailure) as fresh:
        runner.run_record((-1.0,), keep=False)
    assert row["error"] == str(fresh.value)  # the line new instances give
    again = runner.run_record(values[1])
    assert again.ok and pool.made == 14
    assert same(again, runner.run_record(values[1], keep=False))


def test_another_tools_fmus_are_not_kept(monkeypatch):
    monkeypatch.setattr(instances, "OWN_TOOL", "some other exporter")
    runner, values = runner_for(["motor_1.R_e=0.1,0.11"])
    for v in values:
        assert runner.run_record(v).ok
    pool = runner._state["pool"]
    assert (pool.made, pool.reused) == (14, 0)


def test_an_in_process_sweep_closes_the_instances_it_kept():
    from cosim.sweep.engine import execute

    runner, values = runner_for(["motor_1.R_e=0.1,0.11,0.12"])
    rows = execute(runner, list(enumerate(values)), workers=1)
    assert [r["status"] for r in rows] == ["ok"] * 3
    pool = runner._state["pool"]
    assert pool.reused == 14 and not pool._kept  # kept between the cases, closed at the end
