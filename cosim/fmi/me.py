"""The model-exchange adapter of the one host (``cosim.fmi.host``): an FMI 2.0 or 3.0 ME FMU
integrated between communication points, so the master steps it like any co-simulation FMU.

Initialisation: Initialization Mode, then the initial event iteration (``fmi2NewDiscreteStates``
/ ``fmi3UpdateDiscreteStates`` until no new discrete states are needed, at most
``max_iterations`` times), Continuous-Time Mode. A communication step from ``t`` to ``t + h``,
with the inputs set at ``t`` and held:

- the solver (``SolverSpec``: ``cvode``, ``euler`` or ``rk4``) integrates to the next stop: the
  end of the step, the model's next time event (``nextEventTime``) or, for fixed-step solvers,
  the next of ``substeps`` equal sub-steps;
- a **state event** is an event indicator changing sign (from ``z > 0`` to ``z <= 0`` or back,
  the convention of the Reference-FMUs' fmusim): CVODE finds the root itself (``CVodeRootInit``,
  to its own tolerance of about 100 machine epsilons of the time); a fixed-step solver bisects
  the step in which it happened down to ``event_tolerance`` (the state after the crossing is
  taken), or takes the event at the step's end (``locate_events = false``, as fmusim does);
- a **time event** is reached exactly (the step is shortened to it); a **step event** is
  ``completedIntegratorStep`` asking for Event Mode (when the FMU needs that call);
- at an event: Event Mode, the event iteration, Continuous-Time Mode, and CVODE is restarted
  there (``CVodeReInit``: the right-hand side was discontinuous);
- ``terminateSimulation`` ends the run at that time (``FmuTerminated``); more than
  ``max_events`` events in one communication step is chattering and fails naming the time; a
  non-finite derivative or state fails naming the state.

CVODE is also restarted at a communication point where an input changed (a discontinuity of
the right-hand side for its history: from the states at that point, interpolated when its last
internal step went past it), never otherwise; it stops exactly at a time event
(``CVodeSetStopTime``). The absolute tolerance is ``rtol`` times each state's nominal value
unless ``atol`` is given (as fmusim and FMPy do).
"""

from __future__ import annotations

import contextlib
import ctypes
import math

import numpy as np

from cosim.fmi.cs2 import fmi2_accessors, fmi2_callbacks
from cosim.fmi.cs3 import fmi3_accessors, fmi3_logger
from cosim.fmi.host import STATUS, FmuInstance, FmuStepError, FmuTerminated, fmi_major
from cosim.spec.solver import SolverSpec

_P = ctypes.POINTER(ctypes.c_double)


