"""Build the project's own test FMUs (FMI 2.0 and 3.0, model exchange and co-simulation).

Each model is one C99 file, ``fmus/testmodels/<model>/model.c``, over the shared layer in
``fmus/testmodels/common/`` (``model.h``: the model API; ``engine.c``: evaluation, events and
the co-simulation step; ``fmi2_front.c`` / ``fmi3_front.c``: every FMI function). The
variables of every model are the Python table :data:`SPECS` below: it writes both
``modelDescription.xml`` files and the C header ``model_config.h`` (value references, numbers
of states and event indicators, the CS internal step) plus ``model_vars.c`` (the variable table
the layer checks get/set calls against), so the C code and the descriptions cannot disagree.

``build_test_fmu(model, fmi_version, out_dir)`` compiles with the system C compiler (``$CC``
or ``cc``, :data:`CFLAGS`) and zips ``out_dir/<name>.fmu``; it reuses an existing FMU whose
recorded hash of sources and options (``<name>.fmu.sha256``) is the same. Builds happen in a
temporary folder inside ``out_dir`` (never in TMPDIR) and the FMU is renamed into place.

The C sources stay in the checkout's ``fmus/testmodels/`` (:func:`cosim._csources.c_root`);
this module is not in the wheel (test FMUs: only a checkout's test suite builds them).

``python -m cosim.fmus.testmodels.build OUT_DIR`` builds every model for FMI 2.0 and 3.0.
"""

from __future__ import annotations

import argparse
import functools
import hashlib
import os
import shutil
import subprocess
import tempfile
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

from cosim._csources import FMUS

#: the C sources of the test FMUs (``fmus/testmodels/`` of the checkout)
HERE = FMUS / "testmodels"
COMMON = HERE / "common"
#: the FMI headers of the repository the layer includes (by relative path)
FMI_HEADERS = (FMUS / "fmi2" / "fmi2.h", FMUS / "fmi2" / "fmi2_me.h", FMUS / "fmi3" / "fmi3.h")
#: compiler flags: C99, warnings are errors, no FMA contraction, no fast-math
CFLAGS = (
    "-std=c99", "-Wall", "-Wextra", "-Werror", "-ffp-contract=off", "-O2", "-fPIC", "-shared",
    "-fvisibility=hidden",
)  # fmt: skip
LIBS = ("-lm",)
#: the binaries folder of each FMI version (Linux x86-64)
PLATFORM = {2: "linux64", 3: "x86_64-linux"}
INTERFACES = ("me", "cs")
ZIP_TIME = (1980, 1, 1, 0, 0, 0)
GENERATION_TOOL = "cosim cosim.fmus.testmodels.build"

#: FMI 3 type -> FMI 2 type (the types FMI 2 has)
FMI2_TYPES = {
    "Float64": "Real", "Int32": "Integer", "Boolean": "Boolean", "String": "String",
    "Enumeration": "Enumeration",
}  # fmt: skip
C_TYPES = {
    "Float32": "TYPE_FLOAT32", "Float64": "TYPE_FLOAT64", "Int8": "TYPE_INT8",
    "UInt8": "TYPE_UINT8", "Int16": "TYPE_INT16", "UInt16": "TYPE_UINT16",
    "Int32": "TYPE_INT32", "UInt32": "TYPE_UINT32", "Int64": "TYPE_INT64",
    "UInt64": "TYPE_UINT64", "Boolean": "TYPE_BOOLEAN", "String": "TYPE_STRING",
    "Enumeration": "TYPE_ENUMERATION",
}  # fmt: skip
#: unit -> its SI base-unit exponents
UNITS = {
    "m": {"m": 1}, "m/s": {"m": 1, "s": -1}, "m/s2": {"m": 1, "s": -2}, "s": {"s": 1},
    "1/s": {"s": -1},
}  # fmt: skip
#: the enumeration type of the feedthrough model
OPTIONS = ("Options", ("Option 1", "Option 2", "Option 3"))
LOG_CATEGORIES = {
    "logEvents": "events (time, state and termination), with debug logging on",
    "logStatusWarning": "warnings (always logged)",
    "logStatusError": "errors (always logged)",
    "logAll": "everything",
}


