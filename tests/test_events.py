"""Scenario events (``[[events]]``, cosim.spec.events and cosim.run.events): a tunable
parameter set at a time, an input held for a while, a run stopped by a condition — in the
Python loop and the C loop with the same rows, recorded in run.json and summary.md; what FMI
forbids refused in one line before the run.

On the feedthrough test model each output is its input after the step (a parameter's output
its value), so the row after the event's point shows exactly what the event did."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import shared_test_fmu

import cosim
from cosim.results import load_run
from cosim.spec import ScenarioError, parse_scenario


@pytest.fixture(scope="module")
def ft(tmp_path_factory) -> Path:
    return shared_test_fmu(tmp_path_factory, "feedthrough", 2)


def _scenario(ft: Path, events: str, tmp_path: Path, parse: bool = True):
    text = f"""
name = "events"
step = 0.1
stop_time = 1.0
connections = ["src.y -> f.float64_continuous_in"]
record = ["f.float64_continuous_out", "f.p_real_out", "f.int32_out"]
[components.src]
kind = "gain"
parameters = {{ offset = 1.0 }}
[components.f]
fmu = "{ft}"
{events}
"""
    path = tmp_path / "events.toml"
    path.write_text(text)
    return (parse_scenario(text, path) if parse else None), text


def _t(r, t):
    return int(np.argmin(np.abs(r.time - t)))


def test_a_parameter_set_and_an_input_held(ft, tmp_path):
    sc, _ = _scenario(ft, """
[[events]]
at = 0.5
set = { "f.p_real" = 4.0 }
[[events]]
name = "hold"
at = 0.3
override = { "f.float64_continuous_in" = 7.0, "f.int32_in" = 5 }
duration = 0.2
""", tmp_path)  # fmt: skip
    rows = {}
    for backend in ("python", "native"):
        r = cosim.simulate(sc, backend=backend)
        assert r.ok, r.error
        p, y, n = r["f.p_real_out"], r["f.float64_continuous_out"], r["f.int32_out"]
        k5, k3 = _t(r, 0.5), _t(r, 0.3)
        assert np.all(p[1 : k5 + 1] == 1.5) and np.all(p[k5 + 1 :] == 4.0)
        # held from the step at 0.3 to the one ending at 0.5, then the connection again
        assert np.all(y[k3 + 1 : k5 + 1] == 7.0) and np.all(y[k5 + 1 :] == 1.0)
        assert np.all(y[1 : k3 + 1] == 1.0)
        assert np.all(n[k3 + 1 : k5 + 1] == 5) and np.all(n[k5 + 1 :] == 0)  # unconnected
        rows[backend] = r.record.rows
        assert [(round(e[0], 9), e[1]) for e in r.events] == [
            (0.3, "hold"), (0.5, "override ended"), (0.5, "override ended"), (0.5, "event 1")]
    np.testing.assert_array_equal(rows["python"], rows["native"])


def test_a_condition_stops_the_run_and_the_folder_says_so(ft, tmp_path):
    sc, _ = _scenario(ft, """
[[events]]
at = 0.4
set = { "f.p_real" = 9.0 }
[[events]]
name = "too high"
when = "f.p_real_out > 8"
stop = true
""", tmp_path)  # fmt: skip
    r = cosim.simulate(sc, out=tmp_path / "run")
    assert r.ok and r.status == "stopped-by-event"
    assert r.time[-1] == pytest.approx(0.5)  # set before the step from 0.4, seen at 0.5
    meta = json.loads((tmp_path / "run" / "run.json").read_text())
    assert meta["status"] == "stopped-by-event" and "too high" in meta["error"]
    assert [e["event"] for e in meta["events"]] == ["event 1", "too high"]
    assert "f.p_real_out > 8 held; stop" in meta["events"][1]["what"]
    summary = (tmp_path / "run" / "summary.md").read_text()
    assert "## Events" in summary and "| 0.4 | event 1 | f.p_real = 9 |" in summary
    assert load_run(tmp_path / "run").events == meta["events"]


@pytest.mark.parametrize("entry, needle, key", [
    ('at = 0.5\nset = { "f.p_integer" = 3 }', "f.p_integer is a fixed parameter", "set"),
    ('at = 0.5\nset = { "f.nothing" = 3 }', "unknown parameter f.nothing", "set"),
    ('at = 0.5\noverride = { "f.int32_out" = 3 }', "f.int32_out is not a numeric input",
     "override"),
    ('at = 5.0\nstop = true', "outside the run [0, 1] s", "at"),
    ('when = "f.nothing > 1"\nstop = true', "unknown variable f.nothing", "when"),
    ('when = "f.p_real_out >> 1"\nstop = true', "OP number", "when"),
    ('at = 0.5\nduration = 1.0\nstop = true', "give override", "duration"),
])  # fmt: skip
def test_what_fmi_forbids_is_refused_before_the_run(ft, tmp_path, entry, needle, key):
    text = _scenario(ft, "[[events]]\n" + entry, tmp_path, parse=False)[1]
    line = next(i for i, t in enumerate(text.splitlines(), 1) if t.startswith(key))
    with pytest.raises(ScenarioError) as info:
        cosim.simulate(tmp_path / "events.toml")
    assert needle in str(info.value), str(info.value)
    assert info.value.line in (line, line - 1) or f"events.toml:{line}" in str(info.value)


def test_a_distributed_run_refuses_what_it_cannot_apply(ft, tmp_path):
    _scenario(ft, '[[events]]\nat = 0.5\nset = { "f.p_real" = 4.0 }', tmp_path)
    with pytest.raises(ValueError, match="a distributed run applies only overrides"):
        cosim.simulate(tmp_path / "events.toml", distributed=True)


def test_the_shipped_motor_fault_strikes_at_mid_mission():
    """quad_cube_motor_fault: motor 3's propeller falls to 60 % at t = 17 s; until then the
    run is quad_cube's own, bit for bit, and the fault shows after."""
    fault = cosim.simulate("quad_cube_motor_fault", backend="native", stop_time=20.0)
    calm = cosim.simulate("quad_cube", backend="native", stop_time=20.0)
    assert [(e[0], e[1]) for e in fault.events] == [(17.0, "propeller 3 damaged")]
    k = _t(fault, 17.0)
    for name in ("body.x", "body.z", "motor_3.omega"):
        np.testing.assert_array_equal(fault[name][: k + 1], calm[name][: k + 1])
        assert not np.array_equal(fault[name][k + 1 :], calm[name][k + 1 :])
    # a short run ends before the fault: nothing fires
    assert cosim.simulate("quad_cube_motor_fault", backend="native", stop_time=1.0).events == []
