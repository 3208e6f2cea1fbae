"""Tiny FMI 2.0 co-simulation FMUs for the master, node, bus and SSP tests.

Built once per session from pythonfmu slave classes: a sine source, an integrator, a gain and a
faulty pass-through (fails or hangs on request). Each has a unique script name (pythonfmu FMUs
whose scripts share a module name collide in one process). The tests of this file check the
fixtures themselves against their closed forms.
"""

from __future__ import annotations

import math
import shutil
import zipfile
from pathlib import Path

import pytest

SLAVES = {
    "cosim_fx_sine": '''
import math
from pythonfmu import Fmi2Slave, Fmi2Causality, Fmi2Variability, Fmi2Initial, Real


class cosim_fx_sine(Fmi2Slave):
    """y = a sin(w t) at the end of each step."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.a = 1.0
        self.w = 1.0
        self.y = 0.0
        self.register_variable(Real("a", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))
        self.register_variable(Real("w", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))
        self.register_variable(Real("y", causality=Fmi2Causality.output,
                                    initial=Fmi2Initial.exact))

    def do_step(self, t, h):
        self.y = self.a * math.sin(self.w * (t + h))
        return True
''',
    "cosim_fx_integrator": '''
from pythonfmu import Fmi2Slave, Fmi2Causality, Fmi2Variability, Fmi2Initial, Real


class cosim_fx_integrator(Fmi2Slave):
    """dy/dt = k u, u held over the step (exact for a constant input): y += k u h."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.k = 1.0
        self.y0 = 0.0
        self.u = 0.0
        self.y = 0.0
        self.register_variable(Real("k", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))
        self.register_variable(Real("y0", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output,
                                    initial=Fmi2Initial.exact))

    def exit_initialization_mode(self):
        self.y = self.y0

    def do_step(self, t, h):
        self.y += self.k * self.u * h
        return True
''',
    "cosim_fx_gain": '''
from pythonfmu import Fmi2Slave, Fmi2Causality, Fmi2Variability, Fmi2Initial, Real


class cosim_fx_gain(Fmi2Slave):
    """y = k u (the input held over the step)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.k = 1.0
        self.u = 0.0
        self.y = 0.0
        self.register_variable(Real("k", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output,
                                    initial=Fmi2Initial.exact))

    def do_step(self, t, h):
        self.y = self.k * self.u
        return True
''',
    "cosim_fx_faulty": '''
import time
from pythonfmu import Fmi2Slave, Fmi2Causality, Fmi2Variability, Fmi2Initial, Real


class cosim_fx_faulty(Fmi2Slave):
    """y = u; doStep fails from t >= fail_at, sleeps for hang_for s once t >= hang_at."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.fail_at = 1e300
        self.hang_at = 1e300
        self.hang_for = 3600.0
        self.u = 0.0
        self.y = 0.0
        for name in ("fail_at", "hang_at", "hang_for"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.tunable))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output,
                                    initial=Fmi2Initial.exact))

    def do_step(self, t, h):
        if t >= self.hang_at:
            time.sleep(self.hang_for)
        if t >= self.fail_at:  # an error (pythonfmu makes False a Discard + terminated)
            raise RuntimeError(f"failing at t = {t}")
        self.y = self.u
        return True
''',
}

#: units written into the model descriptions (pythonfmu 0.7 has no unit attribute)
UNITS = {"cosim_fx_integrator": {"y": "m"}, "cosim_fx_gain": {"u": "V"}}


def _add_units(fmu: Path, units: dict[str, str]) -> None:
    tmp = fmu.with_suffix(".tmp")
    with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                text = data.decode()
                for var, unit in units.items():
                    head = f'name="{var}"'
                    i = text.index(head)
                    j = text.index("<Real", i)
                    text = text[: j + 5] + f' unit="{unit}"' + text[j + 5 :]
                defs = "".join(f'<Unit name="{u}"/>' for u in sorted(set(units.values())))
                for anchor in ("<LogCategories", "<DefaultExperiment", "<ModelVariables"):
                    if anchor in text:
                        k = text.index(anchor)
                        text = text[:k] + f"<UnitDefinitions>{defs}</UnitDefinitions>" + text[k:]
                        break
                data = text.encode()
            zout.writestr(item, data)
    tmp.replace(fmu)


