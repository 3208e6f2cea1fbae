"""A raw ctypes host for one FMU binary: every fmi2 call returns its status (no exceptions),
every log message is kept, and the memory callbacks count what the FMU allocates.

Used by the misuse and conformance tests, which must see the status codes and call the FMU in
ways a normal host never would (double free, calls out of order, NULL pointers, running out of
memory). The allocator counts every call; ``fail_at = k`` makes the k-th allocation from then on
return NULL (once); a free of a pointer the callbacks did not hand out (or handed out and got
back already) is recorded in ``bad_frees`` and not passed on.
"""

from __future__ import annotations

import ctypes
from ctypes import (
    CFUNCTYPE,
    POINTER,
    Structure,
    c_char_p,
    c_double,
    c_int,
    c_size_t,
    c_uint,
    c_void_p,
)

from fmpy import read_model_description

from cosim.fmi.cache import extracted

OK, WARNING, DISCARD, ERROR, FATAL = range(5)
CO_SIMULATION, MODEL_EXCHANGE = 1, 0

LOGGER = CFUNCTYPE(None, c_void_p, c_char_p, c_int, c_char_p, c_char_p)
ALLOCATE = CFUNCTYPE(c_void_p, c_size_t, c_size_t)
FREE = CFUNCTYPE(None, c_void_p)
STEP_FINISHED = CFUNCTYPE(None, c_void_p, c_int)


class Callbacks(Structure):
    _fields_ = [
        ("logger", LOGGER),
        ("allocateMemory", ALLOCATE),
        ("freeMemory", FREE),
        ("stepFinished", STEP_FINISHED),
        ("componentEnvironment", c_void_p),
    ]


_libc = ctypes.CDLL(None)
_libc.calloc.restype = c_void_p
_libc.calloc.argtypes = [c_size_t, c_size_t]
_libc.free.argtypes = [c_void_p]

_SIGNATURES = {
    "fmi2Instantiate": (
        c_void_p,
        [c_char_p, c_int, c_char_p, c_char_p, POINTER(Callbacks), c_int, c_int],
    ),  # fmt: skip
    "fmi2FreeInstance": (None, [c_void_p]),
    "fmi2SetupExperiment": (c_int, [c_void_p, c_int, c_double, c_double, c_int, c_double]),
    "fmi2EnterInitializationMode": (c_int, [c_void_p]),
    "fmi2ExitInitializationMode": (c_int, [c_void_p]),
    "fmi2Terminate": (c_int, [c_void_p]),
    "fmi2Reset": (c_int, [c_void_p]),
    "fmi2DoStep": (c_int, [c_void_p, c_double, c_double, c_int]),
    "fmi2CancelStep": (c_int, [c_void_p]),
    "fmi2SetDebugLogging": (c_int, [c_void_p, c_int, c_size_t, POINTER(c_char_p)]),
    "fmi2GetReal": (c_int, [c_void_p, POINTER(c_uint), c_size_t, POINTER(c_double)]),
    "fmi2SetReal": (c_int, [c_void_p, POINTER(c_uint), c_size_t, POINTER(c_double)]),
    "fmi2GetInteger": (c_int, [c_void_p, POINTER(c_uint), c_size_t, POINTER(c_int)]),
    "fmi2SetInteger": (c_int, [c_void_p, POINTER(c_uint), c_size_t, POINTER(c_int)]),
    "fmi2GetBoolean": (c_int, [c_void_p, POINTER(c_uint), c_size_t, POINTER(c_int)]),
    "fmi2SetBoolean": (c_int, [c_void_p, POINTER(c_uint), c_size_t, POINTER(c_int)]),
    "fmi2GetString": (c_int, [c_void_p, POINTER(c_uint), c_size_t, POINTER(c_char_p)]),
    "fmi2SetString": (c_int, [c_void_p, POINTER(c_uint), c_size_t, POINTER(c_char_p)]),
    "fmi2GetFMUstate": (c_int, [c_void_p, POINTER(c_void_p)]),
    "fmi2SetFMUstate": (c_int, [c_void_p, c_void_p]),
    "fmi2FreeFMUstate": (c_int, [c_void_p, POINTER(c_void_p)]),
    "fmi2SerializedFMUstateSize": (c_int, [c_void_p, c_void_p, POINTER(c_size_t)]),
    "fmi2GetRealOutputDerivatives": (
        c_int,
        [c_void_p, POINTER(c_uint), c_size_t, POINTER(c_int), POINTER(c_double)],
    ),  # fmt: skip
    "fmi2GetStatus": (c_int, [c_void_p, c_int, POINTER(c_int)]),
    "fmi2GetBooleanStatus": (c_int, [c_void_p, c_int, POINTER(c_int)]),
    "fmi2GetRealStatus": (c_int, [c_void_p, c_int, POINTER(c_double)]),
    "fmi2GetIntegerStatus": (c_int, [c_void_p, c_int, POINTER(c_int)]),
    "fmi2GetStringStatus": (c_int, [c_void_p, c_int, POINTER(c_char_p)]),
    "fmi2SetRealInputDerivatives": (
        c_int,
        [c_void_p, POINTER(c_uint), c_size_t, POINTER(c_int), POINTER(c_double)],
    ),  # fmt: skip
    "fmi2GetDirectionalDerivative": (
        c_int,
        [c_void_p, POINTER(c_uint), c_size_t, POINTER(c_uint), c_size_t, POINTER(c_double),
         POINTER(c_double)],
    ),  # fmt: skip
    "fmi2SerializeFMUstate": (c_int, [c_void_p, c_void_p, c_char_p, c_size_t]),
    "fmi2DeSerializeFMUstate": (c_int, [c_void_p, c_char_p, c_size_t, POINTER(c_void_p)]),
}


