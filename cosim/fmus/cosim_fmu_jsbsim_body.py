"""FMU ``jsbsim_body``: :class:`cosim.models.jsbsim_body.JsbsimBody` (the multirotor rigid body
integrated by JSBSim; same variables as the native ``multirotor_body`` FMU).

The one pythonfmu FMU of the project: it wraps JSBSim's Python module, so it runs in the Python
that loads it, which needs this project and jsbsim installed.

Parameters: the airframe (:mod:`cosim.fmus.airframe`; default PX4's x500). Inputs ``omega_1`` ..
``omega_6`` (rotor speeds; a quad uses 1-4, the rest are ignored). Outputs position,
velocity, attitude quaternion (qw, qx, qy, qz, body to world) and Euler angles (ZYX), and
body rates p, q, r. World frame z up. JSBSim frames: integer divisions of the
communication step, at most ``max_substep`` long (docs/jsbsim.md).
"""

from __future__ import annotations

import sys

try:  # the FMU runs in the Python that loads it: that Python needs this project installed
    import cosim  # noqa: F401
    import cosim.fmus.adapter  # noqa: F401
except ModuleNotFoundError as exc:
    raise ModuleNotFoundError(
        f"jsbsim_body FMU: the Python that loads it ({sys.executable}) needs the cosim-smooth "
        f"project installed (pip install -e <project>): {exc}"
    ) from exc

from cosim._native import lib
from cosim.fmus import airframe
from cosim.fmus.adapter import ModelFmu, c_variable_docs
from cosim.models.jsbsim_body import JsbsimBody

#: units and descriptions: the C rigid-body model's variable table (the same variables as the
#: native multirotor_body FMU)
DOCS = c_variable_docs(lib.mr_body_variables)


class CosimJsbsimBody(ModelFmu):
    """6-DOF multirotor rigid body integrated by JSBSim, quad-X or hexa-X."""

    summary = "6-DOF multirotor rigid body integrated by JSBSim (cosim.models.jsbsim_body)"
    experiment = (0.0, 1.0, 1e-3)

    def define(self) -> None:
        declare_body(self, JsbsimBody)

    def build_model(self) -> JsbsimBody:
        return build_body(self, JsbsimBody)


def declare_body(fmu: ModelFmu, body_class) -> None:
    """The variables of a rigid-body FMU: the airframe, six rotor speeds, the body state."""
    fmu.default_airframe = airframe.declare(fmu)
    model = body_class(fmu.default_airframe)
    for i in range(1, airframe.MAX_ROTORS + 1):
        fmu.input(f"omega_{i}", 0.0, DOCS[f"omega_{i}"])
    start = model.outputs()
    for name in model.output_names:
        fmu.output(name, start[name], DOCS[name])


def build_body(fmu: ModelFmu, body_class):
    """The body model for the FMU's parameter values; records the inputs it reads."""
    model = body_class(airframe.from_values(fmu.values, fmu.default_airframe))
    #: the inputs this airframe reads (omega_1 .. omega_n)
    fmu.input_names = list(model.input_names)
    return model
