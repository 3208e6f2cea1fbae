"""SSP export: a valid SSP 1.0 archive that FMPy's own SSP master runs to the same numbers."""

from __future__ import annotations

import subprocess
import sys
import zipfile

import numpy as np
import pytest
from test_master_fixtures import fixture_fmus, loop_scenario_text  # noqa: F401

from cosim.fmi import resolve_fmus
from cosim.run import LocalBackend, Master
from cosim.spec import load_scenario, parse_scenario, shipped_scenarios
from cosim.ssp import export_ssp, parameter_set, simulate_with_fmpy, ssv_entry


def _compare_with_fmpy(sc, paths, ssp):
    """FMPy's master: Jacobi, inputs start at 0, row i = outputs after the step from t_i."""
    export_ssp(sc, paths, ssp)
    ours = Master(sc, LocalBackend(sc, paths), initial_inputs="zero").run()
    assert ours.ok, ours.error
    theirs = simulate_with_fmpy(ssp, sc.stop_time, sc.step)
    n = min(len(theirs), sc.n_steps)
    assert n >= sc.n_steps - 1
    np.testing.assert_allclose(theirs["time"][:n], ours.data[:n, 0], atol=1e-9)
    for col in ours.columns:
        scale = max(1.0, float(np.max(np.abs(ours.column(col)))))
        np.testing.assert_allclose(
            theirs[col][:n], ours.column(col)[1 : n + 1], rtol=0, atol=1e-9 * scale, err_msg=col
        )
    return ours, theirs


def test_fixture_loop_matches_fmpy_ssp_master(fixture_fmus, tmp_path):  # noqa: F811
    text = loop_scenario_text(fixture_fmus["sine"].parent, tmp_path / "out")
    sc = parse_scenario(text, tmp_path / "loop.toml")
    ssp = tmp_path / "loop.ssp"
    ours, _ = _compare_with_fmpy(sc, resolve_fmus(sc), ssp)
    with zipfile.ZipFile(ssp) as z:
        names = set(z.namelist())
        assert {"SystemStructure.ssd", ssv_entry("src")} <= names
        # one copy of the integrator FMU for its two instances
        assert sum(n.endswith(".fmu") for n in names) == 3
    from fmpy.ssp.ssd import read_ssd

    ssd = read_ssd(str(ssp))  # validates against the SSP 1.0 schema
    assert [c.name for c in ssd.system.elements] == ["src", "amp", "integ", "fb"]
    # the parameter values reached the FMUs: the sine has amplitude 2
    assert np.max(np.abs(ours.column("src.y"))) == pytest.approx(2.0, rel=1e-3)


def test_crane_scenario_matches_fmpy_ssp_master(tmp_path):
    """The crane under the trajectory FMU's default mission (the cube, scaled to the crane:
    FMPy's SSP master sets Real, Integer and Boolean parameters only, not the String of the
    scenario's plan)."""
    import re

    text = shipped_scenarios()["crane_smooth"].read_text()
    numeric = "parameters = { mission_scale = 0.01 }\n"
    text, count = re.subn(r"parameters\.plan = '''.*?'''\n", numeric, text, flags=re.S)
    assert count == 1
    sc = parse_scenario(text, tmp_path / "crane.toml").with_overrides(stop_time=2.0)
    ours, theirs = _compare_with_fmpy(sc, resolve_fmus(sc), tmp_path / "crane.ssp")
    assert np.max(np.abs(theirs["crane.x_rail"])) > 0  # it moved


def test_cli_export_ssp(tmp_path):
    out = tmp_path / "quad.ssp"
    proc = subprocess.run(
        [sys.executable, "-m", "cosim.cli", "export-ssp", "quad_cube", str(out)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr

    scenario = load_scenario(shipped_scenarios()["quad_cube"])
    n_comp, n_conn = len(scenario.components), len(scenario.connections)
    assert f"{n_comp} components, {n_conn} connections" in proc.stdout
    from fmpy.ssp.ssd import read_ssd

    ssd = read_ssd(str(out))
    assert len(ssd.system.connections) == n_conn
    params = {p.name: p.value for p in parameter_set(out).parameters}
    # the mission is the FMU's start value: left out, so that FMPy (no Strings) takes the set
    assert "trajectory.mission" not in params and scenario.component("trajectory").parameters[
        "mission"] == "cube"  # fmt: skip
    traj = next(c for c in ssd.system.elements if c.name == "trajectory")
    with zipfile.ZipFile(out) as z, z.open(traj.source) as f:
        from fmpy import read_model_description

        md = read_model_description(f)
    assert next(v for v in md.modelVariables if v.name == "mission").start == "cube"
    from cosim.models.multirotor import x500

    # the motors start at hover: sqrt(m g / (4 k_T))
    assert float(params["motor_1.omega0"]) == pytest.approx(x500().hover_omega(), rel=1e-9)
    bad = subprocess.run(
        [sys.executable, "-m", "cosim.cli", "export-ssp", "quad_cube", str(tmp_path / "x.zip")],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert bad.returncode == 2 and "must end in .ssp" in bad.stderr


def test_quad_cube_runs_in_fmpy_with_the_parameter_set_alone(tmp_path):
    """No wrapper: the controller holds a level attitude on FMPy's zero inputs, the mission is
    the trajectory FMU's start value; FMPy matches this master with zero initial inputs."""
    sc = load_scenario("quad_cube").with_overrides(stop_time=1.0)
    ssp = tmp_path / "quad.ssp"
    ours, theirs = _compare_with_fmpy(sc, resolve_fmus(sc), ssp)
    assert {p.type for p in parameter_set(ssp).parameters} <= {"Real", "Integer", "Boolean"}
    # the quad took off along the cube's first edge (the mission did play)
    assert np.max(np.abs(theirs["trajectory.z"] - theirs["trajectory.z"][0])) > 1e-3