class RawFmu:
    """One FMU binary loaded with ctypes (see the module docstring)."""

    def __init__(self, fmu_path):
        self.md = read_model_description(str(fmu_path))
        self.dir = extracted(fmu_path)  # the extraction cache: nothing in the temporary folder
        ident = self.md.coSimulation.modelIdentifier
        self.lib = ctypes.CDLL(str(self.dir / "binaries" / "linux64" / f"{ident}.so"))
        for name, (restype, argtypes) in _SIGNATURES.items():
            fn = getattr(self.lib, name)
            fn.restype, fn.argtypes = restype, argtypes
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.log: list[tuple[int, str, str]] = []
        self.live: dict[int, int] = {}  # pointer -> bytes, allocated through the callbacks
        self.allocations = 0  # successful allocations
        self.attempts = 0  # allocation calls since the last arm()
        self.fail_at: int | None = None  # this attempt (1-based) returns NULL
        self.bad_frees: list[int] = []

        def logger(env, name, status, category, message):
            self.log.append((status, (category or b"").decode(), (message or b"").decode()))

        def allocate(n, size):
            self.attempts += 1
            if self.attempts == self.fail_at:
                return None
            p = _libc.calloc(n, size)
            if p:
                self.live[p] = n * size
                self.allocations += 1
            return p

        def free(p):
            if p:
                if p not in self.live:  # an invalid or double free: recorded, not passed on
                    self.bad_frees.append(p)
                    return
                del self.live[p]
                _libc.free(p)

        self._keep = (LOGGER(logger), ALLOCATE(allocate), FREE(free), STEP_FINISHED(0))
        self.callbacks = Callbacks(*self._keep, None)

    def arm(self, fail_at: int | None) -> None:
        """Count allocations from 0 again; the ``fail_at``-th (1-based) returns NULL (None: none
        fails)."""
        self.attempts, self.fail_at = 0, fail_at

    def __getattr__(self, name):
        return getattr(self.lib, name)

    # ------------------------------------------------------------ helpers
    def instantiate(self, name: str = "raw", guid: str | None = None, kind=CO_SIMULATION):
        return self.lib.fmi2Instantiate(
            name.encode() if name is not None else None,
            kind,
            (guid if guid is not None else self.md.guid).encode(),
            b"",
            ctypes.byref(self.callbacks),
            0,
            1,
        )

    def initialized(self, name: str = "raw", params: dict | None = None):
        """An instance in stepComplete at t = 0, with Real parameters set."""
        c = self.instantiate(name)
        assert c, self.log
        assert self.lib.fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0) == OK
        assert self.lib.fmi2EnterInitializationMode(c) == OK
        for k, v in (params or {}).items():
            assert self.set_real(c, [k], [v]) == OK, self.log
        assert self.lib.fmi2ExitInitializationMode(c) == OK, self.log
        return c

    def refs(self, names):
        vrs = [self.vr[n] if isinstance(n, str) else n for n in names]
        return (c_uint * max(1, len(vrs)))(*vrs), len(vrs)

    def set_real(self, c, names, values):
        vr, n = self.refs(names)
        return self.lib.fmi2SetReal(c, vr, n, (c_double * max(1, n))(*values))

    def get_real(self, c, names):
        vr, n = self.refs(names)
        out = (c_double * max(1, n))()
        status = self.lib.fmi2GetReal(c, vr, n, out)
        return status, list(out[:n])

    def last(self) -> str:
        return self.log[-1][2] if self.log else ""
