"""The multirotor rigid body integrated by JSBSim: an alternative to :class:`MultirotorBody`.

Same airframe, same interface, same frames (world x, y horizontal, z up; body FLU; quaternion
body-to-world, Hamilton). What differs is the integrator: JSBSim's equations of motion of a
rigid body over a planet. The rotor wrench comes from the project's one copy of the rotor
equations, :meth:`cosim.models.mixer.Mixer.wrench` (thrust k_T ω|ω| along body z, torques of
the rotor layout); JSBSim only integrates the body under it.

JSBSim model, generated from the :class:`~cosim.models.multirotor.Airframe` at construction
into a folder of the cache keyed by the files' content (``cosim.fmi.cache.stored``: written
once for all runs of an airframe, nothing in the temporary folder, nothing read from the
package):

- ``planet.xml``: a sphere of radius :data:`PLANET_RADIUS`, no rotation (so a still body stays
  still: no Coriolis or centrifugal drift), ``J2 = 0`` and ``GM = g (R + z0)²`` so the
  gravitational acceleration is exactly ``airframe.gravity`` at the start height;
- ``aircraft/multirotor/multirotor.xml``: mass and principal inertia at the origin of the
  structural frame (CG = aero reference = rotor plane centre), empty ``<ground_reactions/>``
  and ``<propulsion/>``, four ``<external_reactions>`` — a ``thrust`` force along body −Z
  (JSBSim's body frame is FRD, i.e. along FLU +z) and three body-axis moments — and
  ``<aerodynamics>`` holding the airframe's linear drag (body axes X, Y, Z: ``-drag_i · u_i``
  with the body velocity relative to the air, zero if ``drag`` is zero).

Frames: the world frame is the tangent plane at latitude 0, longitude 0, altitude 0 of the
sphere, axes x = north, y = west, z = up; JSBSim's ECEF there is (X up, Y east, Z north), so
world = (Z, -Y, X - R). Body FLU = diag(1, -1, -1) · body FRD. Units: ft = 0.3048 m, lbf =
4.4482216152605 N (exact definitions), mass in slug = kg · 0.3048 / 4.4482216152605 written
as a weight in lbs with JSBSim's own slug-to-lb factor (read back and checked), inertia in
slug ft² = kg m² / (4.4482216152605 · 0.3048).

Integration: each caller step ``dt`` is split into ``n = ceil(dt / airframe.max_substep)``
equal JSBSim frames of ``dt / n`` (an integer divisor of the caller's step; 1 kHz for the
default 1 ms substep at a 1 ms step). JSBSim evaluates the forces at the end of a frame for the
next one, so after new rotor speeds are set one zero-length frame (integration suspended)
recomputes the accelerations before the state moves: the wrench acts from the start of the
step, as in :class:`MultirotorBody`. Integrators (``simulation/integrator/...``): see
:data:`INTEGRATORS`.

Curvature of the sphere: the gravity direction tilts by distance/R (1.0e-5 rad at 64 m) and its
magnitude changes by 2 Δz / R (2.0e-5 relative at 64 m) — below the noise of any flight test,
stated in ``docs/jsbsim.md``.
"""

from __future__ import annotations

import math
import os
import warnings

from . import _validate as V
from .mixer import Mixer
from .multirotor import Airframe, x500
from .rotation import euler_to_quat, matrix_to_quat, quat_to_euler

#: metres per foot (exact)
FT = 0.3048
#: newtons per pound-force (exact: 0.45359237 kg · 9.80665 m/s²)
LBF = 4.4482216152605
#: planet radius [m]: the Earth's mean radius (a sphere; only the tangent plane is used)
PLANET_RADIUS = 6_371_000.0
#: JSBSim integrator codes (FGPropagate): 1 rectangular Euler, 3/4 Adams-Bashforth 2nd/3rd
#: order. Positions and attitude (driven by the continuous velocities and rates): always
#: Adams-Bashforth 3. Rates (driven by the wrench, which jumps when the rotor speeds change):
#: Euler, Adams-Bashforth 2, then 3 in the frames after a change, so the multistep history
#: never mixes derivatives of two different wrenches (see :meth:`JsbsimBody.step`).
POSITION_INTEGRATOR = 4
RATE_INTEGRATORS = (1, 3, 4)
_RATE_PROPS = ("simulation/integrator/rate/rotational", "simulation/integrator/rate/translational")