class BuildError(RuntimeError):
    """Compiling or packaging a test FMU failed; the message has the compiler's output."""


@dataclass(frozen=True)
class Var:
    """One model variable. ``type`` is the FMI 3 type (Float64, Int32, ..., Enumeration);
    FMI 2 has the Float64 (Real), Int32 (Integer), Boolean, String and Enumeration ones.
    ``derivative``: the name of the state this is the derivative of. ``depends``: for outputs
    and derivatives, the names of the inputs/states they depend on (None: not declared, which
    means on everything). ``option``: declared only with that builder option."""

    vr: int
    name: str
    type: str
    causality: str
    variability: str
    initial: str | None = None
    start: object = None
    unit: str | None = None
    description: str = ""
    derivative: str | None = None
    depends: tuple[str, ...] | None = None
    dims: tuple[int, ...] = ()
    option: str | None = None

    @property
    def fmi2(self) -> bool:
        return self.type in FMI2_TYPES and not self.dims

    @property
    def effective_initial(self) -> str | None:
        if self.causality in ("input", "independent"):
            return None
        if self.initial is not None:
            return self.initial
        if self.causality == "parameter" or self.variability == "constant":
            return "exact"
        return "calculated"

    @property
    def size(self) -> int:
        n = 1
        for d in self.dims:
            n *= d
        return n


@dataclass(frozen=True)
class ModelSpec:
    name: str
    description: str
    variables: tuple[Var, ...]
    #: CS internal forward-Euler step (s); 0: one internal step per communication step
    fixed_step: float
    #: (startTime, stopTime, stepSize) of the DefaultExperiment
    experiment: tuple[float, float, float]
    event_indicators: tuple[str, ...] = ()
    options: tuple[str, ...] = ()

    def var(self, name: str) -> Var:
        return next(v for v in self.variables if v.name == name)


def _f64(vr, name, causality, variability, **kw) -> Var:
    return Var(vr, name, "Float64", causality, variability, **kw)


def _feedthrough_vars() -> tuple[Var, ...]:
    out: list[Var] = [
        _f64(1, "float64_continuous_in", "input", "continuous", start=0.0),
        _f64(2, "float64_continuous_out", "output", "continuous",
             depends=("float64_continuous_in",)),
        _f64(3, "float64_discrete_in", "input", "discrete", start=0.0),
        _f64(4, "float64_discrete_out", "output", "discrete", depends=("float64_discrete_in",)),
        Var(5, "float32_continuous_in", "Float32", "input", "continuous", start=0.0),
        Var(6, "float32_continuous_out", "Float32", "output", "continuous",
            depends=("float32_continuous_in",)),
    ]  # fmt: skip
    vr = 7
    for t in ("Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64",
              "Boolean", "String", "Enumeration"):  # fmt: skip
        base = {"Enumeration": "enum"}.get(t, t.lower())
        start = {"Boolean": False, "String": "", "Enumeration": 1}.get(t, 0)
        out.append(Var(vr, f"{base}_in", t, "input", "discrete", start=start))
        out.append(Var(vr + 1, f"{base}_out", t, "output", "discrete", depends=(f"{base}_in",)))
        vr += 2
    for t, name, variability, start in (
        ("Float64", "p_real", "tunable", 1.5),
        ("Int32", "p_integer", "fixed", 7),
        ("Boolean", "p_boolean", "tunable", True),
        ("String", "p_string", "fixed", "hello"),
    ):
        out.append(Var(vr, name, t, "parameter", variability, start=start))
        out.append(Var(vr + 1, f"{name}_out", t, "output", "discrete", depends=()))
        vr += 2
    out.append(
        _f64(
            vr,
            "y_array",
            "output",
            "continuous",
            dims=(3,),
            option="array_out",
            depends=("float64_continuous_in",),
            description="(1, 2, 3) * float64_continuous_in",
        )  # fmt: skip
    )
    return tuple(out)


