"""Scenario events as sweep parameters: ``events[I].at`` (when a timed event fires) and
``events[I].set.C.P`` (the value it sets), by the event's place or its name. Each case's metrics
equal the same case run alone, bitwise; a field that names no event, no time or nothing the
event sets, and a time outside the run, are one line naming the parameter."""

from __future__ import annotations

import dataclasses

import pytest

import cosim
from cosim.spec import load_scenario

SCENARIO, STOP = "quad_cube_motor_fault", 18.0  # the fault at 17 s damages propeller 3
VARY = {"events[0].at": (16.5, 17.5, 2),
        "events['propeller 3 damaged'].set.motor_3.efficiency": (0.5, 0.9, 2)}  # fmt: skip


def test_each_case_is_the_case_run_alone(tmp_path):
    study = cosim.study(SCENARIO, vary=VARY, stop_time=STOP, workers=1, out=tmp_path / "sweep")
    assert study.status == "ok", study
    rows = study.table.to_pylist()
    assert len(rows) == 4
    base = load_scenario(SCENARIO).with_overrides(stop_time=STOP)
    seen = set()
    for row in rows:
        at, eff = row["events[0].at"], row["events['propeller 3 damaged'].set.motor_3.efficiency"]
        event = dataclasses.replace(base.events[0], at=at, set={("motor_3", "efficiency"): eff})
        alone = cosim.simulate(dataclasses.replace(base, events=(event,)), backend="native")
        assert alone.events[0][0] == at
        for name, value in alone.metrics.items():
            if name in row and not name.startswith(("wall", "real_time", "macro")):
                assert row[name] == value, (name, at, eff)
        seen.add(round(row["tracking_error_max_m"], 9))
    assert len(seen) == 4  # the four cases differ: the swept fields reached the runs


@pytest.mark.parametrize(
    ("vary", "message"),
    [
        ({"events[3].at": (1.0, 2.0, 2)}, "events[3] is no event of the scenario"),
        ({"events[0].set.motor_1.efficiency": (0.5, 0.9, 2)},
         "sets no 'motor_1.efficiency' (it sets motor_3.efficiency)"),
        ({"events[0].at": (10.0, 40.0, 2)}, "events[0].at = 40.0 s is outside the run"),
        ({"events[0].when": (1.0, 2.0, 2)}, "an event field is events[I].at or"),
    ],
)  # fmt: skip
def test_a_bad_event_field_is_one_line(tmp_path, vary, message):
    with pytest.raises(ValueError) as err:
        cosim.study(SCENARIO, vary=vary, stop_time=30.0, workers=1, out=tmp_path / "sweep")
    line = str(err.value)
    assert message in line and "\n" not in line, line
