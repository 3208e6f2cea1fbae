"""FMU parameters of a multirotor :class:`~cosim.models.multirotor.Airframe` (shared by the
``multirotor_body`` and ``controller`` FMUs, so both take the same parameter names).

An FMU's variables are fixed when it is built, while the number of rotors follows ``layout``:
both FMUs therefore carry :data:`MAX_ROTORS` rotor channels; a quad uses channels 1-4. The
per-rotor ``spin[i]`` and ``rotor_angles_deg[i]`` are the layout's defaults when all of them
are 0 (the default); otherwise their first n entries (n = rotors of the layout) are used.
"""

from __future__ import annotations

import dataclasses

from cosim.models.multirotor import LAYOUTS, Airframe, x500
from fmus.adapter import ModelFmu, VariableDoc

#: rotor channels of the FMUs (hexa-X)
MAX_ROTORS = max(len(angles) for angles, _ in LAYOUTS.values())

DOCS = {
    "mass": VariableDoc("kg", "total mass"),
    "inertia": VariableDoc("kg.m2", "principal moment of inertia about body axis {i} (x, y, z)"),
    "arm_length": VariableDoc("m", "distance from the centre to each rotor"),
    "k_T": VariableDoc("N.s2/rad2", "rotor thrust coefficient (thrust k_T w^2)"),
    "k_Q": VariableDoc("N.m.s2/rad2", "rotor reaction-torque coefficient (torque k_Q w^2)"),
    "layout": VariableDoc("name", "rotor layout: " + " | ".join(LAYOUTS)),
    "spin": VariableDoc("1", "spin of rotor {i}: +1 CCW seen from above, -1 CW; all 0 = layout"),
    "rotor_angles_deg": VariableDoc("deg", "azimuth of rotor {i} from body x; all 0 = layout"),
    "drag": VariableDoc("N.s/m", "linear drag coefficient along body axis {i} (x, y, z)"),
    "omega_min": VariableDoc("rad/s", "lowest rotor speed (idle)"),
    "omega_max": VariableDoc("rad/s", "highest rotor speed"),
    "gravity": VariableDoc("m/s2", "gravitational acceleration"),
    "x0": VariableDoc("m", "initial position x"),
    "y0": VariableDoc("m", "initial position y"),
    "z0": VariableDoc("m", "initial position z (up)"),
    "yaw0": VariableDoc("rad", "initial yaw"),
    "max_substep": VariableDoc("s", "longest internal integration sub-step"),
}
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
        doc = DOCS[f.name]
        value = getattr(default, f.name)
        if f.name in PER_ROTOR:
            zero = 0 if f.name == "spin" else 0.0
            for i in range(1, MAX_ROTORS + 1):
                fmu.parameter(f"{f.name}[{i}]", zero, _numbered(doc, i))
        elif isinstance(value, tuple):
            for i, v in enumerate(value, start=1):
                fmu.parameter(f"{f.name}[{i}]", v, _numbered(doc, i))
        else:
            fmu.parameter(f.name, value, doc)
    return default


def _numbered(doc: VariableDoc, i: int) -> VariableDoc:
    return VariableDoc(doc.unit, doc.description.format(i=i))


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