class ModelExchange(FmuInstance):
    """A model-exchange instance and its solver (see the module docstring)."""

    interface = "me"

    # ---------------------------------------------------------------- set-up
    def _instantiate(self, unzipdir: str, logging: bool) -> None:
        md = self.md
        self.version = fmi_major(md)
        self.spec = self.solver_spec or SolverSpec()
        if self.version == 2:
            from fmpy.fmi2 import FMU2Model

            self._callbacks = fmi2_callbacks(self._logged)
            fmu = FMU2Model(guid=md.guid, unzipDirectory=unzipdir,
                            modelIdentifier=md.modelExchange.modelIdentifier,
                            instanceName=self.name)  # fmt: skip
            fmu.instantiate(callbacks=self._callbacks, loggingOn=logging)
        else:
            from fmpy.fmi3 import FMU3Model

            fmu = FMU3Model(guid=md.guid, unzipDirectory=unzipdir,
                            modelIdentifier=md.modelExchange.modelIdentifier,
                            instanceName=self.name)  # fmt: skip
            fmu.instantiate(loggingOn=logging, logMessage=fmi3_logger(self._logged))
        self.fmu = fmu
        self.nx = int(md.numberOfContinuousStates or 0)
        self.nz = int(md.numberOfEventIndicators or 0)
        self.x = np.zeros(max(1, self.nx))
        self.dx = np.zeros(max(1, self.nx))
        self.z = np.zeros(max(1, self.nz))
        self._px, self._pdx, self._pz = (a.ctypes.data_as(_P) for a in (self.x, self.dx, self.z))
        self._needs_completed = bool(getattr(md.modelExchange, "needsCompletedIntegratorStep",
                                             True))  # fmt: skip
        self._next_event: float | None = None
        self._solver = None
        self._last_inputs: list[float] | None = None
        self._restart = False
        self._state_names = _state_names(md, self.nx)
        name = "fmi2CompletedIntegratorStep" if self.version == 2 else "fmi3CompletedIntegratorStep"
        self._completed_fn = fmu._functions.get(name) or getattr(fmu.dll, name)
        flag = ctypes.c_int if self.version == 2 else ctypes.c_bool
        self._flags = (flag(0), flag(0))

    def _setup_experiment(self) -> None:
        if self.version == 2:
            self.fmu.setupExperiment(tolerance=self.tolerance, startTime=self.start_time,
                                     stopTime=self.stop_time)  # fmt: skip

    def _enter_initialization(self) -> None:
        if self.version == 2:
            self.fmu.enterInitializationMode()
        else:
            self.fmu.enterInitializationMode(tolerance=self.tolerance,
                                             startTime=self.start_time,
                                             stopTime=self.stop_time)  # fmt: skip

    def _exit_initialization(self) -> None:
        self.fmu.exitInitializationMode()
        self._event_iteration(self.start_time, enter=False)
        self.fmu.enterContinuousTimeMode()
        self._read_states()
        self._read_indicators()
        self._solver = Cvode(self, self.start_time) if self.spec.name == "cvode" else None

    def _accessors(self, fmi_type: str):
        accessors = fmi3_accessors if self.version == 3 else fmi2_accessors
        return accessors(self.fmu, fmi_type)

    # ---------------------------------------------------------------- model calls
    def _read_states(self) -> None:
        if self.nx:
            self.fmu.getContinuousStates(self._px, self.nx)

    def _write_states(self, x: np.ndarray) -> None:
        if self.nx:
            self.x[:] = x
            self.fmu.setContinuousStates(self._px, self.nx)

    def _derivatives(self) -> np.ndarray:
        if not self.nx:
            return self.dx
        if self.version == 2:
            self.fmu.getDerivatives(self._pdx, self.nx)
        else:
            self.fmu.getContinuousStateDerivatives(self._pdx, self.nx)
        return self.dx

    def _read_indicators(self) -> np.ndarray:
        if self.nz:
            self.fmu.getEventIndicators(self._pz, self.nz)
        return self.z

    def _f(self, t: float, x: np.ndarray) -> np.ndarray:
        """The derivatives at (t, x) (a copy)."""
        self.fmu.setTime(t)
        self._write_states(x)
        return self._derivatives().copy()

    def _event_iteration(self, t: float, enter: bool = True) -> None:
        """Event Mode at ``t``, the event iteration, and the next time event; raises
        ``FmuTerminated`` when the model ends the simulation."""
        f = self.fmu
        if enter:
            f.enterEventMode()
        update = f.newDiscreteStates if self.version == 2 else f.updateDiscreteStates
        for _ in range(self.spec.max_iterations):
            needed, terminate, _, _, defined, next_time = update()
            if terminate:
                self.time = t
                raise FmuTerminated(self.name, t, log=self.log)
            if not needed:
                break
        else:
            raise FmuStepError(
                self.name,
                f"event iteration did not converge at t = {t:.6g} s in "
                f"{self.spec.max_iterations} iterations (solver.max_iterations)",
                log=self.log,
            )
        self._next_event = float(next_time) if defined else None

    # ---------------------------------------------------------------- a communication step
    def set_inputs(self, values) -> None:
        super().set_inputs(values)
        values = list(values)
        if self._solver is not None and values != self._last_inputs:
            self._restart = self._last_inputs is not None
        self._last_inputs = values

    def _advance(self, t: float, h: float) -> None:
        spec, f = self.spec, self.fmu
        t_end = self._point_after(t, h)
        now = t
        events = 0
        solver = self._solver
        if solver is not None and self._restart:
            self._restart = False
            self._read_states()
            solver.reset(now)
        sub = h / spec.substeps
        j = 0  # fixed step: the sub-steps done in this communication step
        while now < t_end and not _close(now, t_end):
            stop = t_end
            if spec.fixed_step:
                while j < spec.substeps and t + (j + 1) * sub <= now + _eps(now):
                    j += 1
                stop = t + (j + 1) * sub if j + 1 < spec.substeps else t_end
            timed = self._next_event is not None and self._next_event <= stop + _eps(stop)
            if timed:
                stop = max(self._next_event, now)
            if solver is not None:  # its right-hand side checks the derivatives (me_rhs.c)
                now, state_event = solver.step(now, stop, exact=timed)
            else:
                now, state_event = self._fixed_step(now, stop)
                self._check_finite(now)
            step_event = False
            if self._needs_completed:
                step_event, terminate = self._completed()
                if terminate:
                    self.time = now
                    raise FmuTerminated(self.name, now, log=self.log)
            time_event = timed and _close(now, self._next_event)
            if time_event or state_event or step_event:
                events += 1
                if events > spec.max_events:
                    raise FmuStepError(
                        self.name, f"chattering: more than {spec.max_events} events in the "
                        f"communication step from t = {t:.6g} s (the last at t = {now:.9g} s; "
                        "solver.max_events)", log=self.log)  # fmt: skip
                self._event_iteration(now)
                f.enterContinuousTimeMode()
                self._read_states()
                self._read_indicators()
                if solver is not None:
                    solver.reset(now)
        if now != t_end:
            f.setTime(t_end)

    def _completed(self) -> tuple[bool, bool]:
        """completedIntegratorStep(noSetFMUStatePriorToCurrentPoint = true): (enter event
        mode, terminate simulation), through the FMU's own function (no fmpy wrapper)."""
        a, b = self._flags
        if self.version == 2:
            status = self._completed_fn(self.fmu.component, 1, ctypes.byref(a), ctypes.byref(b))
        else:
            status = self._completed_fn(self.fmu.component, True, ctypes.byref(a),
                                        ctypes.byref(b))  # fmt: skip
        if status > 1:
            self._mark(_Status(status, "completedIntegratorStep"))
            raise RuntimeError(f"completedIntegratorStep returned {STATUS[status]}")
        return bool(a.value), bool(b.value)

    def _bound(self) -> None:
        """Real/Float64 outputs read by the FMU's own GetReal/GetFloat64 (cffi), without
        fmpy's per-call wrapper."""
        self._fast_out = False
        if self.fmu is None or not self.n_out:
            return
        if any(t not in ("Real", "Float64") for t in self.out_types):
            return
        from cosim._native import ffi

        dll = self.fmu.dll
        if self.version == 2:
            self._get = ffi.cast("cosim_fmi2_get_real", _address(dll, "fmi2GetReal"))
        else:
            from cosim.fmi.cs3 import _ffi

            self._get = _ffi().cast("fmi3_get_f64", _address(dll, "fmi3GetFloat64"))
        self._c = ffi.cast("void *", int(self.fmu.component))
        self._out_vr = ffi.new("unsigned int[]", self.out_refs)
        self._out_buf = ffi.new("double[]", self.n_out)
        self._unpack = ffi.unpack
        self._fast_out = True

    def _read_outputs(self) -> list[float]:
        if not self._fast_out:
            return super()._read_outputs()
        n = self.n_out
        if self.version == 2:
            status = self._get(self._c, self._out_vr, n, self._out_buf)
        else:
            status = self._get(self._c, self._out_vr, n, self._out_buf, n)
        if status > 1:
            self._mark(_Status(status, "GetReal"))
            raise RuntimeError(f"reading the outputs returned {STATUS[status]}")
        return self._unpack(self._out_buf, n)

    def _point_after(self, t: float, h: float) -> float:
        """The communication point after ``t``: ``t_0 + (k + 1) h`` as the master computes
        it (not ``t + h``, which differs in the last bits), the stop time for the last step."""
        stop, end = self.stop_time, t + h
        tol = 1e-12 * max(1.0, abs(end))
        if stop is not None and abs(end - stop) <= tol:
            return float(stop)
        grid = self.start_time + (round((t - self.start_time) / h) + 1) * h
        return grid if abs(grid - end) <= tol else end

    def _fixed_step(self, t0: float, t1: float) -> tuple[float, bool]:
        """One Euler or RK4 step from ``t0`` to ``t1`` (of ``t1 - t0``, as fmusim's Euler; the
        states and indicators left at the end, or at the located state event); returns (time
        reached, state event)."""
        dt = t1 - t0
        x0 = self.x.copy()
        z0 = self.z.copy()
        k1 = self._f(t0, x0) if self.nx else None
        x1 = self._scheme(t0, x0, k1, dt)
        self.fmu.setTime(t1)
        self._write_states(x1)
        z1 = self._read_indicators().copy()
        if not self.nz or not _crossed(z0, z1):
            return t1, False
        if not self.spec.locate_events or not self.nx:
            return t1, True
        lo, hi = 0.0, dt  # bisection of the step length: no crossing at lo, one at hi
        x_hi = x1
        while hi - lo > self.spec.event_tolerance:
            mid = 0.5 * (lo + hi)
            xm = self._scheme(t0, x0, k1, mid)
            self.fmu.setTime(t0 + mid)
            self._write_states(xm)
            if _crossed(z0, self._read_indicators()):
                hi, x_hi = mid, xm
            else:
                lo = mid
        self.fmu.setTime(t0 + hi)
        self._write_states(x_hi)
        self._read_indicators()
        return t0 + hi, True

    def _scheme(self, t: float, x: np.ndarray, k1, dt: float) -> np.ndarray:
        if not self.nx:
            return x
        if self.spec.name == "euler":
            return x + dt * k1
        k2 = self._f(t + dt / 2, x + dt / 2 * k1)
        k3 = self._f(t + dt / 2, x + dt / 2 * k2)
        k4 = self._f(t + dt, x + dt * k3)
        return x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

    def _check_finite(self, t: float) -> None:
        if self.nx and not math.isfinite(float(self.x.sum())):
            i = int(np.flatnonzero(~np.isfinite(self.x))[0])
            raise FmuStepError(self.name, f"state {self._state_names[i]} is {self.x[i]} at "
                               f"t = {t:.6g} s (non-finite)", log=self.log)  # fmt: skip


