"""The pythonfmu FMUs of this project (only ``jsbsim_body``, which wraps JSBSim's Python module;
the other kinds are native C FMUs, ``fmus/fmi2/``): a pythonfmu ``Fmi2Slave`` over a model.

An FMU script (``cosim/fmus/cosim_fmu_<kind>.py``) subclasses :class:`ModelFmu` and declares its
variables in ``define()`` with :meth:`ModelFmu.parameter`, :meth:`ModelFmu.input` and
:meth:`ModelFmu.output`; every variable carries an SI unit and a description, every output is
``initial="exact"`` with the start value the model really has after a reset with the default
parameters. ``build_model()`` builds the model from the parameter values at
``exitInitializationMode`` (a ``ValueError`` of the model's validation there fails the
initialization with its message in the FMU log); ``do_step`` calls ``advance(t, dt)``, which
maps the inputs to the model's ``step`` and its ``outputs()`` back to the FMU outputs. No
physics here: that lives in :mod:`cosim.models` and :mod:`cosim.trajectory`.

How the FMU finds Python: the pythonfmu binary runs the script in the Python interpreter of
the process that loads the FMU (fmpy in this project's virtual environment), after putting the
FMU's ``resources/`` folder first on ``sys.path``; ``cosim`` (and its :mod:`cosim.fmus`) is imported
from that environment, so it must have this project installed.
"""

from __future__ import annotations

import ctypes
import dataclasses
import math
import sys
from functools import partial
from operator import itemgetter
from typing import Any

from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real, String

from .units import base_exponents, unit_definitions


class UnitReal(Real):
    """A pythonfmu ``Real`` that writes the ``unit`` attribute into modelDescription.xml."""

    def __init__(self, name: str, unit: str, **kwargs):
        super().__init__(name, **kwargs)
        base_exponents(unit)  # malformed units fail at build time
        self.unit = unit

    def to_xml(self):
        node = super().to_xml()
        node.find("Real").set("unit", self.unit)
        return node


@dataclasses.dataclass(frozen=True)
class VariableDoc:
    """Unit and description of one FMU variable (units per :mod:`cosim.fmus.units`)."""

    unit: str
    description: str


def c_variable_docs(variables_fn) -> dict[str, VariableDoc]:
    """Unit and description of every variable in a C model's table (``fmus/<model>/*.c``, the
    one place they are written), by FMU variable name."""
    from cosim._native import table

    return {v["name"]: VariableDoc(v["unit"], v["description"]) for v in table(variables_fn)}


def _keep_alive_through_fatal_error(slave: Fmi2Slave) -> None:
    """Balance the reference counts that pythonfmu's native wrapper drops on an exception.

    pythonfmu (0.7) turns a Python exception into ``fmi2Fatal`` and, when doing so, releases
    its references to the slave, to its class and to its log queue — which it releases again
    in ``fmi2FreeInstance``. Without one extra reference each, the slave is freed twice and the
    host process crashes later. With them, the failed instance stays valid until it is freed,
    and the process (and every other instance in it) carries on.
    """
    for obj in (slave, type(slave), slave.log_queue):
        ctypes.pythonapi.Py_IncRef(ctypes.py_object(obj))