def build_fixture_fmus(out_dir: Path) -> dict[str, Path]:
    """Build the fixture FMUs into ``out_dir``; returns short name -> .fmu path."""
    from pythonfmu import FmuBuilder

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    src = out_dir / "src"
    src.mkdir(exist_ok=True)
    paths = {}
    for name, code in SLAVES.items():
        fmu = out_dir / f"{name}.fmu"
        if not fmu.exists():
            script = src / f"{name}.py"
            script.write_text(code)
            built = Path(FmuBuilder.build_FMU(script, dest=out_dir))
            if built != fmu:
                shutil.move(built, fmu)
            if name in UNITS:
                _add_units(fmu, UNITS[name])
        paths[name.removeprefix("cosim_fx_")] = fmu
    return paths


#: a closed loop: sine -> gain -> integrator, integrator ~> gain is not used; instead the
#: integrator output feeds a second gain whose output is recorded.
LOOP_SCENARIO = """
name = "fixture_loop"
step = {step}
stop_time = {stop}
coupling = "{coupling}"
output = "{out}"
connections = [
  "src.y -> amp.u",
  "amp.y -> integ.u",
  "integ.y {arrow} fb.u",
]

[bus]
publish_every = {every}

[components.src]
fmu = "{fmus}/cosim_fx_sine.fmu"
parameters = {{ a = 2.0, w = 3.0 }}

[components.amp]
fmu = "{fmus}/cosim_fx_faulty.fmu"
parameters = {{ fail_at = {fail_at}, hang_at = {hang_at} }}

[components.integ]
fmu = "{fmus}/cosim_fx_integrator.fmu"
parameters = {{ k = 0.5, y0 = 1.0 }}

[components.fb]
fmu = "{fmus}/cosim_fx_integrator.fmu"
parameters = {{ k = -1.0, y0 = 0.0 }}

[summary]
reference = ["src.y"]
flown = ["amp.y"]
"""


def loop_scenario_text(fmus: Path, out: Path, **kw) -> str:
    args = dict(step=0.01, stop=1.0, coupling="jacobi", arrow="->", every=10)
    args.update(fail_at=1e300, hang_at=1e300)
    args.update(kw)
    return LOOP_SCENARIO.format(fmus=Path(fmus).as_posix(), out=Path(out).as_posix(), **args)


def loop_scenario(fmus: dict[str, Path], tmp_path: Path, **kw):
    """The loop scenario (``loop_scenario_text``) written to ``tmp_path/loop.toml`` and parsed."""
    from cosim.spec import parse_scenario

    text = loop_scenario_text(fmus["sine"].parent, tmp_path / "out", **kw)
    path = tmp_path / "loop.toml"
    path.write_text(text)
    return parse_scenario(text, path)


@pytest.fixture(scope="session")
def fixture_fmus(tmp_path_factory) -> dict[str, Path]:
    return build_fixture_fmus(tmp_path_factory.mktemp("fixture_fmus"))


def test_fixture_sine_and_integrator_follow_closed_form(fixture_fmus):
    from fmpy import simulate_fmu

    res = simulate_fmu(
        str(fixture_fmus["sine"]),
        stop_time=1.0,
        step_size=0.1,
        output_interval=0.1,
        start_values={"a": 2.0, "w": 3.0},
    )
    for t, y in zip(res["time"], res["y"], strict=True):
        if t > 0:
            assert y == pytest.approx(2.0 * math.sin(3.0 * t), abs=1e-12)
    res = simulate_fmu(
        str(fixture_fmus["integrator"]),
        stop_time=1.0,
        step_size=0.1,
        output_interval=0.1,
        start_values={"k": 0.5, "y0": 1.0},
        input=__import__("numpy").array(
            [(0.0, 2.0), (1.0, 2.0)], dtype=[("time", float), ("u", float)]
        ),
    )
    assert res["y"][-1] == pytest.approx(1.0 + 0.5 * 2.0 * 1.0, abs=1e-9)