class _Status(Exception):
    """A failed FMI call's status, for ``FmuInstance._mark``."""

    def __init__(self, status: int, function: str):
        super().__init__(function)
        self.status, self.function = status, function


def _crossed(z0: np.ndarray, z1: np.ndarray) -> bool:
    return bool(np.any((z0 <= 0) & (z1 > 0) | (z0 > 0) & (z1 <= 0)))


def _eps(t: float) -> float:
    return 1e-12 * max(1.0, abs(t))


def _close(a: float, b: float) -> bool:
    return abs(a - b) <= _eps(b)


def _state_names(md, nx: int) -> list[str]:
    """The names of the continuous states (the derivatives' ``derivative`` variables)."""
    names = []
    for d in getattr(md, "derivatives", []) or []:
        v = getattr(d, "variable", None)
        state = getattr(v, "derivative", None)
        names.append(state.name if state is not None else getattr(v, "name", "?"))
    return (names + [f"x[{i}]" for i in range(len(names), nx)])[:nx]


class Cvode:
    """SUNDIALS CVODE (BDF, Newton, dense) over one ME instance, through FMPy's bindings of
    the library it ships. The right-hand side and the root function are C
    (``fmus/master/me_rhs.c``: the FMU's own SetTime, SetContinuousStates, GetDerivatives and
    GetEventIndicators, called with no Python in between)."""

    def __init__(self, me: ModelExchange, t0: float):
        from fmpy.sundials import (
            CV_BDF,
            NV_DATA_S,
            SUN_COMM_NULL,
            CVodeCreate,
            CVodeInit,
            CVodeRootInit,
            CVodeSetLinearSolver,
            CVodeSetMaxNumSteps,
            CVodeSetMaxStep,
            CVodeSetNoInactiveRootWarn,
            CVodeSVtolerances,
            CVRhsFn,
            CVRootFn,
            N_VNew_Serial,
            SUNContext,
            SUNContext_Create,
            SUNDenseMatrix,
            SUNLinSol_Dense,
        )
        from fmpy.sundials.libraries import sundials_core, sundials_cvode

        from cosim._native import ffi, lib

        self.me, spec = me, me.spec
        self.nx = max(1, me.nx)
        self.ctx = SUNContext()
        _ok(SUNContext_Create(SUN_COMM_NULL, ctypes.byref(self.ctx)), "SUNContext_Create")
        self.y = N_VNew_Serial(self.nx, self.ctx)
        self.abstol = N_VNew_Serial(self.nx, self.ctx)
        self.py = NV_DATA_S(self.y)
        atol = np.ctypeslib.as_array(NV_DATA_S(self.abstol), (self.nx,))
        if spec.atol is not None:
            atol[:] = spec.atol
        else:  # rtol times each state's nominal value, as fmusim and FMPy
            atol[:] = 1.0
            if me.nx:
                me.fmu.getNominalsOfContinuousStates(NV_DATA_S(self.abstol), me.nx)
            atol *= spec.rtol
        # the C right-hand side: the FMU's functions, N_VGetArrayPointer of the library
        dll, v3 = me.fmu.dll, me.version == 3
        names = ("fmi3SetTime", "fmi3SetContinuousStates", "fmi3GetContinuousStateDerivatives",
                 "fmi3GetEventIndicators") if v3 else ("fmi2SetTime", "fmi2SetContinuousStates",
                 "fmi2GetDerivatives", "fmi2GetEventIndicators")  # fmt: skip
        rhs = self.rhs = ffi.new("cosim_me_rhs *")
        rhs.instance = ffi.cast("void *", int(me.fmu.component))
        for field, name in zip(("set_time", "set_states", "get_derivatives", "get_indicators"),
                               names, strict=True):  # fmt: skip
            setattr(rhs, field, ffi.cast(ffi.typeof(getattr(rhs, field)), _address(dll, name)))
        rhs.nv_data = ffi.cast(ffi.typeof(rhs.nv_data),
                               _address(sundials_core, "N_VGetArrayPointer"))  # fmt: skip
        rhs.nx, rhs.nz = me.nx, me.nz
        self._f = CVRhsFn(int(ffi.cast("uintptr_t", ffi.addressof(lib, "cosim_me_f"))))
        self._g = CVRootFn(int(ffi.cast("uintptr_t", ffi.addressof(lib, "cosim_me_g"))))
        self.mem = CVodeCreate(CV_BDF, self.ctx)
        self._load()
        _ok(CVodeInit(self.mem, self._f, t0, self.y), "CVodeInit")
        user = sundials_cvode.CVodeSetUserData
        user.argtypes, user.restype = [ctypes.c_void_p, ctypes.c_void_p], ctypes.c_int
        _ok(user(self.mem, int(ffi.cast("uintptr_t", rhs))), "CVodeSetUserData")
        _ok(CVodeSVtolerances(self.mem, spec.rtol, self.abstol), "CVodeSVtolerances")
        _ok(CVodeRootInit(self.mem, me.nz, self._g), "CVodeRootInit")
        self.A = SUNDenseMatrix(self.nx, self.nx, self.ctx)
        self.LS = SUNLinSol_Dense(self.y, self.A, self.ctx)
        _ok(CVodeSetLinearSolver(self.mem, self.LS, self.A), "CVodeSetLinearSolver")
        if spec.max_step is not None:
            _ok(CVodeSetMaxStep(self.mem, spec.max_step), "CVodeSetMaxStep")
        _ok(CVodeSetMaxNumSteps(self.mem, 100000), "CVodeSetMaxNumSteps")
        _ok(CVodeSetNoInactiveRootWarn(self.mem), "CVodeSetNoInactiveRootWarn")
        self._stop = sundials_cvode.CVodeSetStopTime
        self._stop.argtypes, self._stop.restype = [ctypes.c_void_p, ctypes.c_double], ctypes.c_int
        self._clear_stop = sundials_cvode.CVodeClearStopTime
        self._clear_stop.argtypes, self._clear_stop.restype = [ctypes.c_void_p], ctypes.c_int
        from fmpy.sundials import CVode

        self._cvode = CVode
        self._tret = ctypes.c_double(0.0)
        self._ptret = ctypes.byref(self._tret)
        self._stopped = False
        self._yview = np.ctypeslib.as_array(self.py, (self.nx,))[: me.nx]
        prefix = "fmi3" if v3 else "fmi2"
        self._set_time = me.fmu._functions.get(f"{prefix}SetTime")
        self._set_states = me.fmu._functions.get(f"{prefix}SetContinuousStates")

    def _load(self) -> None:
        y = np.ctypeslib.as_array(self.py, (self.nx,))
        y[:] = self.me.x[: self.nx] if self.me.nx else 0.0

    def _why(self) -> str:
        """What the C right-hand side said about its failure ('' if nothing)."""
        me, rhs = self.me, self.rhs
        if rhs.failure == 2:
            i = int(rhs.bad_state)
            return (f"the derivative of state {me._state_names[i]} is not finite at t = "
                    f"{rhs.bad_time:.6g} s")  # fmt: skip
        if rhs.failure == 1:
            status = int(rhs.fmi_status)
            if status == 4:
                me.state = "fatal"
            elif status == 3:
                me.state = "error"
            return f"an FMI call of the right-hand side returned {STATUS[status]}"
        return ""

    def step(self, t: float, t_next: float, exact: bool = False) -> tuple[float, bool]:
        """Integrate from ``t`` to ``t_next`` or to the first root before (``exact``: not one
        internal step past ``t_next``, which is then a time event); the FMU is left at the time
        reached with its states (interpolated when CVODE went past); (time, root found)."""
        me = self.me
        if t_next <= t:
            return t, False
        if exact:
            self._stop(self.mem, t_next)
            self._stopped = True
        elif self._stopped:
            self._clear_stop(self.mem)
            self._stopped = False
        tret = self._tret
        self.rhs.failure = 0
        flag = self._cvode(self.mem, t_next, self.y, self._ptret, 1)  # CV_NORMAL
        if flag < 0:
            why = self._why()
            raise FmuStepError(me.name, f"CVODE failed (flag {flag}) between t = {t:.6g} and "
                               f"{t_next:.6g} s{': ' + why if why else ''}{me.log_text()}",
                               log=me.log)  # fmt: skip
        c = me.fmu.component
        status = self._set_time(c, tret.value)
        if me.nx:
            me.x[:] = self._yview
            status = max(status, self._set_states(c, me._px, me.nx))
        if status > 1:
            me._mark(_Status(status, "SetTime"))
            raise FmuStepError(
                me.name,
                f"setting the time or the states at t = {tret.value:.6g}"
                f" s returned {STATUS[status]}{me.log_text()}",
                log=me.log,
            )
        root = flag == 2  # CV_ROOT_RETURN
        if root:
            me._read_indicators()
        return tret.value, root

    def reset(self, t: float) -> None:
        """Restart at ``t`` from the FMU's states (after an event or an input change)."""
        from fmpy.sundials import CVodeReInit

        self._load()
        _ok(CVodeReInit(self.mem, t, self.y), "CVodeReInit")

    def __del__(self):
        from fmpy.sundials import CVodeFree

        with contextlib.suppress(Exception):
            CVodeFree(ctypes.byref(ctypes.c_void_p(self.mem)))


def _address(dll, name: str) -> int:
    """The address of a C function of a loaded library."""
    return ctypes.cast(getattr(dll, name), ctypes.c_void_p).value


def _ok(status: int, call: str) -> None:
    if status != 0:
        raise RuntimeError(f"{call} failed with flag {status}")
