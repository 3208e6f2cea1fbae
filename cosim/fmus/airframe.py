"""FMU parameters of a multirotor :class:`~cosim.models.multirotor.Airframe` for the pythonfmu
``jsbsim_body`` FMU: the same names as the native ``multirotor_body`` and ``controller`` FMUs
(whose C tables declare them, ``fmus/multirotor_body/airframe.h``).

An FMU's variables are fixed when it is built, while the number of rotors follows ``layout``:
both FMUs therefore carry :data:`MAX_ROTORS` rotor channels; a quad uses channels 1-4. The
per-rotor ``spin[i]`` and ``rotor_angles_deg[i]`` are the layout's defaults when all of them
are 0 (the default); otherwise their first n entries (n = rotors of the layout) are used.
"""

from __future__ import annotations

import dataclasses

from cosim._native import lib
from cosim.fmus.adapter import ModelFmu, VariableDoc, c_variable_docs
from cosim.models.multirotor import LAYOUTS, Airframe, x500

#: rotor channels of the FMUs (hexa-X)
MAX_ROTORS = max(len(angles) for angles, _ in LAYOUTS.values())

#: units and descriptions by FMU name ("inertia[2]", "layout", ...): the C airframe table
#: (fmus/multirotor_body/airframe.h); ``layout`` is a name here, an index in C
DOCS = c_variable_docs(lib.mr_airframe_variables)
DOCS["layout"] = VariableDoc("name", "rotor layout: " + " | ".join(LAYOUTS))  # a String here
#: per-rotor fields, given MAX_ROTORS slots
PER_ROTOR = ("spin", "rotor_angles_deg")
#: provenance text, not a parameter
SKIPPED = ("source",)


def declare(fmu: ModelFmu, default: Airframe | None = None) -> Airframe:
    """Declare the airframe parameters on ``fmu``; return the default airframe."""
    default = default or x500()
    for f in dataclasses.fields(default):
        if f.name in SKIPPED:
            continue
        value = getattr(default, f.name)
        if f.name in PER_ROTOR:
            zero = 0 if f.name == "spin" else 0.0
            for i in range(1, MAX_ROTORS + 1):
                fmu.parameter(f"{f.name}[{i}]", zero, DOCS[f"{f.name}[{i}]"])
        elif isinstance(value, tuple):
            for i, v in enumerate(value, start=1):
                fmu.parameter(f"{f.name}[{i}]", v, DOCS[f"{f.name}[{i}]"])
        else:
            fmu.parameter(f.name, value, DOCS[f.name])
    return default


def from_values(values: dict, default: Airframe | None = None) -> Airframe:
    """The airframe of the FMU parameter values (validated by :class:`Airframe`)."""
    default = default or x500()
    changes = {}
    for f in dataclasses.fields(default):
        if f.name in SKIPPED:
            continue
        value = getattr(default, f.name)
        if f.name in PER_ROTOR:
            slots = [values[f"{f.name}[{i}]"] for i in range(1, MAX_ROTORS + 1)]
            if any(slots):
                layout = values["layout"]
                if layout not in LAYOUTS:
                    raise ValueError(f"layout must be one of {sorted(LAYOUTS)}, got {layout!r}")
                changes[f.name] = tuple(slots[: len(LAYOUTS[layout][0])])
            else:
                changes[f.name] = ()  # the layout's default
        elif isinstance(value, tuple):
            changes[f.name] = tuple(values[f"{f.name}[{i}]"] for i in range(1, len(value) + 1))
        else:
            changes[f.name] = values[f.name]
    return dataclasses.replace(default, **changes)
