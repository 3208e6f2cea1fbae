"""Algebraic loops judged by the FMUs' declared dependencies, not by the component graph.

A cycle of direct (``->``) connections is a real algebraic loop only when, at every component on
it, the output that leaves depends directly on the input that arrived (the model structure's
``dependencies``). Gauss-Seidel refuses a real loop in one line naming its connections and steps
any other cycle in the scenario's order: the component listed first takes the cycle's value of
the last communication point (``cosim.spec.stepping_order``), the rest the values just computed.
Jacobi runs a real loop with a one-step lag and says so. Checked on the project's ``gain`` (its
output declares ``dependencies=""``: it changes only in the step) and the feedthrough test model
(each output depends on its own input only).

Analytic anchor: two gains y1 = k1 u1 + o1, y2 = k2 u2 + o2 in a loop. Gauss-Seidel (g1 first):
y1[k+1] = k1 y2[k] + o1, y2[k+1] = k2 y1[k+1] + o2; Jacobi: y2[k+1] = k2 y1[k] + o2.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import shared_test_fmu

from cosim.fmi import resolve_fmus, validate_with_fmus
from cosim.run import RunSession
from cosim.run.wiring import Wiring
from cosim.spec import ScenarioError, parse_scenario, stepping_order

K1, O1, K2, O2 = 0.5, 1.0, -0.8, 0.25

GAINS = f"""
name = "gain_loop"
step = 0.1
stop_time = 1.0
coupling = "{{coupling}}"
connections = ["g1.y -> g2.u", "g2.y -> g1.u"]
record = ["g1.y", "g2.y"]
[components.g1]
kind = "gain"
parameters = {{{{ k = {K1}, offset = {O1} }}}}
[components.g2]
kind = "gain"
parameters = {{{{ k = {K2}, offset = {O2} }}}}
"""


@pytest.fixture(scope="module")
def feedthrough(tmp_path_factory) -> Path:
    return shared_test_fmu(tmp_path_factory, "feedthrough", 2)


def _through(fmu: Path, connections: list[str], coupling: str = "gauss-seidel") -> str:
    conns = ", ".join(f'"{c}"' for c in connections)
    return f"""
name = "ft_loop"
step = 0.1
stop_time = 0.3
coupling = "{coupling}"
connections = [{conns}]
[components.a]
fmu = "{fmu}"
parameters = {{ float64_discrete_in = 2.0 }}
[components.b]
fmu = "{fmu}"
"""


def test_a_cycle_of_state_outputs_steps_in_scenario_order(tmp_path):
    """Two gains (dependencies="") in a Gauss-Seidel cycle: no loop, g1 takes g2's last value;
    the recurrences hold exactly in every backend (the nodes order it as the master does), and
    Jacobi's differ as they should."""
    path = tmp_path / "g.toml"  # the nodes read the scenario from its file
    path.write_text(GAINS.format(coupling="gauss-seidel"))
    sc = parse_scenario(path.read_text(), path)
    levels, lagged = stepping_order(sc)
    assert levels == [["g1"], ["g2"]] and lagged == {1}  # "g2.y -> g1.u" reads t_k
    w = Wiring.from_scenario(sc)
    assert w.lagged == [(0, 0)] and w.sources[0] == [(1, 0, True)]
    assert w.sources[1] == [(0, 0, False)]
    runs = {}
    for backend, distributed in (("python", False), ("native", False), ("python", True)):
        with RunSession(sc) as s:
            assert s.notes == []
            r = s.run(publish_every=0, backend=backend, distributed=distributed)
        assert r.ok, r.error
        runs[backend, distributed] = (r.column("g1.y"), r.column("g2.y"))
    y1, y2 = runs["python", False]
    assert len(y1) == 11
    np.testing.assert_array_equal(y1[1:], K1 * y2[:-1] + O1)
    np.testing.assert_array_equal(y2[1:], K2 * y1[1:] + O2)
    for other in (runs["native", False], runs["python", True]):  # the C loop, the nodes
        for a, b in zip(runs["python", False], other, strict=True):
            np.testing.assert_array_equal(a, b)
    jac = parse_scenario(GAINS.format(coupling="jacobi"), tmp_path / "j.toml")
    with RunSession(jac) as s:
        r = s.run(publish_every=0)
    j1, j2 = r.column("g1.y"), r.column("g2.y")
    np.testing.assert_array_equal(j1[1:], K1 * j2[:-1] + O1)
    np.testing.assert_array_equal(j2[1:], K2 * j1[:-1] + O2)
    assert not np.array_equal(j2, y2)


