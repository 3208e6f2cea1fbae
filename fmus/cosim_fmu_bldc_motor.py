"""FMU ``bldc_motor``: :class:`cosim.models.bldc.BldcMotor` as an FMI 2.0 co-simulation slave.

Parameters are the fields of :class:`~cosim.models.bldc.BldcParams`; inputs ``voltage``
(``mode`` 0) and ``omega_ref`` (``mode`` 1, the ESC speed loop); outputs per the model.
"""

from __future__ import annotations

import sys

try:  # the FMU runs in the Python that loads it: that Python needs this project installed
    import cosim  # noqa: F401
    import fmus.adapter  # noqa: F401
except ModuleNotFoundError as exc:
    raise ModuleNotFoundError(
        f"bldc_motor FMU: the Python that loads it ({sys.executable}) needs the cosim-smooth "
        f"project installed (pip install -e <project>): {exc}"
    ) from exc

from cosim.models.bldc import BldcMotor, BldcParams
from fmus.adapter import ModelFmu, VariableDoc, dataclass_from_values, dataclass_parameters

PARAMETERS = {
    "R_e": VariableDoc("Ohm", "armature (phase-to-phase) resistance"),
    "L_e": VariableDoc("H", "armature inductance"),
    "K_b": VariableDoc("V.s/rad", "back-EMF constant"),
    "K_tau": VariableDoc("N.m/A", "torque constant"),
    "J_M": VariableDoc("kg.m2", "motor rotor inertia"),
    "J_R": VariableDoc("kg.m2", "propeller inertia"),
    "gamma_M": VariableDoc("N.m.s/rad", "viscous friction coefficient"),
    "K_d": VariableDoc("N.m.s2/rad2", "propeller drag coefficient (load torque K_d w|w|)"),
    "v_supply": VariableDoc("V", "supply voltage, the ESC output saturates there"),
    "mode": VariableDoc("1", "0 = the voltage input drives the motor, 1 = ESC follows omega_ref"),
    "esc_kp": VariableDoc("V.s/rad", "ESC speed loop proportional gain"),
    "esc_ki": VariableDoc("V/rad", "ESC speed loop integral gain"),
    "esc_feedforward": VariableDoc("1", "1 = ESC adds the stationary voltage of omega_ref"),
    "esc_bidirectional": VariableDoc("1", "1 = ESC may apply negative voltage, 0 = [0, v_supply]"),
    "esc_rate": VariableDoc("Hz", "ESC control loop rate"),
    "omega0": VariableDoc("rad/s", "initial rotor speed (initial current is stationary there)"),
    "max_substep": VariableDoc("s", "longest internal integration sub-step"),
}

INPUTS = {
    "voltage": VariableDoc("V", "terminal voltage (used in mode 0)"),
    "omega_ref": VariableDoc("rad/s", "rotor speed reference of the ESC (used in mode 1)"),
}

OUTPUTS = {
    "omega": VariableDoc("rad/s", "rotor angular speed"),
    "current": VariableDoc("A", "armature current"),
    "torque": VariableDoc("N.m", "load torque on the motor shaft (propeller inertia and drag)"),
    "power": VariableDoc("W", "electrical input power v*i"),
    "energy": VariableDoc("J", "electrical energy drawn since the start"),
    "applied_voltage": VariableDoc("V", "voltage applied to the motor (input or ESC output)"),
    "omega_dot": VariableDoc("rad/s2", "rotor angular acceleration"),
}

#: model output key -> FMU output name, where the model's name is taken by an input
OUTPUT_NAMES = {"voltage": "applied_voltage"}


class CosimBldcMotor(ModelFmu):
    """BLDC motor with propeller and ESC (the paper's eqs. 3-11)."""

    summary = "BLDC motor + propeller + ESC speed loop (cosim.models.bldc.BldcMotor)"
    experiment = (0.0, 0.5, 1e-3)

    def define(self) -> None:
        self.defaults = BldcParams()
        for name, value in dataclass_parameters(self.defaults):
            self.parameter(name, value, PARAMETERS[name])
        start = BldcMotor(self.defaults)
        for name in BldcMotor.input_names:
            self.input(name, 0.0, INPUTS[name])
        outputs = start.outputs()
        for key in BldcMotor.output_names:
            name = OUTPUT_NAMES.get(key, key)
            self.output(name, outputs[key], OUTPUTS[name], key=key)

    def build_model(self) -> BldcMotor:
        return BldcMotor(dataclass_from_values(self.defaults, self.values))
