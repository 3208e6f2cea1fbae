"""The FMI 3.0 co-simulation adapter of the one host (``cosim.fmi.host``).

``fmi3InstantiateCoSimulation`` without event mode or early return (a fixed-step master),
values by type (Float32/64, Int8 ... UInt64, Boolean, String; enumerations as Int64),
``fmi3EnterInitializationMode(tolerance, start, stop)``; a step is ``fmi3DoStep(t, h,
fmi3True)``: ``terminateSimulation`` ends the run at ``lastSuccessfulTime``
(``FmuTerminated``); an ``earlyReturn`` (which the FMU may not do here) is a step failure.
When every bound input and output is Float64, fmi3SetFloat64, fmi3DoStep and fmi3GetFloat64
are called as C function pointers (cffi, ABI level), without fmpy's per-call wrappers.
"""

from __future__ import annotations

import ctypes
import functools

from cosim.fmi.host import FmuInstance, FmuTerminated, failed_call

_TYPES = ("Float32", "Float64", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64",
          "UInt64", "Boolean", "String")  # fmt: skip


@functools.cache
def _ffi():
    import cffi

    ffi = cffi.FFI()
    ffi.cdef(
        "typedef int (*fmi3_set_f64)(void *, const unsigned int *, size_t, const double *,"
        " size_t);"
        "typedef int (*fmi3_get_f64)(void *, const unsigned int *, size_t, double *, size_t);"
        "typedef int (*fmi3_do_step)(void *, double, double, bool, bool *, bool *, bool *,"
        " double *);"
    )
    return ffi


