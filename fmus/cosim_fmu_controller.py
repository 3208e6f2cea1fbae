"""FMU ``controller``: :class:`cosim.models.controller.GeometricController` with its mixer.

Parameters: the gains (:class:`~cosim.models.controller.ControllerParams`) and the airframe
(:mod:`fmus.airframe`, the same names as the ``multirotor_body`` FMU). Inputs: the reference
(``x_ref`` .. ``apsi_ref``, from the ``trajectory`` FMU) and the body state (from
``multirotor_body``). Outputs ``omega_ref_1`` .. ``omega_ref_6`` (0 beyond the airframe's n
rotors), collective thrust, body torques and the mixer's saturation flag. The controller
feeds its inputs straight through: the outputs after a step belong to that step's inputs.
"""

from __future__ import annotations

import sys

try:  # the FMU runs in the Python that loads it: that Python needs this project installed
    import cosim  # noqa: F401
    import fmus.adapter  # noqa: F401
except ModuleNotFoundError as exc:
    raise ModuleNotFoundError(
        f"controller FMU: the Python that loads it ({sys.executable}) needs the cosim-smooth "
        f"project installed (pip install -e <project>): {exc}"
    ) from exc

from cosim.models.controller import ControllerParams, GeometricController
from fmus import airframe
from fmus.adapter import ModelFmu, VariableDoc, dataclass_from_values, dataclass_parameters

GAINS = {
    "k_x": VariableDoc("N/m", "position gain, axis {i} (x, y, z)"),
    "k_v": VariableDoc("N.s/m", "velocity gain, axis {i} (x, y, z)"),
    "k_i": VariableDoc("N/m.s", "position-error integral gain, axis {i} (x, y, z); 0 = none"),
    "integral_limit": VariableDoc("m.s", "limit of each component of the error integral"),
    "k_R": VariableDoc("N.m/rad", "attitude gain about body axis {i} (x, y, z)"),
    "k_Omega": VariableDoc("N.m.s/rad", "angular-rate gain about body axis {i} (x, y, z)"),
    "max_tilt": VariableDoc("rad", "largest tilt of the commanded thrust direction"),
    "feedforward": VariableDoc("1", "1 = flatness feed-forward, 0 = feedback + gravity only"),
}

_ORDER_UNIT = {"": "", "v": "/s", "a": "/s2", "j": "/s3", "s": "/s4"}
_ORDER_WORD = {"": "position", "v": "velocity", "a": "acceleration", "j": "jerk", "s": "snap"}

STATE = {
    "x": VariableDoc("m", "measured position x"),
    "y": VariableDoc("m", "measured position y"),
    "z": VariableDoc("m", "measured position z (up)"),
    "vx": VariableDoc("m/s", "measured velocity x"),
    "vy": VariableDoc("m/s", "measured velocity y"),
    "vz": VariableDoc("m/s", "measured velocity z"),
    "qw": VariableDoc("1", "measured attitude quaternion, scalar part"),
    "qx": VariableDoc("1", "measured attitude quaternion, x part"),
    "qy": VariableDoc("1", "measured attitude quaternion, y part"),
    "qz": VariableDoc("1", "measured attitude quaternion, z part"),
    "p": VariableDoc("rad/s", "measured body rate about body x"),
    "q": VariableDoc("rad/s", "measured body rate about body y"),
    "r": VariableDoc("rad/s", "measured body rate about body z"),
}

EXTRA_OUTPUTS = {
    "thrust": VariableDoc("N", "commanded collective thrust"),
    "torque_x": VariableDoc("N.m", "commanded torque about body x"),
    "torque_y": VariableDoc("N.m", "commanded torque about body y"),
    "torque_z": VariableDoc("N.m", "commanded torque about body z"),
    "saturated": VariableDoc("1", "1 when the mixer clipped a rotor speed, else 0"),
}


def reference_doc(name: str) -> VariableDoc:
    """Unit and description of a reference input such as ``jx_ref`` or ``vpsi_ref``."""
    base = name[: -len("_ref")]
    axis = "psi" if base.endswith("psi") else base[-1]
    prefix = base[: -len(axis)]
    unit = ("rad" if axis == "psi" else "m") + _ORDER_UNIT[prefix]
    return VariableDoc(unit, f"reference {_ORDER_WORD[prefix]} of {axis}")


class CosimController(ModelFmu):
    """Geometric SE(3) tracking controller with flatness feed-forward and mixer."""

    summary = "Geometric SE(3) controller + mixer (cosim.models.controller)"
    experiment = (0.0, 1.0, 1e-3)

    def define(self) -> None:
        self.default_gains = ControllerParams()
        for name, value in dataclass_parameters(self.default_gains):
            field, _, index = name.partition("[")
            doc = GAINS[field]
            if index:
                doc = VariableDoc(doc.unit, doc.description.format(i=index.rstrip("]")))
            self.parameter(name, value, doc)
        self.default_airframe = airframe.declare(self)
        model = GeometricController(self.default_gains, self.default_airframe)
        for name in GeometricController.reference_names:
            self.input(name, model.inputs[name], reference_doc(name))
        for name in GeometricController.state_names:
            self.input(name, model.inputs[name], STATE[name])
        start = model.outputs()
        for i in range(1, airframe.MAX_ROTORS + 1):
            self.output(
                f"omega_ref_{i}",
                start.get(f"omega_ref_{i}", 0.0),
                VariableDoc("rad/s", f"speed reference of rotor {i} (0 beyond the n rotors)"),
            )
        for name, doc in EXTRA_OUTPUTS.items():
            self.output(name, start[name], doc)

    def build_model(self) -> GeometricController:
        gains = dataclass_from_values(self.default_gains, self.values)
        model = GeometricController(gains, airframe.from_values(self.values, self.default_airframe))
        n = model.airframe.n_rotors
        self.output_keys = {k: v for k, v in self.output_keys.items() if not _unused(k, n)}
        for i in range(n + 1, airframe.MAX_ROTORS + 1):
            self.values[f"omega_ref_{i}"] = 0.0
        return model


def _unused(name: str, n: int) -> bool:
    return name.startswith("omega_ref_") and int(name.rsplit("_", 1)[1]) > n