#: model name -> its table
SPECS: dict[str, ModelSpec] = {
    "bouncing_ball": ModelSpec(
        "bouncing_ball",
        "a bouncing ball: state event h = 0, bounces until |v| < v_min",
        (
            _f64(
                1,
                "h",
                "output",
                "continuous",
                initial="exact",
                start=1.0,
                unit="m",
                description="height",
                depends=("h",),
            ),
            _f64(2, "der(h)", "local", "continuous", unit="m/s", derivative="h", depends=("v",)),
            _f64(
                3,
                "v",
                "output",
                "continuous",
                initial="exact",
                start=0.0,
                unit="m/s",
                description="velocity (up)",
                depends=("v",),
            ),
            _f64(4, "der(v)", "local", "continuous", unit="m/s2", derivative="v", depends=()),
            _f64(
                5,
                "g",
                "parameter",
                "fixed",
                start=-9.81,
                unit="m/s2",
                description="gravity acceleration",
            ),
            _f64(
                6, "e", "parameter", "tunable", start=0.7, description="coefficient of restitution"
            ),
            _f64(
                7,
                "v_min",
                "parameter",
                "fixed",
                start=0.1,
                unit="m/s",
                description="the ball stops when it bounces back slower than this",
            ),
            Var(
                8,
                "bounces",
                "Int32",
                "output",
                "discrete",
                initial="exact",
                start=0,
                description="number of bounces",
                depends=(),
            ),
        ),  # fmt: skip
        fixed_step=1e-3,
        experiment=(0.0, 3.0, 0.01),
        event_indicators=("h",),
    ),
    "stair": ModelSpec(
        "stair",
        "a counter stepping up at time events every 1 s; terminates at max_counter",
        (
            Var(1, "counter", "Int32", "output", "discrete", initial="exact", start=1, depends=()),
            _f64(2, "y", "output", "discrete", description="counter as a Real", depends=()),
            Var(4, "label", "String", "output", "discrete", initial="exact", start="step 1",
                description="the counter as text: 'step N'", depends=()),
            Var(
                3,
                "max_counter",
                "Int32",
                "parameter",
                "fixed",
                start=10,
                description="the model requests termination when counter reaches this",
            ),
        ),  # fmt: skip
        fixed_step=0.0,
        experiment=(0.0, 12.0, 0.1),
    ),
    "stiff": ModelSpec(
        "stiff",
        "Van der Pol oscillator with mu = 1000: stiff (explicit Euler at 1e-3 s diverges)",
        (
            _f64(1, "x0", "output", "continuous", initial="exact", start=2.0, depends=("x0",)),
            _f64(2, "der(x0)", "local", "continuous", unit="1/s", derivative="x0", depends=("x1",)),
            _f64(
                3,
                "x1",
                "output",
                "continuous",
                initial="exact",
                start=0.0,
                unit="1/s",
                depends=("x1",),
            ),
            _f64(4, "der(x1)", "local", "continuous", derivative="x1", depends=("x0", "x1")),
            _f64(5, "mu", "parameter", "fixed", start=1000.0, description="damping"),
        ),  # fmt: skip
        fixed_step=1e-3,
        experiment=(0.0, 10.0, 0.1),
    ),
    "feedthrough": ModelSpec(
        "feedthrough",
        "output = input for every variable type; parameters of several types to outputs",
        _feedthrough_vars(),
        fixed_step=0.0,
        experiment=(0.0, 2.0, 0.1),
        options=("array_out",),
    ),
    "dahlquist": ModelSpec(
        "dahlquist",
        "Dahlquist's test equation der(x) = -k x, x(0) = 1: x = exp(-k t)",
        (
            _f64(1, "x", "output", "continuous", initial="exact", start=1.0, depends=("x",)),
            _f64(2, "der(x)", "local", "continuous", unit="1/s", derivative="x", depends=("x",)),
            _f64(3, "k", "parameter", "fixed", start=1.0, unit="1/s"),
        ),  # fmt: skip
        fixed_step=1e-3,
        experiment=(0.0, 10.0, 0.1),
    ),
    "logger": ModelSpec(
        "logger",
        "y = u; logs a warning while u < 0; fails (error) from t = fail_at on",
        (
            _f64(1, "u", "input", "continuous", start=0.0),
            _f64(2, "y", "output", "continuous", depends=("u",)),
            _f64(
                3,
                "fail_at",
                "parameter",
                "fixed",
                start=-1.0,
                unit="s",
                description="time from which an evaluation fails (-1: never)",
            ),
        ),  # fmt: skip
        fixed_step=0.0,
        experiment=(0.0, 1.0, 0.1),
    ),
}

