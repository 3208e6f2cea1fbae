"""The native backend: the FMUs of the one host, stepped by a loop in C.

``NativeBackend`` instantiates and initialises every FMU exactly as ``LocalBackend`` does
(``cosim.fmi.FmuInstance``: the same FMI calls, parameters and checks), then hands the C loop
of the core (``fmus/master/master_loop.c``, compiled into ``cosim._core`` by ``pip install``)
each instance's ``fmi2Component``, its ``fmi2SetReal``, ``fmi2DoStep`` and ``fmi2GetReal``,
the value references of its bound inputs and outputs and the ``Wiring`` columns its inputs
come from. ``advance(k, n, h, out)`` is then one C call: ``n`` communication steps, every
output of every step written straight into the caller's rows (the run record), no Python per
step.

The scheme is ``SteppedBackend``'s, the same calls with the same values in the same order
(t_k = k h; Jacobi; Gauss-Seidel level by level, direct inputs from the step's new outputs,
delayed ones from t_k), so the results are bit for bit those of the local backend, for both
couplings. Faults stay what they are locally: a call above ``fmi2Warning`` ends the call with
the rows done so far kept and becomes ``ComponentFailure`` naming the component, with the
message ``FmuInstance`` would give (its log's last line included); ``busy()`` tells the
master's watchdog which component is inside an FMI call, and since when it made no progress
(the C loop counts its calls; nothing is timed per step), so a hung FMU is named after
``step_timeout`` as locally. Any FMI 2.0 co-simulation FMU the host loads can be stepped
this way (a pythonfmu FMU too: its calls take the interpreter lock themselves, which the C
call released). Every other instance (FMI 3.0, model exchange with its solver, signals other
than Real) is a ``host_step`` unit: the loop calls back into its adapter's ``do_step`` at its
place in the order, so a scenario mixing kinds runs natively, with the local results.
"""

from __future__ import annotations

import math
import time

import numpy as np

from cosim.fmi import FmuError, FmuTerminated, capture_stderr, failed_call
from cosim.run.backend import LocalBackend
from cosim.run.faults import ComponentFailure, ComponentTerminated
from cosim.run.wiring import input_columns

#: the FMI call named in a failure, by the loop's COSIM_LOOP_* code
_CALLS = {1: "fmi2SetReal", 2: "fmi2DoStep", 3: "fmi2GetReal"}


