"""The FMI 2.0 co-simulation adapter of the one host (``cosim.fmi.host``).

``fmi2Instantiate(fmi2CoSimulation)``, ``fmi2SetupExperiment(tolerance, start, stop)``, values
by type, ``fmi2Enter/ExitInitializationMode``; a step is ``fmi2DoStep(t, h, fmi2True)``. When
every bound input and output is Real, the FMU's own fmi2SetReal, fmi2DoStep and fmi2GetReal
are called directly through cffi function pointers of the project's extension (a call costs
about a third of a ctypes call through fmpy's function objects; the same doubles cross), and
the native C loop (``cosim.run.native``) can take them over. Other types go through one
fmi2Set/Get<Type> call per type.

``fmi2Discard`` from fmi2DoStep is what FMI 2.0 section 4.2.3 says it is: the master asks
``fmi2GetBooleanStatus(fmi2Terminated)``; when the slave terminated, the run ends at
``fmi2GetRealStatus(fmi2LastSuccessfulTime)`` (``FmuTerminated``), else the discarded step is
a step failure (this master does not retry with a smaller step).
"""

from __future__ import annotations

import ctypes

from cosim.fmi.host import FmuError, FmuInstance, FmuStepError, FmuTerminated, failed_call

_STEP_FUNCTIONS = ("fmi2SetReal", "fmi2DoStep", "fmi2GetReal")
_FMI2_TERMINATED, _FMI2_LAST_SUCCESSFUL_TIME = 3, 2  # fmi2StatusKind


class Fmi2CoSimulation(FmuInstance):
    """An FMI 2.0 co-simulation instance (see the module docstring)."""

    version = 2
    interface = "cs"

    def _instantiate(self, unzipdir: str, logging: bool) -> None:
        from fmpy.fmi2 import FMU2Slave

        self._callbacks = fmi2_callbacks(self._logged)
        fmu = FMU2Slave(
            guid=self.md.guid,
            unzipDirectory=unzipdir,
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName=self.name,
        )
        fmu.instantiate(callbacks=self._callbacks, loggingOn=logging)
        self.fmu = fmu

    def _setup_experiment(self) -> None:
        self.fmu.setupExperiment(tolerance=self.tolerance, startTime=self.start_time,
                                 stopTime=self.stop_time)  # fmt: skip

    def _enter_initialization(self) -> None:
        self.fmu.enterInitializationMode()

    def _accessors(self, fmi_type: str):
        return fmi2_accessors(self.fmu, fmi_type)

    # ---------------------------------------------------------------- stepping
    def _bound(self) -> None:
        self._fast = all(t == "Real" for t in (*self.in_types, *self.out_types))
        if self._fast and self.fmu is not None:
            (self._c, self._set, self._do, self._get, self._in_vr, self._in_buf, self._out_vr,
             self._out_buf, self._unpack) = _step_calls(self)  # fmt: skip

    def outputs(self) -> list[float]:
        if not self._fast:
            return super().outputs()
        if self.n_out and (status := self._get(self._c, self._out_vr, self.n_out,
                                               self._out_buf)) > 1:  # fmt: skip
            self._status(status)
            raise FmuStepError(self.name, f"fmi2GetReal failed{self.log_text()}", log=self.log)
        return self._unpack(self._out_buf, self.n_out)

    def do_step(self, t: float, h: float, inputs) -> list[float]:
        """Set the bound inputs, ``fmi2DoStep(t, h)``, return the bound outputs."""
        if not self._fast:
            return super().do_step(t, h, inputs)
        c, n_in, n_out = self._c, self.n_in, self.n_out
        try:
            if n_in:
                self._in_buf[0:n_in] = inputs
                if (status := self._set(c, self._in_vr, n_in, self._in_buf)) > 1:
                    self._status(status)
                    raise RuntimeError(failed_call("fmi2SetReal", status))
            if (status := self._do(c, t, h, 1)) > 1:
                self._after_step(t, h, status)
            if n_out and (status := self._get(c, self._out_vr, n_out, self._out_buf)) > 1:
                self._status(status)
                raise RuntimeError(failed_call("fmi2GetReal", status))
        except FmuTerminated as exc:
            if n_out and self._get(c, self._out_vr, n_out, self._out_buf) <= 1:
                exc.outputs = self._unpack(self._out_buf, n_out)
            raise
        except FmuError:
            raise
        except Exception as exc:  # noqa: BLE001 - the FMU's own exceptions included
            raise self.step_error(t, str(exc)) from None
        self.time = t + h
        return self._unpack(self._out_buf, n_out)

    def _advance(self, t: float, h: float) -> None:
        # the raw function: its status, not fmpy's exception (Discard is no failure here)
        f = self.fmu._functions["fmi2DoStep"]
        if (status := f(self.fmu.component, t, h, 1)) > 1:
            self._after_step(t, h, status)

    def _status(self, status: int) -> None:
        if status == 4:
            self.state = "fatal"
        elif status == 3:
            self.state = "error"

    def _after_step(self, t: float, h: float, status: int) -> None:
        """A doStep status above warning: Discard -> terminated or failed; Error, Fatal."""
        if status == 2:
            done = ctypes.c_int(0)
            f = self.fmu._functions
            if f["fmi2GetBooleanStatus"](self.fmu.component, _FMI2_TERMINATED,
                                         ctypes.byref(done)) <= 1 and done.value:  # fmt: skip
                last = ctypes.c_double(t + h)
                if f["fmi2GetRealStatus"](self.fmu.component, _FMI2_LAST_SUCCESSFUL_TIME,
                                          ctypes.byref(last)) > 1:  # fmt: skip
                    last.value = t
                self.time = last.value
                raise FmuTerminated(self.name, last.value, log=self.log)
            raise self.step_error(
                t,
                "fmi2DoStep returned discard (the slave did not terminate;"
                " this master does not repeat a step with a smaller size)",
            )
        self._status(status)
        raise self.step_error(t, failed_call("fmi2DoStep", status))

    def native(self) -> bool:
        return self._fast

    def c_functions(self) -> tuple[int, int, int, int]:
        """The addresses of the fmi2Component and of the FMU's fmi2SetReal, fmi2DoStep and
        fmi2GetReal, for a stepping loop in C over this instance (``cosim.run.native``; the
        instance stays owned, initialised and freed here)."""
        if self.fmu is None:
            raise FmuStepError(self.name, "the instance is closed")
        if not self._fast:
            return super().c_functions()
        dll = self.fmu.dll
        funcs = [ctypes.cast(getattr(dll, f), ctypes.c_void_p).value for f in _STEP_FUNCTIONS]
        return (int(self.fmu.component), *funcs)