def test_the_first_listed_component_of_a_cycle_steps_first(tmp_path):
    """The order is the scenario's: listing g2 first makes g2 take g1's last value; a component
    downstream of the cycle (g3, listed before both) is not lagged: only the cycle is broken."""
    text = """
name = "order"
step = 0.1
stop_time = 0.2
coupling = "gauss-seidel"
connections = ["g1.y -> g2.u", "g2.y -> g1.u", "g1.y -> g3.u"]
[components.g3]
kind = "gain"
[components.g2]
kind = "gain"
[components.g1]
kind = "gain"
"""
    sc = parse_scenario(text, tmp_path / "g.toml")
    assert stepping_order(sc) == ([["g2"], ["g1"], ["g3"]], frozenset({0}))


def test_a_real_loop_is_refused_naming_its_connections(feedthrough, tmp_path):
    conns = ["a.float64_continuous_out -> b.float64_continuous_in",
             "b.float64_continuous_out -> a.float64_continuous_in"]  # fmt: skip
    text = _through(feedthrough, conns)
    sc = parse_scenario(text, tmp_path / "loop.toml")
    with pytest.raises(ScenarioError) as info:
        validate_with_fmus(sc, resolve_fmus(sc))
    msg = str(info.value)
    line = next(i for i, t in enumerate(text.splitlines(), 1) if t.startswith("connections"))
    assert msg.startswith(f"{tmp_path / 'loop.toml'}:{line}: algebraic loop without a delay")
    assert all(f"'{c}'" in msg for c in conns) and "'~>'" in msg
    # one delayed connection breaks it: Gauss-Seidel runs, b after a
    ok = parse_scenario(_through(feedthrough, [conns[0], conns[1].replace("->", "~>")]),
                        tmp_path / "ok.toml")  # fmt: skip
    with RunSession(ok) as s:
        assert s.notes == []
        assert s.run(publish_every=0).ok


def test_jacobi_runs_a_real_loop_with_a_warning(feedthrough, tmp_path):
    conns = ["a.float64_continuous_out -> b.float64_continuous_in",
             "b.float64_continuous_out -> a.float64_continuous_in"]  # fmt: skip
    sc = parse_scenario(_through(feedthrough, conns, "jacobi"), tmp_path / "j.toml")
    with RunSession(sc) as s:
        assert len(s.notes) == 1
        note = s.notes[0]
        assert f"{tmp_path / 'j.toml'}:" in note and "algebraic loop" in note
        assert "one-step lag" in note and conns[0] in note and conns[1] in note
        assert s.run(publish_every=0).ok


def test_dependencies_are_followed_per_output(feedthrough, tmp_path):
    """a -> b -> a through b's discrete output, which depends on b's discrete input only: the
    component cycle is no loop. Gauss-Seidel runs it (a first, reading b's last value) and the
    value a sets passes through b's discrete channel in the same step."""
    conns = ["a.float64_discrete_out -> b.float64_discrete_in",
             "b.float64_discrete_out -> a.float64_continuous_in"]  # fmt: skip
    text = _through(feedthrough, conns).replace('name = "ft_loop"', 'name = "ft_loop"\n'
                                                'record = ["a.float64_continuous_out"]')
    sc = parse_scenario(text, tmp_path / "ok.toml")
    with RunSession(sc) as s:
        r = s.run(publish_every=0)
    assert r.ok, r.error
    # a's discrete 2.0 reaches b and comes back into a's continuous channel
    np.testing.assert_array_equal(r.column("a.float64_continuous_out"), 2.0)
