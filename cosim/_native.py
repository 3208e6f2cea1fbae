"""The Python side of the C99 core (``fmus/<model>/*.c``, compiled by cffi into
:mod:`cosim._core`): marshalling helpers shared by the model bindings.

Why cffi in API mode: the extension is compiled against the headers (no hand-written
signatures or struct layouts to keep in step), it builds inside ``pip install`` with only a C
compiler and the Python headers, and a call costs about 0.9 µs here against 1.7 µs through
ctypes (docs/physics.md).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterator, MutableMapping, Sequence

from cosim._core import ffi, lib

__all__ = ["ffi", "lib", "fail_if", "message", "real", "integer", "table", "InputView"]

_MSG = 256


def message(obj) -> str:
    """The one-line message a C call left in ``obj.error``."""
    return ffi.string(obj.error).decode()


def fail_if(status: int, obj) -> None:
    """Raise ``ValueError`` with the C message when ``status`` is non-zero."""
    if status:
        raise ValueError(message(obj))


def check(fn, *args) -> None:
    """Call a ``<m>_params_check``-style function ``fn(*args, msg, len)``; ValueError on
    failure with its message."""
    buf = ffi.new("char[]", _MSG)
    if fn(*args, buf, _MSG) < 0:
        raise ValueError(ffi.string(buf).decode())


def real(name: str, value) -> float:
    """``value`` as a float (NaN and infinities pass: the C checks name the accepted range)."""
    if isinstance(value, bool):
        return float(value)
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a finite number, got {value!r}") from None


def integer(name: str, value, accepted: str = "0 or 1") -> int:
    """``value`` as an int; floats only when they are integral."""
    if isinstance(value, float) and not (math.isfinite(value) and value.is_integer()):
        raise ValueError(f"{name} must be {accepted}, got {value!r}")
    try:
        return int(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be {accepted}, got {value!r}") from None


def vector(name: str, value, n: int) -> tuple[float, ...]:
    """A sequence of exactly ``n`` numbers, as floats (the C checks name the range)."""
    try:
        items = tuple(value)
    except TypeError:
        raise ValueError(f"{name} must be a sequence of {n} numbers, got {value!r}") from None
    if len(items) != n:
        raise ValueError(f"{name} must have {n} elements, got {len(items)}")
    return tuple(real(f"{name}[{i}]", x) for i, x in enumerate(items))


def params_struct(params, ctype: str, check_fn):
    """The C struct ``ctype`` of a params dataclass (fields of the same names), checked by the
    C function ``check_fn`` (ValueError with its message); kept on the dataclass as ``_cp``."""
    import dataclasses

    p = ffi.new(ctype)
    fill_struct(p, dataclasses.asdict(params))
    check(check_fn, p)
    object.__setattr__(params, "_cp", p)
    return p


def table(variables_fn) -> list[dict]:
    """A model's C variable table as dicts (name, unit, description, type, causality,
    variability, start, offset, text: a STRING's default or a CHOICE's '|'-separated names)."""
    n = ffi.new("size_t *")
    rows = variables_fn(n)
    kinds = {lib.COSIM_REAL: "Real", lib.COSIM_INTEGER: "Integer", lib.COSIM_BOOLEAN: "Boolean",
             lib.COSIM_STRING: "String", lib.COSIM_CHOICE: "Choice"}  # fmt: skip
    causality = {lib.COSIM_PARAMETER: "parameter", lib.COSIM_INPUT: "input",
                 lib.COSIM_OUTPUT: "output"}  # fmt: skip
    variability = {lib.COSIM_FIXED: "fixed", lib.COSIM_TUNABLE: "tunable",
                   lib.COSIM_DISCRETE: "discrete", lib.COSIM_CONTINUOUS: "continuous",
                   lib.COSIM_CONSTANT: "constant"}  # fmt: skip
    out = []
    for i in range(n[0]):
        r = rows[i]
        numeric = r.type in (lib.COSIM_REAL, lib.COSIM_INTEGER, lib.COSIM_BOOLEAN)
        text = ffi.string(r.text).decode() if r.text != ffi.NULL else None
        out.append(
            {
                "name": ffi.string(r.name).decode(),
                "unit": ffi.string(r.unit).decode(),
                "description": ffi.string(r.description).decode(),
                "type": kinds[r.type],
                "causality": causality[r.causality],
                "variability": variability[r.variability],
                "start": r.start
                if r.type == lib.COSIM_REAL
                else int(r.start)
                if numeric or r.type == lib.COSIM_CHOICE
                else text or "",
                "offset": r.offset,
                "text": text,
            }
        )
    return out


def struct_to_dict(cstruct, names: Sequence[str]) -> dict:
    """Fields of a C struct as Python values (arrays as tuples)."""
    out = {}
    for name in names:
        v = getattr(cstruct, name)
        out[name] = v if isinstance(v, int | float) else tuple(v)
    return out


def fill_struct(cstruct, values: dict) -> None:
    """Write Python values (numbers, tuples for arrays) into the C struct's fields."""
    for name, v in values.items():
        if isinstance(v, tuple):
            arr = getattr(cstruct, name)
            for i, x in enumerate(v):
                arr[i] = x
        else:
            setattr(cstruct, name, v)


class InputView(MutableMapping):
    """The held inputs of a C model as a mapping ``name -> float`` (writes go to C)."""

    def __init__(self, array, names: Sequence[str], check=None):
        self._array = array
        self._index = {name: i for i, name in enumerate(names)}
        self._check = check

    def __getitem__(self, key: str) -> float:
        return self._array[self._index[key]]

    def __setitem__(self, key: str, value) -> None:
        i = self._index.get(key)
        if i is None:
            raise KeyError(key)
        self._array[i] = float(value)

    def __delitem__(self, key: str) -> None:
        raise TypeError("inputs of a model cannot be deleted")

    def __iter__(self) -> Iterator[str]:
        return iter(self._index)

    def __len__(self) -> int:
        return len(self._index)

    def __repr__(self) -> str:
        return repr(dict(self))


def _check_build() -> None:
    """Warn when the C sources changed after the extension was built (editable installs)."""
    from cosim import _csources

    if not (_csources.FMUS / "common" / "cosim_model.h").is_file():
        return
    if _csources.digest() != ffi.string(lib.cosim_core_digest()).decode():
        warnings.warn(
            "the C core (fmus/*/*.c) changed since cosim._core was built: run "
            "`pip install -e .` again (or `python cosim/_core_build.py`)",
            RuntimeWarning,
            stacklevel=3,
        )


_check_build()
