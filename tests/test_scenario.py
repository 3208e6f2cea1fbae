"""Scenario parsing and validation: shipped scenarios, line-numbered errors."""

from __future__ import annotations

import subprocess
import sys

import pytest
from test_master_fixtures import fixture_fmus, loop_scenario_text  # noqa: F401

from cosim.fmi import resolve_fmus, validate_with_fmus
from cosim.spec import (
    KeyLocator,
    ScenarioError,
    load_scenario,
    order_levels,
    parse_scenario,
    shipped_scenarios,
    stepping_order,
)


def line_of(text: str, needle: str) -> int:
    """1-based line of the first line containing ``needle`` (independent of the locator)."""
    for n, line in enumerate(text.splitlines(), 1):
        if needle in line:
            return n
    raise AssertionError(f"{needle!r} not in text")


def test_shipped_scenarios_parse_and_name_their_structure():
    shipped = shipped_scenarios()
    assert {"quad_cube", "hexa_cube", "crane_smooth"} <= set(shipped)
    quad = load_scenario()  # the default
    assert quad.name == "quad_cube"
    assert quad.stop_time == 34.0 and quad.step == 0.001
    names = [c.name for c in quad.components]
    assert names == ["trajectory", "controller", "motor_1", "motor_2", "motor_3", "motor_4", "body"]
    hexa = load_scenario("hexa_cube")
    assert sum(c.kind == "bldc_motor" for c in hexa.components) == 6
    # every controller input of the quad is driven exactly once
    from cosim.models.controller import GeometricController
    from cosim.models.multirotor import x500

    expected = set(GeometricController(airframe=x500()).input_names)
    driven = [c.input for c in quad.inputs_of("controller")]
    assert len(driven) == len(set(driven)) and set(driven) == expected


def test_shipped_scenarios_validate_against_the_real_fmus():
    for name in ("quad_cube", "hexa_cube", "crane_smooth"):
        sc = load_scenario(name)
        validate_with_fmus(sc, resolve_fmus(sc))


def test_key_locator_finds_tables_inline_keys_and_array_elements():
    text = """# comment
name = "x"   # trailing "quoted # hash"
connections = [
  "a.y -> b.u",  # one
  "b.y -> a.u",
]
[components.a]
kind = "bldc_motor"
parameters = { R_e = 0.1, "inertia[1]" = 2 }
"""
    loc = KeyLocator(text)
    assert loc.line(("name",)) == 2
    assert loc.line(("connections", 0)) == 4
    assert loc.line(("connections", 1)) == 5
    assert loc.line(("components", "a")) == 7
    assert loc.line(("components", "a", "kind")) == 8
    assert loc.line(("components", "a", "parameters", "R_e")) == 9
    assert loc.line(("components", "a", "parameters", "inertia[1]")) == 9
    assert loc.line(("components", "a", "parameters", "unknown")) == 9  # falls back


@pytest.fixture
def loop_text(fixture_fmus, tmp_path):  # noqa: F811
    return loop_scenario_text(fixture_fmus["sine"].parent, tmp_path)


def _error(text: str, fmus_check: bool = False) -> ScenarioError:
    with pytest.raises(ScenarioError) as info:
        sc = parse_scenario(text, "bad.toml")
        if fmus_check:
            validate_with_fmus(sc, resolve_fmus(sc))
    return info.value


def test_unknown_component_in_connection_names_its_line(loop_text):
    text = loop_text.replace('"amp.y -> integ.u"', '"amp.y -> nowhere.u"')
    err = _error(text)
    assert err.line == line_of(text, "nowhere.u")
    assert "unknown component 'nowhere'" in str(err)
    assert str(err).startswith(f"bad.toml:{err.line}: ")


def test_unknown_variable_names_its_line(loop_text):
    text = loop_text.replace('"amp.y -> integ.u"', '"amp.y -> integ.speed"')
    err = _error(text, fmus_check=True)
    assert err.line == line_of(text, "integ.speed")
    assert "unknown input integ.speed" in str(err)
    text = loop_text.replace("a = 2.0, w = 3.0", "a = 2.0, omega = 3.0")
    err = _error(text, fmus_check=True)
    assert err.line == line_of(text, "omega = 3.0")
    assert "unknown parameter src.omega" in str(err)