#: the test models (each buildable for FMI 2.0 and 3.0, model exchange and co-simulation)
MODELS: tuple[str, ...] = tuple(SPECS)


# ---- generation ------------------------------------------------------------------------------


def _declared(spec: ModelSpec, fmi_version: int, options: frozenset[str]) -> list[Var]:
    vs = [v for v in spec.variables if v.option is None or v.option in options]
    if fmi_version == 2:
        vs = [v for v in vs if v.fmi2]
    else:
        vs = [_f64(0, "time", "independent", "continuous", unit="s"), *vs]
    return vs


def _fmt(value, type_: str) -> str:
    if type_ == "Boolean":
        return "true" if value else "false"
    if type_ in ("Float64", "Float32"):
        return repr(float(value))
    return str(value)


def _attrs(**kw) -> str:
    return "".join(f" {k}={quoteattr(str(v))}" for k, v in kw.items() if v is not None)


def _units_xml(vs: list[Var]) -> str:
    used = sorted({v.unit for v in vs if v.unit})
    if not used:
        return ""
    lines = ["  <UnitDefinitions>"]
    for u in used:
        lines.append(f"    <Unit{_attrs(name=u)}><BaseUnit{_attrs(**UNITS[u])}/></Unit>")
    lines.append("  </UnitDefinitions>")
    return "\n".join(lines) + "\n"


def _log_categories_xml() -> str:
    lines = ["  <LogCategories>"]
    for name, text in LOG_CATEGORIES.items():
        lines.append(f"    <Category{_attrs(name=name, description=text)}/>")
    lines.append("  </LogCategories>")
    return "\n".join(lines) + "\n"


def _initial_unknowns(vs: list[Var]) -> list[Var]:
    states = {v.derivative for v in vs if v.derivative}
    out = []
    for v in vs:
        ini = v.effective_initial
        if v.causality == "output" and ini in ("approx", "calculated"):
            out.append(v)
        elif v.causality == "calculatedParameter":
            out.append(v)
        elif (v.derivative or v.name in states) and ini in ("approx", "calculated"):
            out.append(v)
    return out


def _common_flags(once: bool) -> dict:
    return {"canBeInstantiatedOnlyOncePerProcess": str(once).lower()}