_OUTPUT_NAMES = (
    "x", "y", "z", "vx", "vy", "vz", "qw", "qx", "qy", "qz",
    "roll", "pitch", "yaw", "p", "q", "r",
)  # fmt: skip


# jsbsim's get_Tec2b() returns a numpy.matrix, which numpy flags on every call
warnings.filterwarnings("ignore", message="the matrix subclass", category=PendingDeprecationWarning)


def _import_jsbsim():
    from cosim._extras import need

    jsbsim = need("jsbsim", "jsbsim")
    jsbsim.FGJSBBase().debug_lvl = 0  # no start-up banner
    return jsbsim


def planet_xml(airframe: Airframe) -> str:
    """The non-rotating spherical planet, gravity = ``airframe.gravity`` at height ``z0``."""
    r_ft = PLANET_RADIUS / FT
    r0_ft = (PLANET_RADIUS + airframe.z0) / FT
    gm = airframe.gravity / FT * r0_ft * r0_ft
    return f"""<?xml version="1.0"?>
<planet name="cosim-nonrotating-sphere">
  <semimajor_axis unit="FT">{r_ft!r}</semimajor_axis>
  <semiminor_axis unit="FT">{r_ft!r}</semiminor_axis>
  <rotation_rate unit="RAD/SEC">0.0</rotation_rate>
  <GM unit="FT3/SEC2">{gm!r}</GM>
  <J2>0.0</J2>
</planet>
"""


def aircraft_xml(airframe: Airframe, slug_to_lb: float = 32.174049) -> str:
    """The rigid body: mass, inertia, thrust force, three moments, linear drag."""
    af = airframe
    mass_slug = af.mass * FT / LBF
    k_inertia = 1.0 / (LBF * FT)
    ixx, iyy, izz = (i * k_inertia for i in af.inertia)
    k_drag = FT / LBF  # N s/m -> lbf s/ft
    zero = '<location unit="IN"><x>0</x><y>0</y><z>0</z></location>'

    def loc(name: str) -> str:
        return zero.replace("<location", f'<location name="{name}"')

    def moment(name: str, axis: tuple[int, int, int]) -> str:
        x, y, z = axis
        return (
            f'    <moment name="{name}" frame="BODY">\n'
            f"      <direction><x>{x}</x><y>{y}</y><z>{z}</z></direction>\n    </moment>\n"
        )

    aero = ""
    for axis, d, vel in zip("XYZ", af.drag, ("u", "v", "w"), strict=True):
        if d > 0.0:
            aero += (
                f'    <axis name="{axis}">\n      <function name="aero/force/drag_{axis}">\n'
                f"        <description>linear drag along body {axis}</description>\n"
                f"        <product><property>velocities/{vel}-aero-fps</property>"
                f"<value>{-d * k_drag!r}</value></product>\n      </function>\n    </axis>\n"
            )
        else:
            aero += f'    <axis name="{axis}"/>\n'
    aero += "".join(f'    <axis name="{m}"/>\n' for m in ("ROLL", "PITCH", "YAW"))
    aerodynamics = f"  <aerodynamics>\n{aero}  </aerodynamics>"
    return f"""<?xml version="1.0"?>
<fdm_config name="multirotor" version="2.0" release="BETA">
  <fileheader>
    <author>cosim.models.jsbsim_body</author>
    <description>Rigid body of a {af.layout} multirotor ({af.source}), generated</description>
  </fileheader>
  <metrics>
    <wingarea unit="FT2">1.0</wingarea>
    <wingspan unit="FT">1.0</wingspan>
    <chord unit="FT">1.0</chord>
    {loc("AERORP")}
    {loc("EYEPOINT")}
    {loc("VRP")}
  </metrics>
  <mass_balance>
    <ixx unit="SLUG*FT2">{ixx!r}</ixx>
    <iyy unit="SLUG*FT2">{iyy!r}</iyy>
    <izz unit="SLUG*FT2">{izz!r}</izz>
    <emptywt unit="LBS">{mass_slug * slug_to_lb!r}</emptywt>
    {loc("CG")}
  </mass_balance>
  <ground_reactions/>
  <propulsion/>
  <external_reactions>
    <force name="thrust" frame="BODY">
      {zero}
      <direction><x>0</x><y>0</y><z>-1</z></direction>
    </force>
{moment("torque_x", (1, 0, 0))}{moment("torque_y", (0, 1, 0))}{moment("torque_z", (0, 0, 1))}\
  </external_reactions>
{aerodynamics}
</fdm_config>
"""


