"""JSBSim backend of the multirotor body: invariants, analytic solutions, agreement with
MultirotorBody, the FMU against the model, and the cube mission flown closed loop."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("jsbsim", reason="the jsbsim package is not installed")
# jsbsim's get_Tec2b() returns a numpy.matrix (a PendingDeprecationWarning per call)
pytestmark = pytest.mark.filterwarnings("ignore:the matrix subclass:PendingDeprecationWarning")

from cosim.models.closed_loop import reference_inputs  # noqa: E402
from cosim.models.controller import GeometricController  # noqa: E402
from cosim.models.jsbsim_body import JsbsimBody, aircraft_xml  # noqa: E402
from cosim.models.multirotor import MultirotorBody, hexa_x500, x500  # noqa: E402
from cosim.trajectory import missions  # noqa: E402

ROTORS4 = ("omega_1", "omega_2", "omega_3", "omega_4")


def hover(af):
    return {f"omega_{i + 1}": af.hover_omega() for i in range(af.n_rotors)}


def test_interface_matches_multirotor_body():
    af = x500()
    j, m = JsbsimBody(af), MultirotorBody(af)
    assert j.input_names == m.input_names
    assert tuple(j.output_names) == tuple(m.output_names)
    assert set(j.outputs()) == set(m.outputs())
    for k, v in m.outputs().items():  # the same initial state
        assert j.outputs()[k] == pytest.approx(v, abs=1e-12), k
    with pytest.raises(ValueError, match="unknown input"):
        j.step(1e-3, omega_7=1.0)
    with pytest.raises(ValueError, match="dt must be"):
        j.step(0.0)
    with pytest.raises(ValueError, match="airframe must be an Airframe"):
        JsbsimBody("x500")


@pytest.mark.parametrize("af", [x500(), x500(z0=12.0, yaw0=1.0), hexa_x500()], ids=str)
def test_hover_is_still(af):
    """Mixer hover speeds hold the body still: drift below 1e-9 m over 5 s."""
    body = JsbsimBody(af)
    for _ in range(2500):
        body.step(2e-3, **hover(af))
    o = body.outputs()
    assert abs(o["x"] - af.x0) < 1e-9 and abs(o["y"] - af.y0) < 1e-9
    assert abs(o["z"] - af.z0) < 1e-9
    assert max(abs(o[k]) for k in ("vx", "vy", "vz", "p", "q", "r")) < 1e-9
    assert o["yaw"] == pytest.approx(af.yaw0, abs=1e-12)


def test_free_fall_is_parabolic():
    """Zero rotor speed: z(t) = z0 - g t²/2. The planet's g is exact at z0 and grows as
    (R / (R + Δz))² during the drop: after 1 s that adds g² t³ / (3 R) = 5.0e-6 m/s to the speed
    and g² t⁴ / (12 R) = 1.3e-6 m to the drop; bounds 1e-5 m/s and 3e-6 m. At x0 = 1 m the
    radial gravity leans by x0 / R: x moves by g x0 t² / (2 R) = 7.7e-7 m (bound 1e-6 m)."""
    af = x500(z0=3.0, x0=1.0)
    body = JsbsimBody(af)
    for k in range(1, 101):
        body.step(1e-2, **dict.fromkeys(ROTORS4, 0.0))
        t = k * 1e-2
        o = body.outputs()
        assert o["z"] == pytest.approx(af.z0 - 0.5 * af.gravity * t * t, abs=3e-6)
        assert o["vz"] == pytest.approx(-af.gravity * t, abs=1e-5)
    assert o["x"] == pytest.approx(1.0 - 7.7e-7, abs=1e-7) and abs(o["vx"]) < 2e-6


def test_reset_reproduces_bit_identically():
    af = x500(yaw0=0.4)
    body = JsbsimBody(af)
    w = af.hover_omega()
    seq = [{f"omega_{i + 1}": w * (1 + 0.03 * math.sin(0.2 * k + i)) for i in range(4)}
           for k in range(200)]  # fmt: skip
    runs = []
    for _ in range(2):
        body.reset()
        for u in seq:
            body.step(1e-3, **u)
        runs.append(body.outputs())
    assert runs[0] == runs[1]
    assert JsbsimBody(af).outputs() == JsbsimBody(af).outputs()


def _open_loop(body, af, steps, dt):
    w = af.hover_omega()
    for k in range(steps):
        t = k * dt
        u = {f"omega_{i + 1}": w * (1 + 0.05 * math.sin(2 * math.pi * 0.7 * (i + 2) * t + i))
             for i in range(af.n_rotors)}  # fmt: skip
        body.step(dt, **u)
    return body.outputs()


@pytest.mark.parametrize("substep, pos_tol", [(1e-3, 2e-3), (2.5e-4, 2e-4)])
def test_agrees_with_multirotor_body(substep, pos_tol):
    """Same open-loop rotor speeds (4 rotors, ±5 % sines, new values every 1 ms) for 1 s: the
    body reaches 0.18 rad roll and over 1 m/s. MultirotorBody (RK4) is exact to 1e-11 here; JSBSim
    restarts its Adams-Bashforth history at each new wrench (Euler, AB2, AB3) so it is second
    order in its frame: measured 1.0e-3 m at 1 ms frames, 6.4e-5 m at 0.25 ms (attitude
    3.6e-6 / 2.2e-7). Bounds: twice that."""
    af = x500(yaw0=0.3, max_substep=substep)
    ref = _open_loop(MultirotorBody(af), af, 1000, 1e-3)
    got = _open_loop(JsbsimBody(af), af, 1000, 1e-3)
    assert abs(ref["roll"]) > 0.15 and math.hypot(ref["vx"], ref["vy"]) > 1.0  # a manoeuvre
    assert max(abs(got[k] - ref[k]) for k in ("x", "y", "z")) < pos_tol
    assert max(abs(got[k] - ref[k]) for k in ("vx", "vy", "vz")) < 5 * pos_tol
    assert max(abs(got[k] - ref[k]) for k in ("qw", "qx", "qy", "qz")) < 10e-6 * substep / 1e-3
    assert max(abs(got[k] - ref[k]) for k in ("p", "q", "r")) < 40e-6 * substep / 1e-3


def test_constant_wrench_is_third_order():
    """A held, asymmetric wrench (no input changes): Adams-Bashforth 3 throughout; agreement
    with RK4 to 1e-5 m after 1 s (measured 1.4e-6 m)."""
    af = x500()
    u = {f"omega_{i + 1}": af.hover_omega() * (1 + 0.02 * (i + 1)) for i in range(4)}
    m, j = MultirotorBody(af), JsbsimBody(af)
    for _ in range(1000):
        m.step(1e-3, **u)
        j.step(1e-3, **u)
    ro, go = m.outputs(), j.outputs()
    assert max(abs(go[k] - ro[k]) for k in ("x", "y", "z")) < 1e-5


def test_drag_and_set_state():
    """Linear drag (JSBSim aerodynamics): a body thrown sideways in hover attitude decays as
    exp(-d t / m) along x; set_state restarts from the given state."""
    af = x500(drag=(0.4, 0.0, 0.0))
    assert '<axis name="X">' in aircraft_xml(af)
    body = JsbsimBody(af)
    body.set_state(vx=2.0)
    m = MultirotorBody(af)
    m.set_state(vx=2.0)
    for _ in range(500):
        body.step(2e-3, **hover(af))
        m.step(2e-3, **hover(af))
    want = 2.0 * math.exp(-0.4 / af.mass * 1.0)
    assert body.outputs()["vx"] == pytest.approx(want, rel=1e-6)
    assert body.outputs()["x"] == pytest.approx(m.outputs()["x"], abs=1e-6)
    with pytest.raises(ValueError, match="unknown state"):
        body.set_state(w=1.0)


# ------------------------------------------------------------------ FMU


@pytest.fixture(scope="module")
def jsbsim_fmu():
    from conftest import session_fmus

    return session_fmus(["jsbsim_body"])["jsbsim_body"]


def test_fmu_equals_model(jsbsim_fmu):
    from fmpy.validation import validate_fmu

    from cosim.fmi import FmuInstance

    assert validate_fmu(str(jsbsim_fmu)) == []
    af = x500(drag=(0.1, 0.0, 0.0), yaw0=0.2)
    params = {"drag[1]": 0.1, "yaw0": 0.2}
    model = JsbsimBody(af)
    w = af.hover_omega()
    with FmuInstance(jsbsim_fmu, "body", params) as fmu:
        names = list(model.output_names)
        assert fmu.get(names) == pytest.approx([model.outputs()[n] for n in names], abs=1e-12)
        for k in range(300):
            u = {f"omega_{i + 1}": w * (1 + 0.02 * math.sin(0.1 * k + i)) for i in range(4)}
            dt = 2e-3 if k % 3 else 1e-3  # also a change of JSBSim frame
            fmu.step(dt, u)
            model.step(dt, **u)
            got, ref = fmu.get(names), model.outputs()
            assert max(abs(g - ref[n]) for g, n in zip(got, names, strict=True)) <= 1e-12


# ------------------------------------------------------------------ closed loop


def _fly(body, af, trajectory, dt):
    ctl = GeometricController(None, af)
    n = int(round((trajectory.duration + 1.0) / dt))
    t = np.arange(n) * dt
    D = trajectory.derivatives(t)
    err = np.empty(n)
    for k in range(n):
        o = body.outputs()
        err[k] = math.dist((o["x"], o["y"], o["z"]), D[0, :3, k])
        ctl.step(dt, **reference_inputs(D[:, :, k]), **{s: o[s] for s in ctl.state_names})
        co = ctl.outputs()
        body.step(dt, **{f"omega_{i + 1}": co[f"omega_ref_{i + 1}"] for i in range(4)})
    return float(np.sqrt(np.mean(err**2))), float(err.max())


def test_cube_mission_closed_loop():
    """The paper's 64 m cube (34 s) flown by the geometric controller at 5 ms steps (ideal
    rotors) on both bodies. Measured RMS position error: JsbsimBody 1.5e-4 m, equal to
    MultirotorBody's to a few per cent (the bodies agree; the error is the controller's at
    this step). Bounds: 2e-3 m RMS, within 20 % of MultirotorBody's."""
    af = x500()
    traj = missions.cube_mission()
    rms_j, max_j = _fly(JsbsimBody(af), af, traj, 5e-3)
    rms_m, _ = _fly(MultirotorBody(af), af, traj, 5e-3)
    assert rms_j < 2e-3 and max_j < 1e-2
    assert abs(rms_j - rms_m) < 0.2 * rms_m
