"""The sensors of a multirotor (IMU, magnetometer, barometer, GPS) and the world they measure,
in PX4's frames and units: a thin binding of the C model ``fmus/sensors/sensors.c``, where the
frames, the error models, the sample timing and the sources of every default live.

Inputs are the rigid body's state and accelerations (``MultirotorBody`` outputs of the same
names, world ENU, body FLU); outputs the samples (body FRD, NED, gauss, hPa, °C, degrees) with
their counts, and the true state in PX4's frames. Parameters are the C table's (``PARAMETERS``:
name -> default); ``Sensors(perfect=True)`` gives noise-free sensors with the dither PX4 needs.
"""

from __future__ import annotations

from cosim import _native as N
from cosim._native import ffi, lib


def _rows(causality: str) -> list[dict]:
    return [r for r in N.table(lib.sensors_variables) if r["causality"] == causality]


#: parameter -> default (the C variable table's start values)
PARAMETERS: dict[str, float | int | bool] = {r["name"]: r["start"] for r in _rows("parameter")}
INPUTS: tuple[str, ...] = tuple(r["name"] for r in _rows("input"))
OUTPUTS: tuple[str, ...] = tuple(r["name"] for r in _rows("output"))


def _field(name: str) -> tuple[str, int | None]:
    """``gps_velocity_noise[2]`` -> (``gps_velocity_noise``, 1); ``seed`` -> (``seed``, None)."""
    base, _, index = name.partition("[")
    return (base, int(index[:-1]) - 1) if index else (base, None)


class Sensors:
    """``Sensors(**parameters)``; ``step(dt, **inputs)`` takes the samples due at the end of
    the step; ``outputs()`` the held samples, counts and truth."""

    def __init__(self, **parameters) -> None:
        unknown = sorted(set(parameters) - set(PARAMETERS))
        if unknown:
            raise ValueError(f"unknown sensors parameter(s) {', '.join(unknown)}; accepted: "
                             f"{', '.join(PARAMETERS)}")  # fmt: skip
        self.parameters = {**PARAMETERS, **parameters}
        p = ffi.new("sensors_params *")
        lib.sensors_params_default(p)
        for name, value in parameters.items():
            base, i = _field(name)
            current = getattr(p, base)
            if i is not None:
                current[i] = N.real(name, value)
            elif isinstance(current, int):
                setattr(p, base, N.integer(name, value, "an integer"))
            else:
                setattr(p, base, N.real(name, value))
        self._m = ffi.new("sensors_model *")
        N.fail_if(lib.sensors_init(self._m, p), self._m)
        self._inputs = self._m.u

    def set_inputs(self, **inputs: float) -> None:
        for k, v in inputs.items():
            if k not in INPUTS:
                raise ValueError(f"unknown input {k!r}; accepted: {', '.join(INPUTS)}")
            setattr(self._inputs, k, N.real(k, v))

    def step(self, dt: float, **inputs: float) -> None:
        """Advance by ``dt`` with ``inputs`` (omitted ones keep their value) held."""
        self.set_inputs(**inputs)
        if lib.sensors_step(self._m, float(dt)):
            raise ValueError(N.message(self._m))

    def outputs(self) -> dict[str, float]:
        y = self._m.y
        return {name: getattr(y, name) for name in OUTPUTS}

    @property
    def time(self) -> float:
        return self._m.time


def isa_pressure(h: float) -> float:
    """ISA pressure [Pa] at ``h`` m above mean sea level (``sensors.c``)."""
    return lib.sensors_isa_pressure(float(h))


def isa_temperature(h: float) -> float:
    """ISA temperature [K] at ``h`` m above mean sea level."""
    return lib.sensors_isa_temperature(float(h))


def isa_altitude(pressure: float) -> float:
    """The ISA altitude [m] of a pressure [Pa]."""
    return lib.sensors_isa_altitude(float(pressure))