def model_description_fmi2(spec: ModelSpec, token: str, interfaces, options, once) -> str:
    vs = _declared(spec, 2, options)
    index = {v.name: i + 1 for i, v in enumerate(vs)}
    mid = spec.name
    out = ['<?xml version="1.0" encoding="UTF-8"?>\n']
    out.append(
        f"<fmiModelDescription{_attrs(fmiVersion='2.0', modelName=mid, guid=token)}"
        f"{_attrs(description=spec.description, generationTool=GENERATION_TOOL)}"
        f"{_attrs(variableNamingConvention='structured')}"
        f"{_attrs(numberOfEventIndicators=len(spec.event_indicators))}>\n"
    )
    common = {
        "modelIdentifier": mid, "needsExecutionTool": "false", **_common_flags(once),
        "canNotUseMemoryManagementFunctions": "true", "canGetAndSetFMUstate": "true",
        "canSerializeFMUstate": "true", "providesDirectionalDerivative": "false",
    }  # fmt: skip
    if "me" in interfaces:
        out.append(
            f"  <ModelExchange{_attrs(**common, completedIntegratorStepNotNeeded='true')}/>\n"
        )
    if "cs" in interfaces:
        cs = {
            "canHandleVariableCommunicationStepSize": "true", "canInterpolateInputs": "false",
            "maxOutputDerivativeOrder": "0", "canRunAsynchronuously": "false",
        }  # fmt: skip
        out.append(f"  <CoSimulation{_attrs(**common, **cs)}/>\n")
    out.append(_units_xml(vs))
    if any(v.type == "Enumeration" for v in vs):
        out.append(f"  <TypeDefinitions>\n    <SimpleType{_attrs(name=OPTIONS[0])}>\n")
        out.append("      <Enumeration>\n")
        for i, item in enumerate(OPTIONS[1], 1):
            out.append(f"        <Item{_attrs(name=item, value=i)}/>\n")
        out.append("      </Enumeration>\n    </SimpleType>\n  </TypeDefinitions>\n")
    out.append(_log_categories_xml())
    t0, t1, dt = spec.experiment
    out.append(f"  <DefaultExperiment{_attrs(startTime=t0, stopTime=t1, stepSize=dt)}/>\n")
    out.append("  <ModelVariables>\n")
    for v in vs:
        i = index[v.name]
        out.append(
            f"    <!-- index {i} -->\n    <ScalarVariable{_attrs(name=v.name, valueReference=v.vr)}"
            f"{_attrs(description=v.description or None, causality=v.causality)}"
            f"{_attrs(variability=v.variability)}"
            f"{_attrs(initial=v.effective_initial if v.causality != 'input' else None)}>\n"
        )
        t = FMI2_TYPES[v.type]
        inner = {
            "declaredType": OPTIONS[0] if v.type == "Enumeration" else None,
            "start": None if v.start is None else _fmt(v.start, v.type),
            "unit": v.unit,
            "derivative": index[v.derivative] if v.derivative else None,
        }
        out.append(f"      <{t}{_attrs(**inner)}/>\n    </ScalarVariable>\n")
    out.append("  </ModelVariables>\n  <ModelStructure>\n")

    def unknown(v: Var, with_deps=True) -> str:
        deps = None
        if with_deps and v.depends is not None:
            deps = " ".join(str(index[d]) for d in v.depends)
        return f"      <Unknown{_attrs(index=index[v.name], dependencies=deps)}/>\n"

    outputs = [v for v in vs if v.causality == "output"]
    if outputs:
        out.append("    <Outputs>\n" + "".join(unknown(v) for v in outputs) + "    </Outputs>\n")
    ders = [v for v in vs if v.derivative]
    if ders:
        out.append("    <Derivatives>\n" + "".join(unknown(v) for v in ders))
        out.append("    </Derivatives>\n")
    inits = _initial_unknowns(vs)
    if inits:
        out.append("    <InitialUnknowns>\n")
        out.append("".join(unknown(v, with_deps=False) for v in inits))
        out.append("    </InitialUnknowns>\n")
    out.append("  </ModelStructure>\n</fmiModelDescription>\n")
    return "".join(out)


