"""SI unit strings of FMU variables and their FMI 2.0 ``<UnitDefinitions>`` entries.

Unit strings follow the FMI/Modelica convention: factors joined by ``.``, an optional single
``/``, an integer exponent glued to a symbol (``kg.m2``, ``N.m.s2/rad2``, ``m/s3``); ``1`` is
dimensionless. :func:`base_exponents` turns a string into the exponents of the SI base units
(kg, m, s, A, K, mol, cd, rad) that FMI's ``<BaseUnit>`` element carries, so tools can check
the dimensions of every connection.

Two extensions: ``rtHz`` (√Hz, for noise densities: ``m/s2.rtHz`` is m/s²/√Hz), whose
half-integer power of the second leaves such a unit without a ``<BaseUnit>`` (FMI's base-unit
exponents are integers); and the
non-SI units of PX4's sensor messages, ``G`` (gauss, 1e-4 T), ``hPa`` and ``degC`` (factor and
offset in ``<BaseUnit>``).
"""

from __future__ import annotations

import math
import re
from xml.etree.ElementTree import Element, SubElement

#: the base units of FMI 2.0 ``<BaseUnit>``, in schema order
BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")

#: symbol -> exponents of the base units
_SYMBOLS: dict[str, dict[str, float]] = {
    "deg": {"rad": 1},
    "kg": {"kg": 1},
    "m": {"m": 1},
    "s": {"s": 1},
    "A": {"A": 1},
    "K": {"K": 1},
    "mol": {"mol": 1},
    "cd": {"cd": 1},
    "rad": {"rad": 1},
    "Hz": {"s": -1},
    "rtHz": {"s": -0.5},
    "N": {"kg": 1, "m": 1, "s": -2},
    "J": {"kg": 1, "m": 2, "s": -2},
    "W": {"kg": 1, "m": 2, "s": -3},
    "C": {"A": 1, "s": 1},
    "V": {"kg": 1, "m": 2, "s": -3, "A": -1},
    "Ohm": {"kg": 1, "m": 2, "s": -3, "A": -2},
    "H": {"kg": 1, "m": 2, "s": -2, "A": -2},
    "Pa": {"kg": 1, "m": -1, "s": -2},
    "hPa": {"kg": 1, "m": -1, "s": -2},
    "G": {"kg": 1, "s": -2, "A": -1},
    "degC": {"K": 1},
}

#: symbols that are a multiple of their base units: symbol -> factor (value in base units)
_FACTORS = {"deg": math.pi / 180.0, "hPa": 100.0, "G": 1e-4}
#: symbols with an offset to their base unit (value in base units = factor * value + offset)
_OFFSETS = {"degC": 273.15}

#: display units offered next to a unit: unit -> ((display unit, factor), ...)
DISPLAY_UNITS: dict[str, tuple[tuple[str, float], ...]] = {
    "rad": (("deg", 180.0 / math.pi),),
    "rad/s": (("deg/s", 180.0 / math.pi), ("rpm", 30.0 / math.pi)),
}

_FACTOR = re.compile(r"^([A-Za-z]+)(-?\d+)?$")


def base_exponents(unit: str) -> dict[str, float]:
    """Exponents of the SI base units in ``unit`` (zeros omitted; half-integers possible);
    ValueError if malformed."""
    if unit == "1":
        return {}
    parts = unit.split("/")
    if len(parts) > 2 or not all(parts):
        raise ValueError(f"unit must be 'a.b/c.d' with at most one '/', got {unit!r}")
    total: dict[str, int] = {}
    for sign, side in zip((1, -1), parts, strict=False):
        for factor in side.split("."):
            if factor == "1" and sign == 1:
                continue
            match = _FACTOR.match(factor)
            if match is None or match.group(1) not in _SYMBOLS:
                known = ", ".join(sorted(_SYMBOLS))
                raise ValueError(f"unknown unit factor {factor!r} in {unit!r} (known: {known})")
            power = int(match.group(2) or 1) * sign
            for base, exp in _SYMBOLS[match.group(1)].items():
                total[base] = total.get(base, 0) + exp * power
    return {b: int(v) if float(v).is_integer() else v for b in BASE_UNITS
            if (v := total.get(b))}  # fmt: skip


def base_factor(unit: str) -> float:
    """The factor of ``unit`` in its base units (1 except for e.g. ``deg`` = π/180 rad)."""
    if unit == "1":
        return 1.0
    factor = 1.0
    for sign, side in zip((1, -1), unit.split("/"), strict=False):
        for part in side.split("."):
            match = _FACTOR.match(part)
            if match and match.group(1) in _FACTORS:
                factor *= _FACTORS[match.group(1)] ** (int(match.group(2) or 1) * sign)
    return factor


def base_offset(unit: str) -> float:
    """The offset of ``unit`` to its base unit (``degC``: 273.15 K), 0 for most units."""
    return _OFFSETS.get(unit, 0.0)


def unit_definitions(units) -> Element:
    """The ``<UnitDefinitions>`` element declaring every unit in ``units`` (sorted)."""
    root = Element("UnitDefinitions")
    for unit in sorted(set(units)):
        node = SubElement(root, "Unit", {"name": unit})
        exponents = base_exponents(unit)
        if all(isinstance(v, int) for v in exponents.values()):  # else: no SI base unit
            attrs = {k: str(v) for k, v in exponents.items()}
            factor = base_factor(unit)
            if factor != 1.0:
                attrs["factor"] = repr(factor)
            if base_offset(unit):
                attrs["offset"] = repr(base_offset(unit))
            SubElement(node, "BaseUnit", attrs)
        for name, factor in DISPLAY_UNITS.get(unit, ()):
            SubElement(node, "DisplayUnit", {"name": name, "factor": repr(factor)})
    return root