class NativeBackend(LocalBackend):
    """Every FMU in this process (``LocalBackend``'s instances), stepped ``n`` steps per call
    by the C loop (see the module docstring).

    ``recorded``: the run records only these columns of ``Wiring.columns`` (a sweep's case:
    the columns its metrics and kept signals read, ``cosim.sweep.runner``), in a column-major
    record (:meth:`new_record`, which the master asks for) made in ``buffers`` (a dict the
    caller keeps from run to run: the record's array is reused, so a record is valid until the
    next run with the same ``buffers``). The C loop then makes each step's outputs in its own
    row and copies the recorded ones, and checks every output finite: :attr:`nonfinite` is the
    first one that is not, (row, column), as a scan of the whole record row by row would find
    it. The values recorded are those of a run recording every column, bit for bit. Not with
    scenario events (they read every output of a row).

    ``reduce`` (with ``recorded``): the summary's reductions (``cosim.results.Reductions``,
    fmus/master/metrics.c) made by the C loop as it steps, fed every step's outputs (the loop's
    ``row_hook``), row 0 here: :attr:`reductions`, which ``cosim.results.metrics`` takes for
    the record, so the record need not hold the columns they read; the numbers are those of
    the record of every column reduced after the run, bit for bit (the same C code, the same
    values in the same order)."""

    mode = "native"

    def __init__(self, *args, recorded=None, buffers: dict | None = None, reduce=False,
                 **kwargs):  # fmt: skip
        super().__init__(*args, **kwargs)
        self._loop = None
        self._keep: list = []  # the C arrays the loop points into
        self._seen = (-1, -1)  # (unit, calls) at the watchdog's last look
        self._since = 0.0
        #: the recorded columns' indices in ``Wiring.columns`` (None: every column)
        self._rec: list[int] | None = None
        self.recorded: list[str] = list(self.w.columns)
        self._buffers = buffers
        #: with ``recorded``: the first non-finite output of the run, (row, column name), or
        #: None; False without (the outputs are not checked: the record holds them all)
        self.nonfinite: tuple[int, str] | None | bool = False
        if recorded is not None:
            if self.sc.events:
                raise ValueError("recorded: a scenario with events records every column")
            index = {c: i for i, c in enumerate(self.w.columns)}
            unknown = [c for c in recorded if c not in index]
            if unknown:
                raise ValueError(f"recorded: not an output of the scenario: {unknown[0]!r}")
            self._rec = [index[c] for c in recorded]
            self.recorded = list(recorded)
            self.nonfinite = None
        elif reduce:
            raise ValueError("reduce: only with recorded (a run recording every column is "
                             "reduced from its record)")
        self._reduce = reduce
        #: with ``reduce``: the run's reductions so far (``cosim.results.Reductions``), made
        #: by :meth:`new_record`
        self.reductions = None

    def new_record(self, run_id: str):
        """The master's record of the run: ``RunRecord.for_scenario``'s, or with ``recorded``
        only those columns, column-major, in the array of ``buffers`` (see the class)."""
        from cosim.results import RunRecord

        if self._rec is None:
            return RunRecord.for_scenario(self.sc, run_id, self.w.columns, self.mode)
        rec = RunRecord.for_scenario(self.sc, run_id, [], self.mode)  # its time column
        shape = (len(rec.data), 1 + len(self._rec))
        buffers = self._buffers if self._buffers is not None else {}
        data = buffers.get(shape)
        if data is None:
            buffers.clear()
            data = buffers[shape] = np.empty(shape, order="F")
        data[:, 0] = rec.data[:, 0]
        rec.columns, rec.data = list(self.recorded), data
        if self._reduce:
            from cosim.results import Reductions

            self.reductions = Reductions(rec.summary_roles, self.w.columns)
            self.reductions.times = data[:, 0]
        return rec

    # ---- progress (read by the master and its watchdog, also while the C loop runs)
    @property
    def completed(self) -> int:
        loop = self._loop
        return int(loop.completed) if loop is not None else self._completed

    @completed.setter
    def completed(self, value: int) -> None:
        self._completed = value
        loop = getattr(self, "_loop", None)
        if loop is not None:
            loop.completed = value

    def start(self, initial_inputs: str = "outputs") -> list[float]:
        """The initial outputs, row 0 of the record (with ``recorded``: those columns)."""
        values = super().start(initial_inputs)
        try:
            self._build_loop()
        except BaseException:
            self.close()
            raise
        if self._rec is None:
            return values
        bad = [j for j, v in enumerate(values) if not math.isfinite(v)]
        if bad:
            self.nonfinite = (0, self.w.columns[bad[0]])
        if self.reductions is not None:
            self.reductions.row(self.reductions.times[0], values)  # row 0
        return [values[j] for j in self._rec]

    def _build_loop(self) -> None:
        w = self.w
        order = [i for level in w.levels for i in level]
        units = [(self.components[i], input_columns(w, i, self._jacobi), w.offsets[i],
                  w.transforms[i] if w.transforms else []) for i in order]  # fmt: skip
        # a component that exchanges Strings, or whose connected inputs an event may hold,
        # steps through the host callback: its Strings set before and read after the step
        # (cosim.run.strings), its held inputs in place, as in the Python loop
        hosted = self._touched | self._held_by_events()
        steps = {n: self._host_do_step(i) for n, i in enumerate(order) if i in hosted}
        self._loop, self._keep = c_loop(units, self._prev, self.time_grid, steps)
        self._loop.completed = self._completed
        if self._rec is not None:
            from cosim._native import ffi

            loop = self._loop
            cols = ffi.new("size_t[]", self._rec or [0])
            nxt = ffi.new("double[]", max(1, len(w.columns)))
            loop.rec_cols, loop.n_rec, loop.next = cols, len(self._rec), nxt
            self._keep += [cols, nxt]
            if self.reductions is not None:
                from cosim._native import lib

                loop.row_hook = ffi.addressof(lib, "cosim_metrics_on_row")
                loop.row_ctx = self.reductions.c
        self._order = order

    def advance(self, k: int, n: int, h: float, out: np.ndarray) -> None:
        from cosim._native import ffi, lib

        loop = self._loop
        if self._rec is None:
            ncol = len(self.w.columns)
            direct = (out.dtype == np.float64 and out.flags.writeable and out.ndim == 2
                      and out.shape == (n, ncol) and (ncol <= 1 or out.strides[1] == 8)
                      and out.strides[0] % 8 == 0 and out.strides[0] >= 8 * ncol)  # fmt: skip
        else:  # the recorded columns, at any stride (a column-major record)
            direct = (out.dtype == np.float64 and out.flags.writeable and out.ndim == 2
                      and out.shape == (n, len(self._rec)) and min(out.strides) > 0
                      and out.strides[0] % 8 == 0 and out.strides[1] % 8 == 0)  # fmt: skip
        rows = out if direct else np.empty(out.shape)
        if self._rec is not None:
            loop.col_stride = rows.strides[1] // 8 if rows.ndim == 2 else 1
        with capture_stderr(self._note):
            status = lib.cosim_loop_advance(loop, k, n, h, ffi.cast("double *", rows.ctypes.data),
                                            rows.strides[0] // 8)  # fmt: skip
        done = int(loop.completed) - k
        if not direct:
            out[:done] = rows[:done]
        if self._rec is not None and loop.nonfinite_step and self.nonfinite is None:
            self.nonfinite = (int(loop.nonfinite_step), self.w.columns[loop.nonfinite_col])
        last = k + done - 1  # the last step finished: every FmuInstance is at t_k+done
        for c in self.components:
            c.time = last * h + h
        if status != 0:
            unit = int(loop.failed_unit)
            comp = self.components[self._order[unit]]
            t, code = float(loop.failed_time), int(loop.failed_status)
            fault, comp.native_fault = getattr(comp, "native_fault", None), None
            if isinstance(fault, FmuTerminated):  # a unit stepped by the host ended the run
                self._finish_step(unit, fault, k + done, h, out, done)
            if isinstance(fault, FmuError):
                raise ComponentFailure(fault.component, fault.reason)
            if fault is not None:
                raise fault
            if loop.failed_call == 2:  # fmi2DoStep: Discard asks whether the slave terminated
                try:
                    comp._after_step(t, self._step_of(k + done, h), code)
                except FmuTerminated as ended:
                    self._finish_step(unit, ended, k + done, h, out, done)
                except FmuError as exc:
                    raise ComponentFailure(exc.component, exc.reason) from None
            comp._status(code)
            what = failed_call(_CALLS[loop.failed_call], code)
            exc: FmuError = comp.step_error(t, what)
            raise ComponentFailure(exc.component, exc.reason)

    def _held_by_events(self) -> set[int]:
        """The components with a connected input some scenario event overrides."""
        w = self.w
        return {w.names.index(c) for e in self.sc.events for c, name in e.override
                if name in w.inputs[w.names.index(c)]}  # fmt: skip

    def _host_do_step(self, i: int):
        comp, strings = self.components[i], self.strings
        strung = i in self._touched

        def do_step(t: float, h: float, inputs):
            if self._overrides:
                inputs = self._held(i, inputs)
            if strung:
                strings.before(i, t)
            try:
                return comp.do_step(t, h, inputs)
            finally:
                if strung:
                    strings.after(i, t)

        return do_step

    def _step_of(self, k: int, h: float) -> float:
        t0, n, t_stop = self.time_grid
        return t_stop - (t0 + k * h) if k == n - 1 else h

    def _finish_step(self, unit: int, ended: FmuTerminated, k: int, h: float, out, row: int):
        """A unit of the C loop terminated in step ``k``: the units after it finish the step
        here (the same inputs the C loop would give them), the row is kept when the
        terminated unit reached the step's end, and the run ends (``ComponentTerminated``)."""
        from cosim.run.wiring import transformed

        loop, w = self._loop, self.w
        ncol = len(w.columns)
        prev = list(loop.prev[0:ncol])
        if self._rec is not None:  # the step's outputs so far are in the loop's own row
            nxt = list(loop.next[0:ncol]) if row < len(out) else list(prev)
        else:
            nxt = [float(x) for x in out[row]] if row < len(out) else list(prev)
        t0 = self.time_grid[0]
        t, hk = t0 + k * h, self._step_of(k, h)
        comp = self.components[self._order[unit]]
        lo = w.offsets[self._order[unit]]
        nxt[lo : lo + comp.n_out] = ended.outputs if ended.outputs is not None else comp.outputs()
        for i in self._order[unit + 1 :]:
            src = input_columns(w, i, self._jacobi)
            values = transformed(w, i, [prev[c] if c < ncol else nxt[c - ncol] for c in src])
            c = self.components[i]
            step = self._host_do_step(i)
            try:
                o = step(t, hk, values)
            except FmuTerminated as exc:
                o = exc.outputs if exc.outputs is not None else c.outputs()
            nxt[w.offsets[i] : w.offsets[i] + c.n_out] = o
        if ended.time >= t + hk - 1e-9 * max(1.0, abs(t + hk)) and row < len(out):
            out[row] = nxt if self._rec is None else [nxt[j] for j in self._rec]
            loop.completed = k + 1
            for c in self.components:
                c.time = t + hk
        raise ComponentTerminated(ended.component, ended.time)

    def _current(self) -> str | None:
        loop = self._loop
        i = int(loop.current) if loop is not None else -1
        return self.components[self._order[i]].name if i >= 0 else None

    def _note(self, text: str) -> None:
        name = self._current()
        for c in self.components:
            if c.name == name:
                c._note(text)

    def busy(self) -> tuple[str, float] | None:
        """The component inside an FMI call of the C loop, and since when the loop made no
        call (``time.monotonic``; None when it is between calls or not running)."""
        loop = self._loop
        if loop is None:
            return None
        unit, calls = int(loop.current), int(loop.calls)
        if unit < 0:
            self._seen = (-1, -1)
            return None
        if (unit, calls) != self._seen:
            self._seen, self._since = (unit, calls), time.monotonic()
        return self.components[self._order[unit]].name, self._since

    def close(self, failed: bool = False) -> None:
        loop, self._loop = self._loop, None  # the FMUs' functions go with their instances
        if loop is not None:
            self._completed = int(loop.completed)
        super().close(failed)


def host_step(comp, do_step=None):
    """The C loop's ``host_step`` of an instance the loop cannot step itself (FMI 3.0,
    model exchange, signals other than Real): a cffi callback into the instance's own
    ``do_step`` (the same calls as the local backend, so the same values); a failure is kept
    on the instance (``native_fault``) and returned as a status (2 terminated, 3 error)."""
    from cosim._native import ffi

    n_in, n_out = comp.n_in, comp.n_out
    step_fn = do_step or comp.do_step

    def step(handle, t, h, inputs, outputs):
        try:
            out = step_fn(t, h, ffi.unpack(inputs, n_in) if n_in else [])
        except FmuTerminated as exc:
            comp.native_fault = exc
            if exc.outputs is not None and n_out:
                outputs[0:n_out] = exc.outputs
            return 2
        except BaseException as exc:  # noqa: BLE001 - nothing may cross the C frames
            comp.native_fault = exc
            return 3
        if n_out:
            outputs[0:n_out] = out
        return 0

    return ffi.callback("int(void *, double, double, const double *, double *)", step)


def c_loop(units: list[tuple], prev: list[float], time_grid=(0.0, 0, 0.0), steps=None):
    """The C loop's ``cosim_loop`` over ``units`` — (bound instance, the columns of its
    inputs as ``input_columns`` gives them, its first output column[, its inputs' linear
    transformations as ``Wiring.transforms`` gives them]), in stepping order — with ``prev``
    as the outputs at the first t_k, ``time_grid`` = (start time, steps, stop time) as
    ``SteppedBackend.time_grid``; and the C arrays it points into (keep them alive as long
    as the loop). ``steps``: unit position -> a ``do_step(t, h, inputs)`` the loop calls back
    instead of stepping that unit itself."""
    from cosim._native import ffi

    steps = steps or {}
    ncol = len(prev)
    cunits = ffi.new("cosim_loop_unit[]", max(1, len(units)))
    keep: list = [cunits]
    for n, (u, (comp, src, out_col, *rest)) in enumerate(zip(cunits, units, strict=False)):
        lin = rest[0] if rest else []
        if any(t is not None for t in lin):
            pairs = [x for t in lin for x in (t if t is not None else (1.0, 0.0))]
            u.in_lin = keep_lin = ffi.new("double[]", pairs)
            keep.append(keep_lin)
        else:
            u.in_lin = ffi.NULL
        arrays = (
            ffi.new("unsigned int[]", comp.in_refs or [0]),
            ffi.new("unsigned int[]", comp.out_refs or [0]),
            ffi.new("size_t[]", src or [0]),
            ffi.new("double[]", max(1, len(src))),
        )
        keep += arrays
        if comp.native() and n not in steps:
            c, set_real, do_step, get_real = comp.c_functions()
            u.component = ffi.cast("void *", c)
            u.set_real = ffi.cast("cosim_fmi2_set_real", set_real)
            u.do_step = ffi.cast("cosim_fmi2_do_step", do_step)
            u.get_real = ffi.cast("cosim_fmi2_get_real", get_real)
            u.host_step = ffi.NULL
        else:
            u.host_step = step = host_step(comp, steps.get(n))
            keep.append(step)
        u.n_in, u.n_out = comp.n_in, comp.n_out
        u.in_vr, u.out_vr, u.in_src, u.in_buf = arrays
        u.out_col = out_col
    loop = ffi.new("cosim_loop *")
    cprev = ffi.new("double[]", max(1, ncol))
    cprev[0:ncol] = prev
    loop.n_units, loop.units, loop.n_cols, loop.prev = len(units), cunits, ncol, cprev
    loop.t0, loop.n_total, loop.t_stop = time_grid
    loop.current = -1
    return loop, [*keep, cprev]