def model_description_fmi3(spec: ModelSpec, token: str, interfaces, options, once) -> str:
    vs = _declared(spec, 3, options)
    by_name = {v.name: v for v in vs}
    mid = spec.name
    out = ['<?xml version="1.0" encoding="UTF-8"?>\n']
    out.append(
        f"<fmiModelDescription{_attrs(fmiVersion='3.0', modelName=mid, instantiationToken=token)}"
        f"{_attrs(description=spec.description, generationTool=GENERATION_TOOL)}"
        f"{_attrs(variableNamingConvention='structured')}>\n"
    )
    common = {
        "modelIdentifier": mid, "needsExecutionTool": "false", **_common_flags(once),
        "canGetAndSetFMUState": "true", "canSerializeFMUState": "true",
        "providesDirectionalDerivatives": "false", "providesAdjointDerivatives": "false",
        "providesPerElementDependencies": "false",
    }  # fmt: skip
    if "me" in interfaces:
        me = {"needsCompletedIntegratorStep": "false", "providesEvaluateDiscreteStates": "false"}
        out.append(f"  <ModelExchange{_attrs(**common, **me)}/>\n")
    if "cs" in interfaces:
        cs = {
            "canHandleVariableCommunicationStepSize": "true",
            "fixedInternalStepSize": spec.fixed_step if spec.fixed_step > 0 else None,
            "maxOutputDerivativeOrder": "0", "providesIntermediateUpdate": "false",
            "mightReturnEarlyFromDoStep": "false", "canReturnEarlyAfterIntermediateUpdate": "false",
            "hasEventMode": "false", "providesEvaluateDiscreteStates": "false",
        }  # fmt: skip
        out.append(f"  <CoSimulation{_attrs(**common, **cs)}/>\n")
    out.append(_units_xml(vs))
    if any(v.type == "Enumeration" for v in vs):
        out.append(f"  <TypeDefinitions>\n    <EnumerationType{_attrs(name=OPTIONS[0])}>\n")
        for i, item in enumerate(OPTIONS[1], 1):
            out.append(f"      <Item{_attrs(name=item, value=i)}/>\n")
        out.append("    </EnumerationType>\n  </TypeDefinitions>\n")
    out.append(_log_categories_xml())
    t0, t1, dt = spec.experiment
    out.append(f"  <DefaultExperiment{_attrs(startTime=t0, stopTime=t1, stepSize=dt)}/>\n")
    out.append("  <ModelVariables>\n")
    for v in vs:
        start = None
        if v.start is not None and v.type != "String":
            start = " ".join([_fmt(v.start, v.type)] * v.size)
        attrs = _attrs(
            name=v.name, valueReference=v.vr, description=v.description or None,
            causality=v.causality, variability=v.variability,
            initial=v.effective_initial if v.causality not in ("input", "independent") else None,
            declaredType=OPTIONS[0] if v.type == "Enumeration" else None,
            start=start, unit=v.unit,
            derivative=by_name[v.derivative].vr if v.derivative else None,
        )  # fmt: skip
        children = "".join(f"<Dimension{_attrs(start=d)}/>" for d in v.dims)
        if v.type == "String" and v.start is not None:
            children += f"<Start{_attrs(value=v.start)}/>"
        if children:
            out.append(f"    <{v.type}{attrs}>{children}</{v.type}>\n")
        else:
            out.append(f"    <{v.type}{attrs}/>\n")
    out.append("  </ModelVariables>\n  <ModelStructure>\n")

    def element(tag: str, v: Var, with_deps=True) -> str:
        deps = None
        if with_deps and v.depends is not None:
            deps = " ".join(str(by_name[d].vr) for d in v.depends)
        return f"    <{tag}{_attrs(valueReference=v.vr, dependencies=deps)}/>\n"

    out.extend(element("Output", v) for v in vs if v.causality == "output")
    out.extend(element("ContinuousStateDerivative", v) for v in vs if v.derivative)
    out.extend(element("InitialUnknown", v, with_deps=False) for v in _initial_unknowns(vs))
    out.extend(
        element("EventIndicator", by_name[n], with_deps=False) for n in spec.event_indicators
    )
    out.append("  </ModelStructure>\n</fmiModelDescription>\n")
    return "".join(out)


def _c_name(name: str) -> str:
    return "".join(ch if ch.isalnum() else "_" for ch in name).strip("_").replace("__", "_")