class JsbsimBody:
    """The rigid body integrated by JSBSim. ``step(dt, omega_1=..., ..., omega_n=...)``,
    ``outputs()``; the interface of :class:`cosim.models.multirotor.MultirotorBody`."""

    state_names = ("x", "y", "z", "vx", "vy", "vz", "qw", "qx", "qy", "qz", "p", "q", "r")

    def __init__(self, airframe: Airframe | None = None) -> None:
        self.airframe = airframe if airframe is not None else x500()
        if not isinstance(self.airframe, Airframe):
            raise ValueError("airframe must be an Airframe")
        af = self.airframe
        self.mixer = Mixer(af)
        self.input_names = tuple(f"omega_{i + 1}" for i in range(af.n_rotors))
        self.output_names = _OUTPUT_NAMES
        jsbsim = _import_jsbsim()
        from cosim.fmi.cache import stored

        # the generated model files in the cache (keyed by their content: written once for
        # every run and process of this airframe, nothing in the temporary folder)
        self._dir = str(stored("jsbsim", {
            "planet.xml": planet_xml(af),
            "aircraft/multirotor/multirotor.xml": aircraft_xml(af),
        }))  # fmt: skip
        fdm = jsbsim.FGFDMExec(self._dir, None)
        fdm.set_debug_level(0)
        if not fdm.load_planet(os.path.join(self._dir, "planet.xml"), False):
            raise ValueError("JsbsimBody: JSBSim rejected the generated planet file")
        if not fdm.load_model("multirotor"):
            raise ValueError("JsbsimBody: JSBSim rejected the generated aircraft file")
        mass = fdm.get_property_value("inertia/mass-slugs")
        want = af.mass * FT / LBF
        if abs(mass - want) > 1e-12 * want:
            raise ValueError(f"JsbsimBody: JSBSim mass {mass!r} slug, expected {want!r} slug")
        self.fdm = fdm
        self._set = fdm.set_property_value
        self._get = fdm.get_property_value
        self._set("simulation/gravity-model", 0)  # GM / r², spherical planet
        self._set("simulation/integrator/position/rotational", POSITION_INTEGRATOR)
        self._set("simulation/integrator/position/translational", POSITION_INTEGRATOR)
        self._rate_order = 0
        self._set_rate_integrator(len(RATE_INTEGRATORS) - 1)
        #: JSBSim frame length [s] of the last step (dt / n)
        self.frame = None
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        af = self.airframe
        self.omega = [0.0] * af.n_rotors
        self.time = 0.0
        self._initial_conditions(
            (af.x0, af.y0, af.z0), (0.0, 0.0, 0.0), euler_to_quat(0.0, 0.0, af.yaw0), (0.0,) * 3
        )

    def set_state(self, **values: float) -> None:
        """Overwrite state entries by name (x, y, z, vx, vy, vz, qw, qx, qy, qz, p, q, r); the
        quaternion is renormalised. Re-initialises JSBSim at the new state (the integrator
        history restarts)."""
        state = dict(zip(self.state_names, self._state(), strict=True))
        for k, v in values.items():
            if k not in self.state_names:
                raise ValueError(f"unknown state {k!r}; accepted: {', '.join(self.state_names)}")
            state[k] = V.finite(k, v)
        q = [state[k] for k in ("qw", "qx", "qy", "qz")]
        qn = math.sqrt(sum(c * c for c in q))
        if not qn > 0.0:
            raise ValueError("quaternion (qw, qx, qy, qz) must be non-zero")
        q = tuple(c / qn for c in q)
        self._initial_conditions(
            (state["x"], state["y"], state["z"]),
            (state["vx"], state["vy"], state["vz"]),
            q,
            (state["p"], state["q"], state["r"]),
        )

    def _initial_conditions(self, pos, vel, quat, rates) -> None:
        """Place JSBSim at a world-frame state (position, velocity, quaternion, FLU rates)."""
        s = self._set
        x, y, z = pos
        r = PLANET_RADIUS
        # tangent-plane point (north x, west y, up z) -> geocentric latitude, longitude, height
        ex, ey, ez = r + z, -y, x
        rad = math.sqrt(ex * ex + ey * ey + ez * ez)
        lat = math.asin(ez / rad)
        lon = math.atan2(ey, ex)
        # attitude relative to the local NED at that point: R_ned_frd = Tw2n · R_w · D
        rw = _quat_matrix(quat)
        tw2n = _world_to_local_ned(lat, lon)
        m = [[sum(tw2n[i][k] * rw[k][j] for k in range(3)) for j in range(3)] for i in range(3)]
        for row in m:  # · D = diag(1, -1, -1) on the right (FLU -> FRD body axes)
            row[1], row[2] = -row[1], -row[2]
        roll, pitch, yaw = quat_to_euler(matrix_to_quat(m))
        vn = [sum(tw2n[i][k] * vel[k] for k in range(3)) for i in range(3)]
        s("ic/lat-gc-rad", lat)
        s("ic/long-gc-rad", lon)
        s("ic/h-sl-ft", (rad - r) / FT)
        s("ic/phi-rad", roll)
        s("ic/theta-rad", pitch)
        s("ic/psi-true-rad", yaw)
        s("ic/vn-fps", vn[0] / FT)
        s("ic/ve-fps", vn[1] / FT)
        s("ic/vd-fps", vn[2] / FT)
        s("ic/p-rad_sec", rates[0])
        s("ic/q-rad_sec", -rates[1])
        s("ic/r-rad_sec", -rates[2])
        self._start()
        self._q_last = quat
        self._read()

    def _start(self) -> None:
        """Start JSBSim at the initial conditions under the held wrench: ``run_ic`` fills
        the Adams-Bashforth history with the derivatives of that state and wrench."""
        self._apply_wrench()
        if not self.fdm.run_ic():
            raise ValueError("JsbsimBody: JSBSim failed to apply the initial conditions")
        #: True until the first step: that step restarts JSBSim with its inputs' wrench
        self._fresh = True

    def _set_rate_integrator(self, order: int) -> None:
        """Use RATE_INTEGRATORS[order] for the body rates and velocities."""
        if order != self._rate_order:
            code = RATE_INTEGRATORS[order]
            for name in _RATE_PROPS:
                self._set(name, code)
            self._rate_order = order

    def _apply_wrench(self) -> None:
        wrench = tuple(float(v) for v in self.mixer.wrench(self.omega))
        self._wrench = wrench
        thrust, tx, ty, tz = wrench
        k = 1.0 / (LBF * FT)  # N m -> lbf ft
        s = self._set
        s("external_reactions/thrust/magnitude", thrust / LBF)
        s("external_reactions/torque_x/magnitude-lbsft", tx * k)
        s("external_reactions/torque_y/magnitude-lbsft", -ty * k)
        s("external_reactions/torque_z/magnitude-lbsft", -tz * k)

    def _refresh(self) -> None:
        """A zero-length JSBSim frame: forces and accelerations of the current inputs."""
        fdm = self.fdm
        fdm.suspend_integration()
        fdm.run()
        fdm.resume_integration()

    def step(self, dt: float, **inputs: float) -> None:
        """Advance by ``dt`` with rotor speeds ``omega_1..omega_n`` [rad/s] held (omitted
        ones keep their last value)."""
        dt = V.step_size(dt)
        for k, v in inputs.items():
            if k not in self.input_names:
                raise ValueError(f"unknown input {k!r}; accepted: {', '.join(self.input_names)}")
            self.omega[int(k[6:]) - 1] = V.finite(k, v)
        n = max(1, math.ceil(dt / self.airframe.max_substep - 1e-9))
        h = dt / n
        fdm = self.fdm
        if h != self.frame:
            fdm.set_dt(h)
            self.frame = h
        last = len(RATE_INTEGRATORS) - 1
        if self._fresh:  # still at the initial conditions: restart with this step's wrench
            self._start()  # (run_ic fills the whole history with the new derivatives)
            self._fresh = False
            self._set_rate_integrator(last)
            k0 = last
        elif tuple(float(v) for v in self.mixer.wrench(self.omega)) != self._wrench:
            self._apply_wrench()
            self._refresh()
            k0 = 0  # Euler, AB2, AB3, ... from here: the history restarts with this wrench
        else:
            k0 = last  # same wrench: the history is consistent
        for i in range(n):
            self._set_rate_integrator(min(k0 + i, last))
            fdm.run()
        self.time += dt
        self._read()
        if not all(math.isfinite(v) for v in self._out.values()):
            raise ValueError("JsbsimBody: state became non-finite (check inputs)")

    # ------------------------------------------------------------------ outputs
    def _read(self) -> None:
        g = self._get
        r = PLANET_RADIUS / FT
        ex, ey, ez = (g(f"position/ecef-{a}-ft") for a in "xyz")
        vx, vy, vz = (g(f"velocities/ecef-{a}-fps") for a in "xyz")
        tec2b = self.fdm.get_propagate().get_Tec2b().tolist()
        # R_world_FLU = A · Tec2bᵀ · D, A = ECEF -> world rows (Z, -Y, X), D = diag(1, -1, -1)
        a_rows = ((2, 1.0), (1, -1.0), (0, 1.0))
        rw = [
            [sign * float(tec2b[j][idx]) * (1.0 if j == 0 else -1.0) for j in range(3)]
            for idx, sign in a_rows
        ]
        q = matrix_to_quat(rw)
        ql = self._q_last
        if q[0] * ql[0] + q[1] * ql[1] + q[2] * ql[2] + q[3] * ql[3] < 0.0:
            q = (-q[0], -q[1], -q[2], -q[3])  # continuous sign, as an integrated quaternion
        self._q_last = q
        roll, pitch, yaw = quat_to_euler(q)
        self._out = {
            "x": ez * FT, "y": -ey * FT, "z": (ex - r) * FT,
            "vx": vz * FT, "vy": -vy * FT, "vz": vx * FT,
            "qw": q[0], "qx": q[1], "qy": q[2], "qz": q[3],
            "roll": roll, "pitch": pitch, "yaw": yaw,
            "p": g("velocities/p-rad_sec"),
            "q": -g("velocities/q-rad_sec"),
            "r": -g("velocities/r-rad_sec"),
        }  # fmt: skip

    def _state(self) -> list[float]:
        o = self._out
        return [o[k] for k in self.state_names]

    @property
    def state(self) -> list[float]:
        """(x, y, z, vx, vy, vz, qw, qx, qy, qz, p, q, r), world frame / FLU body rates."""
        return self._state()

    def wrench(self) -> tuple[float, float, float, float]:
        """Body thrust [N] and torques [N m] of the held rotor speeds."""
        t, tx, ty, tz = self.mixer.wrench(self.omega)
        return float(t), float(tx), float(ty), float(tz)

    def outputs(self) -> dict[str, float]:
        return dict(self._out)


def _quat_matrix(q):
    from .rotation import quat_to_matrix

    return quat_to_matrix(q)


def _world_to_local_ned(lat: float, lon: float):
    """Rows: local north, east, down at (lat, lon) expressed in world axes (x north at the
    origin, y west, z up). ECEF -> world is (X, Y, Z) -> (Z, -Y, X)."""
    sl, cl = math.sin(lat), math.cos(lat)
    so, co = math.sin(lon), math.cos(lon)
    north = (-sl * co, -sl * so, cl)  # ECEF
    east = (-so, co, 0.0)
    down = (-cl * co, -cl * so, -sl)

    def to_world(v):
        return (v[2], -v[1], v[0])

    return (to_world(north), to_world(east), to_world(down))