def _step_calls(inst: Fmi2CoSimulation) -> tuple:
    """(component, fmi2SetReal, fmi2DoStep, fmi2GetReal, input value references, input
    buffer, output value references, output buffer, unpack) for ``inst``'s bound variables:
    the FMU's own three functions as cffi function pointers of the project's extension. A
    status comes back as an ``int``."""
    from cosim._native import ffi

    c, set_real, do_step, get_real = inst.c_functions()
    return (
        ffi.cast("void *", c),
        ffi.cast("cosim_fmi2_set_real", set_real),
        ffi.cast("cosim_fmi2_do_step", do_step),
        ffi.cast("cosim_fmi2_get_real", get_real),
        ffi.new("unsigned int[]", inst.in_refs or [0]),
        ffi.new("double[]", max(1, inst.n_in)),
        ffi.new("unsigned int[]", inst.out_refs or [0]),
        ffi.new("double[]", max(1, inst.n_out)),
        ffi.unpack,
    )


def fmi2_accessors(fmu, fmi_type: str):
    """(set(vrs, values), get(vrs)) of an FMI 2.0 type on an fmpy FMU2 instance
    (enumerations are Integers in FMI 2.0)."""
    if fmi_type == "Real":
        return fmu.setReal, fmu.getReal
    if fmi_type in ("Integer", "Enumeration"):
        return fmu.setInteger, fmu.getInteger
    if fmi_type == "Boolean":
        return fmu.setBoolean, fmu.getBoolean
    if fmi_type == "String":
        return fmu.setString, fmu.getString
    raise ValueError(f"FMI 2.0 has no type {fmi_type}")


def fmi2_callbacks(logged):
    """fmi2 callbacks whose logger calls ``logged(status, category, message)``."""
    from fmpy import calloc, free
    from fmpy.fmi2 import (
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
        fmi2CallbackLoggerTYPE,
    )

    def logger(env, instance_name, status, category, message):
        logged(
            int(status),
            category.decode("utf-8", "replace") if category else "",
            message.decode("utf-8", "replace") if message else "",
        )

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(logger)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    return callbacks
