"""FMU ``crane``: :class:`cosim.models.crane.Crane`, the nonlinear 3D overhead crane.

Parameters: :class:`~cosim.models.crane.CraneParams` (INTECO 3D crane defaults; the field
``length`` is the parameter ``length0``, as ``length`` is an output). Inputs: in
``mode`` 0 the rail and cart accelerations ``ax``, ``ay`` are imposed (the paper's
feed-forward set-up), in ``mode`` 1 the drive forces ``fx``, ``fy``; ``ar`` is the cable-length
acceleration in both (0 = constant length). The inputs of the other mode are ignored.
Outputs: rail/cart positions and velocities, cable length, swing angles and rates, total swing
``theta``, payload position, drive forces and the payload's mechanical energy.
"""

from __future__ import annotations

import sys

try:  # the FMU runs in the Python that loads it: that Python needs this project installed
    import cosim  # noqa: F401
    import fmus.adapter  # noqa: F401
except ModuleNotFoundError as exc:
    raise ModuleNotFoundError(
        f"crane FMU: the Python that loads it ({sys.executable}) needs the cosim-smooth "
        f"project installed (pip install -e <project>): {exc}"
    ) from exc

from cosim.models.crane import Crane, CraneParams
from fmus.adapter import ModelFmu, VariableDoc, dataclass_from_values, dataclass_parameters

PARAMETERS = {
    "payload_mass": VariableDoc("kg", "payload mass"),
    "cart_mass": VariableDoc("kg", "cart (trolley) mass"),
    "rail_mass": VariableDoc("kg", "moving rail (bridge) mass"),
    "friction_x": VariableDoc("N.s/m", "viscous friction of the rail drive"),
    "friction_y": VariableDoc("N.s/m", "viscous friction of the cart drive"),
    "length0": VariableDoc("m", "cable length at the start (CraneParams.length)"),
    "length_min": VariableDoc("m", "shortest admissible cable length"),
    "gravity": VariableDoc("m/s2", "gravitational acceleration"),
    "mode": VariableDoc("1", "0 = accelerations ax, ay imposed, 1 = forces fx, fy drive"),
    "x0": VariableDoc("m", "initial rail position"),
    "y0": VariableDoc("m", "initial cart position"),
    "alpha0": VariableDoc("rad", "initial swing angle alpha (x-z plane)"),
    "beta0": VariableDoc("rad", "initial swing angle beta (out of the x-z plane)"),
    "alpha_dot0": VariableDoc("rad/s", "initial swing rate of alpha"),
    "beta_dot0": VariableDoc("rad/s", "initial swing rate of beta"),
    "max_substep": VariableDoc("s", "longest internal integration sub-step"),
}

INPUTS = {
    "ax": VariableDoc("m/s2", "rail (bridge) acceleration along x (mode 0)"),
    "ay": VariableDoc("m/s2", "cart (trolley) acceleration along y (mode 0)"),
    "fx": VariableDoc("N", "rail drive force along x (mode 1)"),
    "fy": VariableDoc("N", "cart drive force along y (mode 1)"),
    "ar": VariableDoc("m/s2", "cable length acceleration (0 = constant length)"),
}

OUTPUTS = {
    "x_rail": VariableDoc("m", "rail (bridge) position x"),
    "vx_rail": VariableDoc("m/s", "rail (bridge) velocity"),
    "y_cart": VariableDoc("m", "cart (trolley) position y"),
    "vy_cart": VariableDoc("m/s", "cart (trolley) velocity"),
    "length": VariableDoc("m", "cable length"),
    "alpha": VariableDoc("rad", "swing angle alpha (x-z plane)"),
    "beta": VariableDoc("rad", "swing angle beta (out of the x-z plane)"),
    "alpha_dot": VariableDoc("rad/s", "swing rate of alpha"),
    "beta_dot": VariableDoc("rad/s", "swing rate of beta"),
    "theta": VariableDoc("rad", "total swing from the vertical"),
    "payload_x": VariableDoc("m", "payload position x"),
    "payload_y": VariableDoc("m", "payload position y"),
    "payload_z": VariableDoc("m", "payload position z (up, suspension point at 0)"),
    "length_dot": VariableDoc("m/s", "cable length rate"),
    "force_x": VariableDoc("N", "rail drive force"),
    "force_y": VariableDoc("N", "cart drive force"),
    "ax_rail": VariableDoc("m/s2", "rail acceleration"),
    "ay_cart": VariableDoc("m/s2", "cart acceleration"),
    "energy": VariableDoc("J", "mechanical energy of the payload"),
}

#: CraneParams fields whose FMU name differs: ``length`` is the name of an output
RENAMES = {"length": "length0"}


class CosimCrane(ModelFmu):
    """Nonlinear 3D overhead crane (INTECO 3D crane family)."""

    summary = "Nonlinear 3D overhead crane, INTECO 3D crane defaults (cosim.models.crane)"
    experiment = (0.0, 5.0, 1e-3)

    def define(self) -> None:
        self.defaults = CraneParams()
        for name, value in dataclass_parameters(self.defaults, RENAMES):
            self.parameter(name, value, PARAMETERS[name])
        for name, doc in INPUTS.items():
            self.input(name, 0.0, doc)
        model = Crane(self.defaults)
        start = model.outputs()
        for name in Crane.output_names:
            self.output(name, start[name], OUTPUTS[name])

    def build_model(self) -> Crane:
        model = Crane(dataclass_from_values(self.defaults, self.values, renames=RENAMES))
        #: the inputs of this mode (ax, ay, ar or fx, fy, ar)
        self.input_names = list(model.input_names)
        return model
