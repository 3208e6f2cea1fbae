"""Nonlinear 3D overhead crane (INTECO 3D crane family) and the metrics of the paper's Table 1.

The model is a thin binding of ``fmus/crane/crane.c`` (the equations of the rail X, cart Y,
cable length R and swing angles α, β, both input modes, the RK4 integrator, the INTECO
defaults with their sources); :func:`simulate_feedforward` runs the C feed-forward loop;
:func:`crane_metrics` (the paper's Table 1 columns) is numpy on the sampled signals.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

import numpy as np

from cosim import _native as N
from cosim._native import ffi, lib

from . import _validate as V

_DEFAULT = ffi.new("crane_params *")
lib.crane_params_default(_DEFAULT)


@dataclass(frozen=True)
class CraneParams:
    """Crane parameters (SI). Defaults (the INTECO 3D Crane as modelled in its user's manual)
    and their sources: ``fmus/crane/crane.c``; checked by ``crane_params_check``."""

    #: payload mass m_c [kg]
    payload_mass: float = _DEFAULT.payload_mass
    #: cart (trolley) mass m_w [kg]
    cart_mass: float = _DEFAULT.cart_mass
    #: moving rail (bridge) mass m_s [kg]
    rail_mass: float = _DEFAULT.rail_mass
    #: viscous friction of the rail drive T_x [N s/m]
    friction_x: float = _DEFAULT.friction_x
    #: viscous friction of the cart drive T_y [N s/m]
    friction_y: float = _DEFAULT.friction_y
    #: cable length R [m] at reset (ω₀ = √(g/R))
    length: float = _DEFAULT.length
    #: shortest admissible cable length [m] (the model stops with ValueError below it)
    length_min: float = _DEFAULT.length_min
    #: gravity [m/s²]
    gravity: float = _DEFAULT.gravity
    #: 0 = rail/cart accelerations imposed (feed-forward), 1 = forces fx, fy drive them
    mode: int = _DEFAULT.mode
    #: initial rail and cart positions [m], swing angles [rad] and their rates [rad/s]
    x0: float = _DEFAULT.x0
    y0: float = _DEFAULT.y0
    alpha0: float = _DEFAULT.alpha0
    beta0: float = _DEFAULT.beta0
    alpha_dot0: float = _DEFAULT.alpha_dot0
    beta_dot0: float = _DEFAULT.beta_dot0
    #: longest RK4 sub-step [s]
    max_substep: float = _DEFAULT.max_substep

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            v = N.integer(f.name, v) if f.name == "mode" else N.real(f.name, v)
            object.__setattr__(self, f.name, v)
        N.params_struct(self, "crane_params *", lib.crane_params_check)

    def _c(self):
        return self._cp

    def __reduce__(self):
        """Pickled by its fields (the C struct is built again): crane runs travel to the
        worker processes of ``cosim.sweep.engine``."""
        return (CraneParams, tuple(getattr(self, f.name) for f in fields(self)))

    @property
    def omega0(self) -> float:
        """Small-angle pendulum frequency √(g/R) [rad/s] at the initial length."""
        return lib.crane_omega0(self._cp)

    def as_dict(self) -> dict:
        return asdict(self)


_INPUTS = ("ax", "ay", "ar", "fx", "fy")


class Crane:
    """``Crane(params)``; ``step(dt, ax=, ay=, ar=)`` (mode 0) or ``step(dt, fx=, fy=, ar=)``
    (mode 1); ``outputs()``: ``x_rail, vx_rail, y_cart, vy_cart, length, alpha, beta,
    alpha_dot, beta_dot, theta, payload_x, payload_y, payload_z`` plus ``length_dot``,
    ``force_x``, ``force_y`` [N], ``ax_rail``, ``ay_cart`` [m/s²], ``energy`` (mechanical
    energy of the payload, J)."""

    output_names = (
        "x_rail", "vx_rail", "y_cart", "vy_cart", "length", "alpha", "beta",
        "alpha_dot", "beta_dot", "theta", "payload_x", "payload_y", "payload_z",
        "length_dot", "force_x", "force_y", "ax_rail", "ay_cart", "energy",
    )  # fmt: skip

    def __init__(self, params: CraneParams | None = None) -> None:
        self.params = params if params is not None else CraneParams()
        if not isinstance(self.params, CraneParams):
            raise ValueError("params must be a CraneParams")
        self.input_names = ("ax", "ay", "ar") if self.params.mode == 0 else ("fx", "fy", "ar")
        self._c = ffi.new("crane_model *")
        N.fail_if(lib.crane_init(self._c, self.params._c()), self._c)
        self._u = ffi.cast("double *", ffi.addressof(self._c, "u"))
        self._y = ffi.cast("double *", ffi.addressof(self._c, "y"))
        #: the held inputs ax, ay, ar, fx, fy (a mapping view of the C struct)
        self.inputs = N.InputView(self._u, _INPUTS)
        self._index = {name: _INPUTS.index(name) for name in self.input_names}

    def reset(self) -> None:
        lib.crane_reset(self._c)

    @property
    def state(self) -> list[float]:
        """X, Ẋ, Y, Ẏ, R, Ṙ, α, α̇, β, β̇ (a copy)."""
        return ffi.unpack(self._c.s, 10)

    @property
    def time(self) -> float:
        return self._c.time

    def step(self, dt: float, **inputs: float) -> None:
        """Advance by ``dt`` with the inputs held (omitted ones keep their last value)."""
        if type(dt) is not float or not dt > 0.0 or dt == math.inf:
            dt = V.step_size(dt)
        index, u = self._index, self._u
        for k, v in inputs.items():
            i = index.get(k)
            if i is None:
                raise ValueError(f"unknown input {k!r}; accepted: {', '.join(self.input_names)}")
            if type(v) is not float or not math.isfinite(v):
                v = V.finite(k, v)
            u[i] = v
        if lib.crane_step(self._c, dt):
            raise ValueError(N.message(self._c))

    def outputs(self) -> dict[str, float]:
        lib.crane_outputs_update(self._c)
        return dict(zip(self.output_names, ffi.unpack(self._y, 19), strict=True))

    def payload_position(self) -> tuple[float, float, float]:
        o = self.outputs()
        return (o["payload_x"], o["payload_y"], o["payload_z"])

    def mechanical_energy(self) -> float:
        """Kinetic + potential energy of the payload [J] (zero potential at the rail level)."""
        return self.outputs()["energy"]


# ----------------------------------------------------------------------------- feed-forward run


def simulate_feedforward(params: CraneParams | None, t, ax, ay, ar=None) -> dict[str, np.ndarray]:
    """Drive a mode-0 :class:`Crane` with sampled accelerations ``ax(t)``, ``ay(t)``
    (and ``ar(t)``) and return every output at the sample times ``t`` (arrays).

    Between samples the input is held at the interval's mean ``(a_k + a_{k+1})/2``, which makes
    the drive positions second-order accurate in the sample spacing (``crane_feedforward``)."""
    p = params if params is not None else CraneParams()
    if p.mode != 0:
        raise ValueError("params.mode must be 0 (acceleration inputs) for simulate_feedforward")
    t = np.ascontiguousarray(t, dtype=float)
    ax = np.ascontiguousarray(ax, dtype=float)
    ay = np.ascontiguousarray(ay, dtype=float)
    ar = np.zeros_like(t) if ar is None else np.ascontiguousarray(ar, dtype=float)
    if t.ndim != 1 or t.size < 2 or not np.all(np.diff(t) > 0):
        raise ValueError("t must be a 1-D increasing array of at least 2 samples")
    for name, arr in (("ax", ax), ("ay", ay), ("ar", ar)):
        if arr.shape != t.shape or not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} must be finite with the shape of t {t.shape}")
    crane = Crane(p)
    out = np.empty((len(Crane.output_names), t.size))
    buf = ffi.from_buffer
    status = lib.crane_feedforward(crane._c, t.size, buf("double[]", t), buf("double[]", ax),
                                   buf("double[]", ay), buf("double[]", ar),
                                   buf("double[]", out))  # fmt: skip
    N.fail_if(status, crane._c)
    return dict(zip(Crane.output_names, out, strict=True))


@dataclass(frozen=True)
class CraneMetrics:
    """The paper's Table 1 columns plus the residual swing."""

    #: maximum swing angle Θ [rad] over the whole run
    max_theta: float
    #: maximum |payload_x - x_ref| [m]
    max_error_x: float
    #: maximum |payload_y - y_ref| [m]
    max_error_y: float
    #: ∫ (force_x² + force_y²) dt [N² s]: proportional to the drives' copper losses (i ∝ F)
    torque_cost: float
    #: maximum Θ after the move has ended (t >= t_end) [rad]
    residual_swing: float

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def crane_metrics(
    t, theta, payload_x, payload_y, x_ref, y_ref, force_x=None, force_y=None, *, t_end=None
) -> CraneMetrics:
    """Metrics of a crane run from sampled signals (arrays of equal length).

    ``x_ref``, ``y_ref``: the reference payload (= trolley) positions; ``t_end``: end of the
    move (default: the last sample, so the residual swing is Θ there)."""
    t = np.asarray(t, dtype=float)
    arrs = {"theta": theta, "payload_x": payload_x, "payload_y": payload_y, "x_ref": x_ref,
            "y_ref": y_ref}  # fmt: skip
    arrs = {k: np.asarray(v, dtype=float) for k, v in arrs.items()}
    for k, v in arrs.items():
        if v.shape != t.shape:
            raise ValueError(f"{k} must have the shape of t {t.shape}, got {v.shape}")
    if t.size < 2:
        raise ValueError("t must have at least 2 samples")
    if force_x is None or force_y is None:
        cost = float("nan")
    else:
        f2 = np.asarray(force_x, dtype=float) ** 2 + np.asarray(force_y, dtype=float) ** 2
        cost = float(np.trapezoid(f2, t))
    te = float(t[-1]) if t_end is None else V.finite("t_end", t_end)
    after = t >= te - 1e-12
    residual = float(np.max(np.abs(arrs["theta"][after]))) if np.any(after) else float("nan")
    return CraneMetrics(
        max_theta=float(np.max(np.abs(arrs["theta"]))),
        max_error_x=float(np.max(np.abs(arrs["payload_x"] - arrs["x_ref"]))),
        max_error_y=float(np.max(np.abs(arrs["payload_y"] - arrs["y_ref"]))),
        torque_cost=cost,
        residual_swing=residual,
    )