class ModelFmu(Fmi2Slave):
    """Base of the project's FMUs (see the module docstring)."""

    #: one-line description of the FMU (modelDescription ``description``)
    summary: str = ""
    #: DefaultExperiment (start, stop, step) for fmpy.simulate_fmu and other tools
    experiment: tuple[float, float, float] = (0.0, 1.0, 1e-3)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        from pythonfmu.default_experiment import DefaultExperiment

        self.author = "cosim-smooth"
        self.description = self.summary
        start, stop, step = self.experiment
        self.default_experiment = DefaultExperiment(
            start_time=start, stop_time=stop, step_size=step
        )
        #: every variable's current value, by FMU name
        self.values: dict[str, Any] = {}
        self.parameter_names: list[str] = []
        self.input_names: list[str] = []
        self.output_names: list[str] = []
        #: FMU output name -> key in the model's ``outputs()``
        self.output_keys: dict[str, str] = {}
        self._units: set[str] = set()
        self.model = None
        self.define()

    # ------------------------------------------------------------------ declaration
    def define(self) -> None:
        """Declare the variables (subclasses)."""
        raise NotImplementedError

    def _register(self, var, start) -> None:
        self.values[var.name] = start
        var.getter = partial(self.values.__getitem__, var.name)
        var.setter = partial(self.values.__setitem__, var.name)
        self.register_variable(var)

    def _check_doc(self, name: str, doc: VariableDoc) -> None:
        if not (doc.unit and doc.description):
            raise ValueError(f"FMU variable {name!r} needs a unit and a description")
        if name in self.values:
            raise ValueError(f"FMU variable {name!r} declared twice")

    def parameter(self, name: str, start, doc: VariableDoc) -> None:
        """A fixed parameter; its type follows ``start`` (bool, int, float or str)."""
        self._check_doc(name, doc)
        kw = dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
        if isinstance(start, bool):
            var = Boolean(name, description=f"{doc.description} [{doc.unit}]", **kw)
        elif isinstance(start, int):
            var = Integer(name, description=f"{doc.description} [{doc.unit}]", **kw)
        elif isinstance(start, str):
            var = String(name, description=f"{doc.description} [{doc.unit}]", **kw)
        else:
            start = float(start)
            var = UnitReal(name, doc.unit, description=doc.description, **kw)
            self._units.add(doc.unit)
        self._register(var, start)
        self.parameter_names.append(name)

    def input(self, name: str, start: float, doc: VariableDoc) -> None:
        """A continuous Real input (held constant over a communication step)."""
        self._check_doc(name, doc)
        var = UnitReal(
            name,
            doc.unit,
            description=doc.description,
            causality=Fmi2Causality.input,
            variability=Fmi2Variability.continuous,
        )
        self._units.add(doc.unit)
        self._register(var, float(start))
        self.input_names.append(name)

    def output(self, name: str, start: float, doc: VariableDoc, key: str | None = None) -> None:
        """A continuous Real output, ``initial="exact"`` with the model's initial value;
        ``key`` = its name in the model's ``outputs()`` when that differs from ``name``."""
        self._check_doc(name, doc)
        start = float(start)
        if not math.isfinite(start):
            raise ValueError(f"start value of output {name!r} must be finite, got {start!r}")
        var = UnitReal(
            name,
            doc.unit,
            description=doc.description,
            causality=Fmi2Causality.output,
            variability=Fmi2Variability.continuous,
            initial=Fmi2Initial.exact,
        )
        self._units.add(doc.unit)
        self._register(var, start)
        self.output_names.append(name)
        self.output_keys[name] = key or name

    # ------------------------------------------------------------------ fast Real access
    def _real_names(self) -> dict[int, str]:
        names = self.__dict__.get("_real_by_vr")
        if names is None:
            names = {vr: v.name for vr, v in self.vars.items() if isinstance(v, Real)}
            self._real_by_vr = names
            #: value-reference tuple -> itemgetter of the names (a host asks for the same
            #: lists every step)
            self._real_getters: dict[tuple[int, ...], Any] = {}
            self._real_setters: dict[tuple[int, ...], tuple[str, ...]] = {}
        return names

    def get_real(self, vrs):
        """Real values by value reference (same contract as pythonfmu's, without the per-call
        type dispatch: the names of a value-reference list are resolved once)."""
        key = tuple(vrs)
        try:
            getter = self._real_getters[key]
        except (AttributeError, KeyError):
            names = self._real_names()
            bad = [vr for vr in key if vr not in names]
            if bad:
                raise TypeError(
                    f"Variables with valueReference={bad} are not of type Real"
                ) from None
            picked = [names[vr] for vr in key]
            if len(picked) == 1:
                name = picked[0]
                getter = lambda values: (values[name],)  # noqa: E731
            else:
                getter = itemgetter(*picked)
            self._real_getters[key] = getter
        return [float(v) for v in getter(self.values)]

    def set_real(self, vrs, values):
        key = tuple(vrs)
        try:
            names = self._real_setters[key]
        except (AttributeError, KeyError):
            by_vr = self._real_names()
            for vr in key:
                if vr not in by_vr:
                    raise TypeError(
                        f"Variable with valueReference={vr} is not of type Real"
                    ) from None
            names = self._real_setters[key] = tuple(by_vr[vr] for vr in key)
        self.values.update(zip(names, values, strict=False))

    def to_xml(self, model_options=None):
        root = super().to_xml(model_options or {})
        root.insert(1, unit_definitions(self._units))  # schema order: after <CoSimulation>
        return root

    # ------------------------------------------------------------------ run time
    def build_model(self):
        """The model for the current parameter values (subclasses); ValueError if invalid."""
        raise NotImplementedError

    def publish(self, outputs: dict[str, float]) -> None:
        """Copy the model's outputs into the FMU outputs."""
        plan = self.__dict__.get("_publish_plan")
        if plan is None or plan[0] is not self.output_keys:
            keys = self.output_keys
            plan = self._publish_plan = (
                keys, tuple(keys), itemgetter(*keys.values()) if len(keys) > 1 else None
            )  # fmt: skip
        keys, names, getter = plan
        if getter is None:
            self.values.update((name, outputs[keys[name]]) for name in names)
        else:
            self.values.update(zip(names, getter(outputs), strict=True))

    def initial_outputs(self) -> dict[str, float]:
        """The outputs right after initialization (default: the model's ``outputs()``)."""
        return self.model.outputs()

    def advance(self, current_time: float, step_size: float) -> None:
        """One communication step (default: ``model.step(dt, **inputs)`` then outputs)."""
        plan = self.__dict__.get("_input_plan")
        if plan is None or plan[0] is not self.input_names:
            names = self.input_names
            plan = self._input_plan = (
                names, tuple(names), itemgetter(*names) if len(names) > 1 else None
            )  # fmt: skip
        _, names, getter = plan
        values = self.values
        model = self.model
        if getter is None:
            model.step(step_size, **{name: values[name] for name in names})
        else:
            model.step(step_size, **dict(zip(names, getter(values), strict=True)))
        self.publish(model.outputs())

    def exit_initialization_mode(self):
        try:
            self.model = self.build_model()
            self.publish(self.initial_outputs())
        except BaseException as exc:
            self._failed("initialization", exc)
            raise

    def do_step(self, current_time: float, step_size: float) -> bool:
        try:
            self.advance(current_time, step_size)
        except BaseException as exc:
            self._failed(f"step at t = {current_time:.9g} s", exc)
            raise
        return True

    def _failed(self, where: str, exc: BaseException) -> None:
        """Before the exception reaches pythonfmu: keep the instance alive until it is freed,
        and print the message on stderr, since pythonfmu logs it only with loggingOn."""
        _keep_alive_through_fatal_error(self)
        print(
            f"{self.modelName} {self.instance_name}: {where} failed: {type(exc).__name__}: {exc}",
            file=sys.stderr,
            flush=True,
        )