def test_type_and_unit_mismatches_name_their_line(loop_text, fixture_fmus):  # noqa: F811
    text = loop_text.replace("k = 0.5, y0 = 1.0", 'k = "fast", y0 = 1.0')
    err = _error(text, fmus_check=True)
    assert err.line == line_of(text, 'k = "fast"')
    assert "type mismatch" in str(err) and "integ.k is Real" in str(err)
    # the integrator's output is in m, the gain's input in V
    gain = fixture_fmus["gain"].as_posix()
    text = loop_text.replace('"integ.y -> fb.u"', '"integ.y -> g.u"')
    text += f'\n[components.g]\nfmu = "{gain}"\n'
    err = _error(text, fmus_check=True)
    assert err.line == line_of(text, '"integ.y -> g.u"')
    assert "unit mismatch" in str(err) and "in m" in str(err) and "in V" in str(err)


def test_a_gauss_seidel_cycle_is_broken_in_scenario_order(loop_text):
    """A cycle of direct connections parses: its first listed component steps first, reading
    the cycle from the last communication point (whether it is a real algebraic loop is the
    FMUs' to say: tests/test_algebraic_loops.py)."""
    text = loop_text.replace('coupling = "jacobi"', 'coupling = "gauss-seidel"')
    text = text.replace('"integ.y -> fb.u",', '"integ.y -> fb.u",\n  "fb.y -> amp.u2",')
    sc = parse_scenario(text, "loop.toml")
    lagged = [i for i, c in enumerate(sc.connections) if str(c) == "fb.y -> amp.u2"]
    assert stepping_order(sc) == ([["src"], ["amp"], ["integ"], ["fb"]], frozenset(lagged))
    # one delayed connection breaks the loop; Jacobi needs none (every connection is delayed)
    ok = parse_scenario(text.replace('"fb.y -> amp.u2"', '"fb.y ~> amp.u2"'), "ok.toml")
    assert stepping_order(ok) == ([["src"], ["amp"], ["integ"], ["fb"]], frozenset())
    jac = parse_scenario(text.replace('coupling = "gauss-seidel"', 'coupling = "jacobi"'))
    assert order_levels(jac) == [["src", "amp", "integ", "fb"]]


@pytest.mark.parametrize(
    "old, new, needle, words",
    [
        ("step = 0.01", "step = -0.01", "step = -0.01", "step must be a finite number > 0"),
        ('coupling = "jacobi"', 'coupling = "newton"', "newton", "coupling must be one of"),
        ("[bus]", "[bus]\nport = 3", "port = 3", "unknown key 'port' in bus"),
        ('"src.y -> amp.u",', '"src.y => amp.u",', "=>", "malformed connection"),
        ('"integ.y -> fb.u",', '"integ.y -> fb.u",\n  "src.y -> fb.u",', '"src.y -> fb.u"',
         "already driven"),
        ("stop_time = 1.0", "stop_time = 1.005", "stop_time", "whole number of steps"),
        ("publish_every = 10", "publish_every = -1", "publish_every", "integer >= 0"),
        ("publish_every = 10", "publish_every = 10\nhistory = 1.5", "history", "bus.history"),
        ('[components.src]', '[components.src]\nspeed = 1', "speed = 1", "unknown key 'speed'"),
        ('reference = ["src.y"]', 'reference = ["src.y", "amp.y"]', "flown", "same length"),
    ],
)  # fmt: skip
def test_malformed_scenarios_give_line_numbered_errors(loop_text, old, new, needle, words):
    assert old in loop_text
    text = loop_text.replace(old, new, 1)
    err = _error(text)
    assert words in str(err)
    assert err.line == line_of(text, needle)


def test_toml_syntax_error_keeps_its_line(loop_text):
    lines = loop_text.splitlines()
    n = line_of(loop_text, "[components.integ]")
    lines[n - 1] = "[components.integ"
    err = _error("\n".join(lines))
    assert err.line == n and "TOML syntax" in str(err)


def test_cosim_run_reports_a_malformed_scenario_in_one_line(loop_text, tmp_path):
    text = loop_text.replace('"amp.y -> integ.u"', '"amp.y -> nowhere.u"')
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    proc = subprocess.run(
        [sys.executable, "-m", "cosim.cli", "run", str(bad), "--no-progress"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    err_lines = proc.stderr.strip().splitlines()
    assert len(err_lines) == 1
    assert f"bad.toml:{line_of(text, 'nowhere.u')}: unknown component 'nowhere'" in err_lines[0]


def test_overrides_are_validated():
    sc = load_scenario("crane_smooth")
    assert sc.with_overrides(stop_time=0.5).n_steps == 500
    with pytest.raises(ValueError, match="stop_time"):
        sc.with_overrides(stop_time=-1.0)
    with pytest.raises(ValueError, match="coupling"):
        sc.with_overrides(coupling="euler")
    with pytest.raises(ValueError, match="scenario must be a TOML, .ssp or .ssd file or one of"):
        load_scenario("no_such_scenario")
