"""FMU ``jsbsim_body``: :class:`cosim.models.jsbsim_body.JsbsimBody` (the multirotor rigid body
integrated by JSBSim; same variables as the ``multirotor_body`` FMU).

Parameters: the airframe (:mod:`fmus.airframe`; default PX4's x500). Inputs ``omega_1`` ..
``omega_6`` (rotor speeds; a quad uses 1-4, the rest are ignored). Outputs position,
velocity, attitude quaternion (qw, qx, qy, qz, body to world) and Euler angles (ZYX), and
body rates p, q, r. World frame z up. JSBSim frames: integer divisions of the
communication step, at most ``max_substep`` long (docs/jsbsim.md).
"""

from __future__ import annotations

import sys

try:  # the FMU runs in the Python that loads it: that Python needs this project installed
    import cosim  # noqa: F401
    import fmus.adapter  # noqa: F401
except ModuleNotFoundError as exc:
    raise ModuleNotFoundError(
        f"jsbsim_body FMU: the Python that loads it ({sys.executable}) needs the cosim-smooth "
        f"project installed (pip install -e <project>): {exc}"
    ) from exc

from cosim.models.jsbsim_body import JsbsimBody
from fmus.adapter import ModelFmu
from fmus.cosim_fmu_multirotor_body import build_body, declare_body  # the same variables


class CosimJsbsimBody(ModelFmu):
    """6-DOF multirotor rigid body integrated by JSBSim, quad-X or hexa-X."""

    summary = "6-DOF multirotor rigid body integrated by JSBSim (cosim.models.jsbsim_body)"
    experiment = (0.0, 1.0, 1e-3)

    def define(self) -> None:
        declare_body(self, JsbsimBody)

    def build_model(self) -> JsbsimBody:
        return build_body(self, JsbsimBody)