class Fmi3CoSimulation(FmuInstance):
    """An FMI 3.0 co-simulation instance (see the module docstring)."""

    version = 3
    interface = "cs"

    def _instantiate(self, unzipdir: str, logging: bool) -> None:
        from fmpy.fmi3 import FMU3Slave

        fmu = FMU3Slave(
            guid=self.md.guid,
            unzipDirectory=unzipdir,
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName=self.name,
        )
        fmu.instantiate(loggingOn=logging, logMessage=fmi3_logger(self._logged))
        self.fmu = fmu

    def _enter_initialization(self) -> None:
        self.fmu.enterInitializationMode(tolerance=self.tolerance, startTime=self.start_time,
                                         stopTime=self.stop_time)  # fmt: skip

    def _accessors(self, fmi_type: str):
        return fmi3_accessors(self.fmu, fmi_type)

    def _bound(self) -> None:
        self._fast = all(t == "Float64" for t in (*self.in_types, *self.out_types))
        if self._fast and self.fmu is not None:
            ffi, dll = _ffi(), self.fmu.dll

            def fn(name, typ):
                return ffi.cast(typ, ctypes.cast(getattr(dll, name), ctypes.c_void_p).value)

            self._c = ffi.cast("void *", int(self.fmu.component))
            self._set = fn("fmi3SetFloat64", "fmi3_set_f64")
            self._get = fn("fmi3GetFloat64", "fmi3_get_f64")
            self._do = fn("fmi3DoStep", "fmi3_do_step")
            self._in_vr = ffi.new("unsigned int[]", self.in_refs or [0])
            self._out_vr = ffi.new("unsigned int[]", self.out_refs or [0])
            self._in_buf = ffi.new("double[]", max(1, self.n_in))
            self._out_buf = ffi.new("double[]", max(1, self.n_out))
            self._flags = ffi.new("bool[3]")
            self._last = ffi.new("double *")
            self._unpack = ffi.unpack

    def do_step(self, t: float, h: float, inputs) -> list[float]:
        """The Float64 fast path in one function (as the FMI 2.0 adapter's): set, step, get."""
        if not self._fast:
            return super().do_step(t, h, inputs)
        c, n_in, n_out, flags = self._c, self.n_in, self.n_out, self._flags
        if n_in:
            self._in_buf[0:n_in] = inputs
            if (status := self._set(c, self._in_vr, n_in, self._in_buf, n_in)) > 1:
                self._status(status)
                raise self.step_error(t, failed_call("fmi3SetFloat64", status))
        status = self._do(c, t, h, True, flags, flags + 1, flags + 2, self._last)
        if status > 1 or flags[1] or flags[2]:
            return self._ended(t, h, status)
        if n_out and (status := self._get(c, self._out_vr, n_out, self._out_buf, n_out)) > 1:
            self._status(status)
            raise self.step_error(t, failed_call("fmi3GetFloat64", status))
        self.time = t + h
        return self._unpack(self._out_buf, n_out)

    def _ended(self, t: float, h: float, status: int) -> list[float]:
        """After a fast-path fmi3DoStep that failed, terminated or returned early."""
        terminate, last = bool(self._flags[1]), float(self._last[0])
        if status > 1 and not (status == 2 and terminate):
            self._status(status)
            raise self.step_error(t, failed_call("fmi3DoStep", status))
        if terminate:
            self.time = last
            exc = FmuTerminated(self.name, last, log=self.log)
            try:
                exc.outputs = self._read_outputs()
            except Exception:  # noqa: BLE001 - the outputs then are unknown
                exc.outputs = None
            raise exc
        raise self.step_error(t, f"fmi3DoStep returned early at t = {last:.6g} s (early "
                              "return was not allowed)")  # fmt: skip

    def _read_outputs(self) -> list[float]:
        if not self._fast:
            return super()._read_outputs()
        n = self.n_out
        if n and (status := self._get(self._c, self._out_vr, n, self._out_buf, n)) > 1:
            self._status(status)
            raise RuntimeError(failed_call("fmi3GetFloat64", status))
        return self._unpack(self._out_buf, n)

    def set_inputs(self, values) -> None:
        if not self._fast:
            return super().set_inputs(values)
        n = self.n_in
        self._in_buf[0:n] = values
        if (status := self._set(self._c, self._in_vr, n, self._in_buf, n)) > 1:
            self._status(status)
            raise RuntimeError(failed_call("fmi3SetFloat64", status))

    def _advance(self, t: float, h: float) -> None:
        if self._fast:
            flags, last = self._flags, self._last
            status = self._do(self._c, t, h, True, flags, flags + 1, flags + 2, last)
            terminate, early, last_time = bool(flags[1]), bool(flags[2]), float(last[0])
        else:
            ev, term, er, lt = (ctypes.c_bool(), ctypes.c_bool(), ctypes.c_bool(),
                                ctypes.c_double())  # fmt: skip
            status = self.fmu._functions["fmi3DoStep"](
                self.fmu.component, t, h, True, ctypes.byref(ev), ctypes.byref(term),
                ctypes.byref(er), ctypes.byref(lt))  # fmt: skip
            terminate, early, last_time = term.value, er.value, lt.value
        if status > 1 and not (status == 2 and terminate):
            self._status(status)
            raise self.step_error(t, failed_call("fmi3DoStep", status))
        if terminate:
            self.time = last_time
            raise FmuTerminated(self.name, last_time, log=self.log)
        if early:
            raise self.step_error(
                t,
                f"fmi3DoStep returned early at t = {last_time:.6g} s "
                "(early return was not allowed)",
            )

    def _status(self, status: int) -> None:
        if status == 4:
            self.state = "fatal"
        elif status == 3:
            self.state = "error"


def fmi3_accessors(fmu, fmi_type: str):
    """(set(vrs, values), get(vrs)) of an FMI 3.0 type on an fmpy FMU3 instance
    (enumerations are Int64 in FMI 3.0)."""
    if fmi_type == "Enumeration":
        fmi_type = "Int64"
    if fmi_type not in _TYPES:
        raise ValueError(f"FMI 3.0 type {fmi_type} cannot be set or read here")
    return getattr(fmu, f"set{fmi_type}"), getattr(fmu, f"get{fmi_type}")


def fmi3_logger(logged):
    """A log message function (fmpy wraps it as the fmi3LogMessageCallback) calling
    ``logged(status, category, message)``."""

    def log(env, status, category, message):
        logged(
            int(status),
            category.decode("utf-8", "replace") if category else "",
            message.decode("utf-8", "replace") if message else "",
        )

    return log
