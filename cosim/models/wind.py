"""Wind at a multirotor: a constant mean wind with a direction, the 1-cos discrete gust and
Dryden turbulence (MIL-F-8785C / MIL-HDBK-1797, low altitude). A thin binding of the C model
``fmus/wind/wind.c``, where the spectra, the scale lengths and intensities, the exact
discretisation of the shaping filters and the sources of every number live.

``Wind(**parameters)``; ``step(dt)`` samples the wind at the end of the step; ``outputs()``
the wind velocity (world, z up, m/s: ``wind_x``, ``wind_y``, ``wind_z``, the multirotor body's
inputs of the same names) and its parts (``gust``, ``turb_u``, ``turb_v``, ``turb_w``).
"""

from __future__ import annotations

from cosim import _native as N
from cosim._native import ffi, lib

_ROWS = N.table(lib.wind_variables)
#: parameter -> default (the C variable table's start values; ``turbulence`` by name)
PARAMETERS: dict[str, float | int | str] = {
    r["name"]: (r["text"].split("|")[r["start"]] if r["type"] == "Choice" else r["start"])
    for r in _ROWS
    if r["causality"] == "parameter"
}
#: the turbulence levels (the C enum's order)
LEVELS: tuple[str, ...] = tuple(next(r for r in _ROWS if r["name"] == "turbulence")["text"]
                                .split("|"))  # fmt: skip
#: the parameters a host may change while running (FMI: tunable)
TUNABLE: tuple[str, ...] = tuple(r["name"] for r in _ROWS if r["variability"] == "tunable")
OUTPUTS: tuple[str, ...] = tuple(r["name"] for r in _ROWS if r["causality"] == "output")


def dryden_parameters(level: str, altitude: float) -> dict[str, float]:
    """``sigma_u, sigma_v, sigma_w`` [m/s] and ``L_u, L_v, L_w`` [m] of a turbulence level
    (:data:`LEVELS`) at ``altitude`` [m] (MIL-F-8785C low altitude, 0..304.8 m)."""
    if level not in LEVELS:
        raise ValueError(f"turbulence must be one of {', '.join(LEVELS)}, got {level!r}")
    out = ffi.new("double[6]")
    if lib.wind_dryden_parameters(LEVELS.index(level), N.real("altitude", altitude), out):
        raise ValueError(f"altitude must be in [0.0, 304.8] m, got {altitude!r}")
    names = ("sigma_u", "sigma_v", "sigma_w", "L_u", "L_v", "L_w")
    return dict(zip(names, ffi.unpack(out, 6), strict=True))


def dryden_psd(axis: str, sigma: float, scale: float, speed: float, omega: float) -> float:
    """The one-sided Dryden spectrum [m²/s² per rad/s] of ``axis`` (``u``, ``v`` or ``w``) at
    the angular frequency ``omega`` [rad/s]; its integral over ``0 <= omega < inf`` is
    ``sigma²``."""
    if axis not in ("u", "v", "w"):
        raise ValueError(f"axis must be one of u, v, w, got {axis!r}")
    return lib.wind_dryden_psd("uvw".index(axis), sigma, scale, speed, omega)


def gust(amplitude: float, start: float, length: float, t: float) -> float:
    """The 1-cos gust's speed [m/s] at ``t`` [s]: ``A/2 (1 - cos(2π (t - t0)/T))`` inside
    ``[t0, t0 + T]``, else 0."""
    return lib.wind_gust(amplitude, start, length, t)


class Wind:
    """``Wind(**parameters)`` (:data:`PARAMETERS`); ``step(dt)``; ``outputs()``;
    ``set(**tunable)`` changes :data:`TUNABLE` parameters between steps."""

    def __init__(self, start_time: float = 0.0, **parameters) -> None:
        unknown = sorted(set(parameters) - set(PARAMETERS))
        if unknown:
            raise ValueError(f"unknown wind parameter(s) {', '.join(unknown)}; accepted: "
                             f"{', '.join(PARAMETERS)}")  # fmt: skip
        p = ffi.new("wind_params *")
        lib.wind_params_default(p)
        for name, value in parameters.items():
            if name == "turbulence":
                if value not in LEVELS:
                    raise ValueError(f"turbulence must be one of {', '.join(LEVELS)}, "
                                     f"got {value!r}")  # fmt: skip
                value = LEVELS.index(value)
            elif name == "seed":
                value = N.integer(name, value, "an integer >= 0")
            else:
                value = N.real(name, value)
            setattr(p, name, value)
        self._m = ffi.new("wind_model *")
        N.fail_if(lib.wind_init(self._m, p, N.real("start_time", start_time)), self._m)

    def set(self, **tunable) -> None:
        """Change tunable parameters (mean wind, gust); checked at the next step."""
        for name, value in tunable.items():
            if name not in TUNABLE:
                raise ValueError(f"{name!r} is not a tunable wind parameter "
                                 f"(tunable: {', '.join(TUNABLE)})")  # fmt: skip
            setattr(self._m.p, name, N.real(name, value))

    def step(self, dt: float) -> None:
        if lib.wind_step(self._m, N.real("dt", dt)):
            raise ValueError(N.message(self._m))

    @property
    def time(self) -> float:
        return self._m.time

    def outputs(self) -> dict[str, float]:
        y = self._m.y
        return {name: getattr(y, name) for name in OUTPUTS}

    def dryden(self) -> dict[str, float]:
        """The intensities [m/s], scale lengths [m] and sweep speed ``V`` [m/s] in use."""
        m = self._m
        return {"sigma_u": m.sigma[0], "sigma_v": m.sigma[1], "sigma_w": m.sigma[2],
                "L_u": m.scale[0], "L_v": m.scale[1], "L_w": m.scale[2], "V": m.speed}  # fmt: skip