def model_config_h(spec, fmi_version, token, interfaces, options, once) -> str:
    n_vrs = max(v.vr for v in spec.variables) + 1
    states = [v.derivative for v in spec.variables if v.derivative]
    lines = [
        "/* generated by fmus/testmodels/build.py from its table: do not edit */",
        "#ifndef TESTMODELS_MODEL_CONFIG_H",
        "#define TESTMODELS_MODEL_CONFIG_H",
        f'#define MODEL_IDENTIFIER "{spec.name}"',
        f'#define INSTANTIATION_TOKEN "{token}"',
        f"#define FMI_VERSION {fmi_version}",
        f"#define HAS_ME {int('me' in interfaces)}",
        f"#define HAS_CS {int('cs' in interfaces)}",
        f"#define ONCE_PER_PROCESS {int(once)}",
        f"#define N_STATES {len(states)} /* {', '.join(states)} */",
        f"#define N_EVENT_INDICATORS {len(spec.event_indicators)}",
        f"#define FIXED_STEP {spec.fixed_step!r} /* s; 0: the communication step */",
        f"#define N_VRS {n_vrs}",
        "#define VR_time 0",
    ]
    lines += [f"#define VR_{_c_name(v.name)} {v.vr}" for v in spec.variables]
    lines.append("#endif")
    return "\n".join(lines) + "\n"


def model_vars_c(spec, fmi_version, options) -> str:
    declared = {v.vr: v for v in _declared(spec, fmi_version, options) if v.vr != 0}
    n_vrs = max(v.vr for v in spec.variables) + 1
    rows = []
    for vr in range(n_vrs):
        v = declared.get(vr)
        if v is None:
            name = "time" if vr == 0 else next((x.name for x in spec.variables if x.vr == vr), "")
            rows.append(f'    {{"{name}", TYPE_NONE, 0, 0}},')
            continue
        flags = []
        if v.causality == "input" or (
            v.variability != "constant" and v.effective_initial in ("exact", "approx")
        ):
            flags.append("SET_INIT")
        if v.causality == "input" or (v.causality == "parameter" and v.variability == "tunable"):
            flags.append("SET_DISCRETE")
        if v.causality == "input" and v.variability == "continuous":
            flags.append("SET_CONTINUOUS")
        rows.append(f'    {{"{v.name}", {C_TYPES[v.type]}, {v.size}, {" | ".join(flags) or "0"}}},')
    return (
        "/* generated by fmus/testmodels/build.py from its table: do not edit */\n"
        '#include "model.h"\n\nconst VarInfo MODEL_VARS[N_VRS] = {\n' + "\n".join(rows) + "\n};\n"
    )


# ---- building --------------------------------------------------------------------------------


def _compiler() -> str:
    return os.environ.get("CC", "cc")


@functools.lru_cache(maxsize=4)
def _compiler_version(cc: str) -> str:
    try:
        run = subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=60)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise BuildError(f"the C compiler {cc!r} cannot be run: {exc}") from exc
    return run.stdout


def _sources(model: str, fmi_version: int) -> list[Path]:
    front = COMMON / ("fmi2_front.c" if fmi_version == 2 else "fmi3_front.c")
    return [HERE / model / "model.c", COMMON / "engine.c", front]


def _hashed_files(model: str) -> list[Path]:
    files = sorted(COMMON.glob("*.[ch]")) + [HERE / model / "model.c", Path(__file__).resolve()]
    return files + list(FMI_HEADERS)


def fmu_name(model, fmi_version, interfaces=INTERFACES, *, once_per_process=False,
             array_out=False) -> str:  # fmt: skip
    """The file name ``build_test_fmu`` gives that FMU (without the folder)."""
    name = f"{model}_fmi{fmi_version}"
    if set(interfaces) != set(INTERFACES):
        name += "_" + "".join(sorted(interfaces))
    if array_out:
        name += "_array"
    if once_per_process:
        name += "_once"
    return name + ".fmu"


