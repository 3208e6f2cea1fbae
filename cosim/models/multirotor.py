"""6-DOF multirotor rigid body (quaternion attitude), quad-X and hexa-X airframes.

A thin binding of the C model ``fmus/multirotor_body/`` (``multirotor_body.c``: the equations
and the RK4 integrator with quaternion renormalisation; ``airframe.h``/``airframe.c``: the
layouts, the default airframe — PX4's x500 Gazebo model — with the sources of its numbers, and
the mixer). World frame z up; body frame x forward, y left, z up along the thrust::

    ṗ = v,  m v̇ = R e₃ k_T Σ ω_i|ω_i| - m g e₃ + R F_air,  q̇ = ½ q ⊗ (0, Ω),
    J Ω̇ = τ + τ_air - Ω × J Ω

(``F_air``, ``τ_air``: the linear drag ``-D Rᵀ v`` and, with :class:`Aerodynamics`, the rotor
drag, rolling moment and body drag of ``multirotor_body.c``)
plus, with a :class:`GroundContact`, the forces of a ground plane on four landing-gear feet
(spring-damper normal force, friction bounded by the Coulomb limit; the equations and the
sources of the defaults are in ``multirotor_body.c``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields, replace
from math import inf, isfinite

import numpy as np

from cosim import _native as N
from cosim._native import ffi, lib

from . import _validate as V
from .bldc import X500_MOMENT_CONSTANT, X500_MOTOR_CONSTANT  # noqa: F401 (re-exported)
from .mixer import Mixer
from .rotation import quat_to_matrix

_X500 = ffi.new("mr_airframe *")
lib.mr_airframe_default(_X500)
_HEXA = ffi.new("mr_airframe *")
lib.mr_airframe_hexa_x500(_HEXA)
GRAVITY = _X500.gravity
_MAX_ROTORS = lib.MR_MAX_ROTORS


def _layouts() -> dict[str, tuple[tuple[float, ...], tuple[int, ...]]]:
    out = {}
    for i in range(lib.MR_N_LAYOUTS):
        n = lib.mr_layout_rotors(i)
        angles, spin = ffi.new("double[6]"), ffi.new("int[6]")
        lib.mr_layout_defaults(i, angles, spin)
        out[ffi.string(lib.mr_layout_name(i)).decode()] = (
            tuple(angles[0:n]), tuple(spin[0:n]))  # fmt: skip
    return out


#: rotor azimuths (deg, counter-clockwise from body x) and spins (+1 = CCW seen from above)
#: in PX4's motor order, from ``fmus/multirotor_body/airframe.c``
LAYOUTS: dict[str, tuple[tuple[float, ...], tuple[int, ...]]] = _layouts()
_LAYOUT_INDEX = {name: i for i, name in enumerate(LAYOUTS)}


@dataclass(frozen=True)
class Airframe:
    """Multirotor airframe parameters (SI). Defaults: PX4's x500 Gazebo model, as given (with
    their sources) in ``fmus/multirotor_body/airframe.h``; checked by ``mr_airframe_check``."""

    #: total mass [kg]
    mass: float = _X500.mass
    #: principal inertia (Ixx, Iyy, Izz) [kg m²]
    inertia: tuple[float, float, float] = tuple(_X500.inertia)
    #: centre-to-rotor distance [m]
    arm_length: float = _X500.arm_length
    #: thrust coefficient [N s²]
    k_T: float = _X500.k_T
    #: reaction-torque coefficient [N m s²]
    k_Q: float = _X500.k_Q
    #: "quad_x" or "hexa_x" (PX4 motor order, see LAYOUTS)
    layout: str = "quad_x"
    #: rotor spins (+1 CCW seen from above, -1 CW); empty = the layout's default
    spin: tuple[int, ...] = ()
    #: rotor azimuths [deg], counter-clockwise from body x; empty = the layout's default
    rotor_angles_deg: tuple[float, ...] = ()
    #: linear drag coefficients along body x, y, z [N s/m] (0 = no drag)
    drag: tuple[float, float, float] = tuple(_X500.drag)
    #: rotor speed range [rad/s]
    omega_min: float = _X500.omega_min
    omega_max: float = _X500.omega_max
    #: gravity [m/s²]
    gravity: float = _X500.gravity
    #: initial position [m] and yaw [rad] used by ``reset()``
    x0: float = _X500.x0
    y0: float = _X500.y0
    z0: float = _X500.z0
    yaw0: float = _X500.yaw0
    #: longest RK4 sub-step [s]
    max_substep: float = _X500.max_substep
    #: free-form provenance note
    source: str = field(default="PX4 x500 Gazebo model", compare=False)

    def __post_init__(self) -> None:
        if self.layout not in LAYOUTS:
            raise ValueError(f"layout must be one of {sorted(LAYOUTS)}, got {self.layout!r}")
        angles, spins = LAYOUTS[self.layout]
        n = len(angles)
        set_ = object.__setattr__
        set_(self, "inertia", N.vector("inertia", self.inertia, 3))
        set_(self, "drag", N.vector("drag", self.drag, 3))
        spin = tuple(self.spin) if self.spin else spins
        if len(spin) != n or any(s not in (1, -1) for s in spin):
            raise ValueError(f"spin must be {n} values, each +1 or -1, got {self.spin!r}")
        set_(self, "spin", tuple(int(s) for s in spin))
        angles = tuple(self.rotor_angles_deg) if self.rotor_angles_deg else angles
        set_(self, "rotor_angles_deg", N.vector("rotor_angles_deg", angles, n))
        for f in fields(self):
            if f.name not in ("inertia", "drag", "spin", "rotor_angles_deg", "layout", "source"):
                set_(self, f.name, N.real(f.name, getattr(self, f.name)))
        p = ffi.new("mr_airframe *")
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        values["layout"] = _LAYOUT_INDEX[self.layout]
        del values["source"]
        N.fill_struct(p, values)
        N.check(lib.mr_airframe_check, p)
        set_(self, "_cp", p)

    def _c(self):
        """The C ``mr_airframe`` of these values."""
        return self._cp

    @property
    def n_rotors(self) -> int:
        return len(self.spin)

    def rotor_positions(self) -> np.ndarray:
        """Rotor positions (n, 2) in the body frame [m]."""
        out = ffi.new("double[12]")
        lib.mr_airframe_rotor_positions(self._cp, out)
        return np.array(ffi.unpack(out, 2 * self.n_rotors)).reshape(-1, 2)

    def hover_omega(self) -> float:
        """Rotor speed [rad/s] of hover (equal speeds, symmetric layouts)."""
        return lib.mr_airframe_hover_omega(self._cp)

    def as_dict(self) -> dict:
        return asdict(self)

    def with_(self, **changes) -> Airframe:
        return replace(self, **changes)


_GROUND = ffi.new("mr_ground *")
lib.mr_ground_default(_GROUND)


@dataclass(frozen=True)
class GroundContact:
    """The ground plane and the four feet at (±gear_x, ±gear_y, gear_z) of the body frame
    (defaults: the skid ends of PX4's x500 Gazebo model, see ``multirotor_body.c``); checked
    by ``mr_ground_check``. The body starts resting on it (unless ``Airframe.z0`` is higher)."""

    #: height of the ground plane [m] (world, z up)
    z_ground: float = _GROUND.z_ground
    #: half spacing of the feet along body x, y [m]; their height below the centre of mass [m]
    gear_x: float = _GROUND.gear_x
    gear_y: float = _GROUND.gear_y
    gear_z: float = _GROUND.gear_z
    #: normal spring [N/m] and damping [N s/m] per foot
    stiffness: float = _GROUND.stiffness
    damping: float = _GROUND.damping
    #: Coulomb friction coefficient, tangential damping per foot below it [N s/m]
    friction: float = _GROUND.friction
    viscosity: float = _GROUND.viscosity

    def __post_init__(self) -> None:
        p = ffi.new("mr_ground *")
        values = {f.name: N.real(f.name, getattr(self, f.name)) for f in fields(self)}
        for k, v in values.items():
            object.__setattr__(self, k, v)
        N.fill_struct(p, {**values, "enabled": 1})
        N.check(lib.mr_ground_check, p)
        object.__setattr__(self, "_cp", p)

    def _c(self):
        return self._cp


_AERO = ffi.new("mr_aero *")
lib.mr_aero_default(_AERO)


@dataclass(frozen=True)
class Aerodynamics:
    """The air's forces on the body: rotor drag and rolling moment as PX4's x500 Gazebo model
    has them and a quadratic body drag, of the airspeed (equations, defaults and their
    sources: ``fmus/multirotor_body/multirotor_body.c``, the multirotor_body FMU's defaults);
    checked by ``mr_aero_check``. ``MultirotorBody(aero=None)`` has none."""

    #: rotor drag coefficient [N s²/m]: each rotor's force -|ω| c V⊥ across its axis
    rotor_drag: float = _AERO.rotor_drag
    #: rolling-moment coefficient [N s²]: -|ω| μ V⊥
    rolling_moment: float = _AERO.rolling_moment
    #: height of the rotor hubs above the centre of mass [m]
    rotor_height: float = _AERO.rotor_height
    #: C_D A along body x, y, z [m²] (quadratic body drag)
    drag_area: tuple[float, float, float] = tuple(_AERO.drag_area)
    #: air density [kg/m³]
    air_density: float = _AERO.air_density

    def __post_init__(self) -> None:
        p = ffi.new("mr_aero *")
        set_ = object.__setattr__
        set_(self, "drag_area", N.vector("drag_area", self.drag_area, 3))
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        for k, v in values.items():
            if k != "drag_area":
                set_(self, k, N.real(k, v))
        N.fill_struct(p, {f.name: getattr(self, f.name) for f in fields(self)})
        N.check(lib.mr_aero_check, p)
        set_(self, "_cp", p)

    def _c(self):
        return self._cp


#: the outputs derived at the end of a step (accelerations, specific force, contact force)
DERIVED_OUTPUTS = ("ax", "ay", "az", "sfx", "sfy", "sfz", "p_dot", "q_dot", "r_dot",
                   "contact_force")  # fmt: skip


def x500(**changes) -> Airframe:
    """PX4's x500 quadrotor (Gazebo model values), optionally modified."""
    return Airframe(**changes)


def hexa_x500(**changes) -> Airframe:
    """A hexa-X built from x500 parts (``mr_airframe_hexa_x500`` in
    ``fmus/multirotor_body/airframe.c``: six x500 arms and propellers, 2.4 kg,
    Ixx = Iyy = 0.026, Izz = 0.048 kg m²; derived, not an official PX4 model)."""
    base = dict(mass=_HEXA.mass, inertia=tuple(_HEXA.inertia), layout="hexa_x",
                source="x500 parts in hexa-X (derived)")  # fmt: skip
    base.update(changes)
    return Airframe(**base)


class MultirotorBody:
    """The rigid body. ``step(dt, omega_1=..., ..., omega_n=...)``, ``outputs()``; ``step``
    also takes ``wind_x``, ``wind_y``, ``wind_z`` (world, m/s) and ``thrust_efficiency_<i>``
    (:attr:`extra_input_names`)."""

    state_names = ("x", "y", "z", "vx", "vy", "vz", "qw", "qx", "qy", "qz", "p", "q", "r")

    def __init__(
        self,
        airframe: Airframe | None = None,
        ground: GroundContact | None = None,
        aero: Aerodynamics | None = None,
    ) -> None:
        self.airframe = airframe if airframe is not None else x500()
        if not isinstance(self.airframe, Airframe):
            raise ValueError("airframe must be an Airframe")
        if ground is not None and not isinstance(ground, GroundContact):
            raise ValueError("ground must be a GroundContact or None")
        if aero is not None and not isinstance(aero, Aerodynamics):
            raise ValueError("aero must be an Aerodynamics or None")
        self.ground, self.aero = ground, aero
        self.mixer = Mixer(self.airframe)
        self.input_names = tuple(f"omega_{i + 1}" for i in range(self.airframe.n_rotors))
        self.output_names = (
            "x", "y", "z", "vx", "vy", "vz", "qw", "qx", "qy", "qz",
            "roll", "pitch", "yaw", "p", "q", "r",
        )  # fmt: skip
        self._input_index = {name: i for i, name in enumerate(self.input_names)}
        self._b = ffi.new("mr_body *")
        g = ffi.NULL if ground is None else ground._c()
        a = ffi.NULL if aero is None else aero._c()
        N.fail_if(lib.mr_body_init_full(self._b, self.airframe._c(), g, a), self._b)
        self._omega = self._b.u.omega
        self._y = ffi.cast("double *", ffi.addressof(self._b, "y"))
        n = self.airframe.n_rotors
        #: the other inputs (the FMU's): the wind (world, m/s) and each rotor's propeller
        #: efficiency (0..1, a fault of fmus/bldc_motor)
        self.extra_input_names = ("wind_x", "wind_y", "wind_z",
                                  *(f"thrust_efficiency_{i + 1}" for i in range(n)))
        self._extra = {"wind_x": (self._b.a.wind, 0), "wind_y": (self._b.a.wind, 1),
                       "wind_z": (self._b.a.wind, 2)}  # fmt: skip
        for i in range(n):
            self._extra[f"thrust_efficiency_{i + 1}"] = (self._b.u.thrust_efficiency, i)

    def reset(self) -> None:
        lib.mr_body_reset(self._b)

    @property
    def state(self) -> list[float]:
        """x, y, z, vx, vy, vz, qw, qx, qy, qz, p, q, r (a copy)."""
        return ffi.unpack(self._b.s, 13)

    @property
    def omega(self) -> list[float]:
        """The held rotor speeds [rad/s]."""
        return ffi.unpack(self._omega, self.airframe.n_rotors)

    @property
    def time(self) -> float:
        return self._b.time

    def set_state(self, **values: float) -> None:
        """Overwrite state entries by name (x, y, z, vx, vy, vz, qw, qx, qy, qz, p, q, r);
        the quaternion is renormalised."""
        s = self.state
        for k, v in values.items():
            if k not in self.state_names:
                raise ValueError(f"unknown state {k!r}; accepted: {', '.join(self.state_names)}")
            s[self.state_names.index(k)] = V.finite(k, v)
        N.fail_if(lib.mr_body_set_state(self._b, s), self._b)

    def wrench(self) -> tuple[float, float, float, float]:
        """Body thrust [N] and torques [N m] of the held rotor speeds."""
        out = ffi.new("double[4]")
        lib.mr_body_wrench(self._b, out)
        return tuple(out)

    def step(self, dt: float, **inputs: float) -> None:
        """Advance by ``dt`` with rotor speeds ``omega_1..omega_n`` [rad/s] held (omitted
        ones keep their last value)."""
        if type(dt) is not float or not dt > 0.0 or dt == inf:
            dt = V.step_size(dt)
        index, omega = self._input_index, self._omega
        for k, v in inputs.items():
            i = index.get(k)
            if type(v) is not float or not isfinite(v):
                v = V.finite(k, v)
            if i is None:
                if k not in self._extra:
                    names = ", ".join((*self.input_names, *self.extra_input_names))
                    raise ValueError(f"unknown input {k!r}; accepted: {names}")
                array, j = self._extra[k]
                array[j] = v  # (range checked by the step)
                continue
            omega[i] = v
        if lib.mr_body_step(self._b, dt):
            raise ValueError(N.message(self._b))

    def rotation(self) -> np.ndarray:
        return np.array(quat_to_matrix(tuple(self.state[6:10])))

    def outputs(self) -> dict[str, float]:
        return dict(zip(self.output_names, ffi.unpack(self._y, 16), strict=True))

    def derived(self) -> dict[str, float]:
        """:data:`DERIVED_OUTPUTS` at the end of the last step: linear acceleration (world),
        specific force (body; what an accelerometer reads), angular acceleration, normal
        force of the ground [m/s², rad/s², N]."""
        y = self._b.y
        return {name: getattr(y, name) for name in DERIVED_OUTPUTS}

    def air_force(self) -> tuple[float, float, float]:
        """The air's force on the body at the end of the last step, body frame [N]."""
        y = self._b.y
        return (y.air_x, y.air_y, y.air_z)

    def rest_height(self) -> float:
        """Height of the centre of mass resting level on the ground [m] (with a ground)."""
        return lib.mr_body_rest_height(self._b)