def build_test_fmu(
    model: str,
    fmi_version: int,
    out_dir: Path,
    interfaces=INTERFACES,
    *,
    once_per_process: bool = False,
    array_out: bool = False,
) -> Path:
    """Build (or reuse) the FMU of ``model`` for FMI ``fmi_version`` (2 or 3) in ``out_dir``.

    ``interfaces``: which of "me" (model exchange) and "cs" (co-simulation) the FMU declares
    (and its binary accepts). ``once_per_process``: declare canBeInstantiatedOnlyOncePerProcess
    ="true" (the binary then refuses a second live instance). ``array_out``: the feedthrough
    model's Float64 output array y_array[3] (FMI 3 only). Returns the path of the FMU."""
    if model not in SPECS:
        raise ValueError(f"unknown test model {model!r}; the models are {', '.join(MODELS)}")
    if fmi_version not in PLATFORM:
        raise ValueError(f"fmi_version must be 2 or 3, not {fmi_version!r}")
    interfaces = tuple(sorted(set(interfaces)))
    if not interfaces or not set(interfaces) <= set(INTERFACES):
        raise ValueError(f"interfaces must be a non-empty subset of {INTERFACES}: {interfaces!r}")
    spec = SPECS[model]
    options = frozenset({"array_out"} if array_out else ())
    if array_out and ("array_out" not in spec.options or fmi_version != 3):
        raise ValueError("array_out is an option of the feedthrough model for FMI 3 only")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    name = fmu_name(model, fmi_version, interfaces, once_per_process=once_per_process,
                    array_out=array_out)  # fmt: skip
    target = out_dir / name
    stamp = out_dir / (name + ".sha256")

    cc = _compiler()
    h = hashlib.sha256()
    for path in _hashed_files(model):
        h.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    key = (model, fmi_version, interfaces, once_per_process, sorted(options), CFLAGS, LIBS, cc)
    h.update(repr(key).encode() + _compiler_version(cc).encode())
    digest = h.hexdigest()
    if target.is_file() and stamp.is_file() and stamp.read_text().strip() == digest:
        return target

    token = "{" + str(uuid.UUID(digest[:32])) + "}"
    if fmi_version == 2:
        xml = model_description_fmi2(spec, token, interfaces, options, once_per_process)
    else:
        xml = model_description_fmi3(spec, token, interfaces, options, once_per_process)
    work = Path(tempfile.mkdtemp(prefix=f".build-{model}-", dir=out_dir))
    try:
        (work / "model_config.h").write_text(
            model_config_h(spec, fmi_version, token, interfaces, options, once_per_process)
        )
        (work / "model_vars.c").write_text(model_vars_c(spec, fmi_version, options))
        so = work / f"{spec.name}.so"
        sources = [*map(str, _sources(model, fmi_version)), str(work / "model_vars.c")]
        cmd = [cc, *CFLAGS, f"-I{work}", f"-I{COMMON}", "-o", str(so), *sources, *LIBS]
        run = subprocess.run(cmd, capture_output=True, text=True)
        if run.returncode != 0:
            raise BuildError(
                f"compiling the test FMU {name} failed ({' '.join(cmd)}):\n{run.stdout}{run.stderr}"
            )
        partial = work / name
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as zf:
            for arcname, data in (
                ("modelDescription.xml", xml.encode()),
                (f"binaries/{PLATFORM[fmi_version]}/{spec.name}.so", so.read_bytes()),
            ):
                info = zipfile.ZipInfo(arcname, ZIP_TIME)
                info.compress_type = zipfile.ZIP_DEFLATED
                info.external_attr = 0o644 << 16
                zf.writestr(info, data)
        os.replace(partial, target)
        (work / "stamp").write_text(digest + "\n")
        os.replace(work / "stamp", stamp)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return target


def build_all(out_dir: Path) -> list[Path]:
    """Every model for FMI 2.0 and 3.0 (model exchange and co-simulation in one FMU)."""
    return [build_test_fmu(m, v, out_dir) for m in MODELS for v in (2, 3)]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out_dir", type=Path, help="where the .fmu files go")
    args = parser.parse_args(argv)
    for path in build_all(args.out_dir):
        print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())


__all__ = ["MODELS", "SPECS", "Var", "ModelSpec", "build_test_fmu", "build_all", "fmu_name",
           "BuildError"]  # fmt: skip
