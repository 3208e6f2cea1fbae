"""The C99 core (fmus/) and its Python binding: one source of parameter defaults, the binding's
agreement with independent formulations (numpy, CPython, exact rational arithmetic), the
evaluator's array path against its one-time path, and the C test driver under valgrind
memcheck (or ASan + UBSan)."""

from __future__ import annotations

import dataclasses
import math
import re
import shutil
import subprocess
from fractions import Fraction

import numpy as np
import pytest
from conftest import require, unavailable

from cosim import _csources
from cosim import _native as N
from cosim._native import ffi, lib
from cosim.models.bldc import BldcMotor, BldcParams, exp_rosenbrock_2x2, stationary_voltage
from cosim.models.controller import ControllerParams
from cosim.models.crane import CraneParams
from cosim.models.mixer import Mixer
from cosim.models.multirotor import LAYOUTS, Airframe, MultirotorBody, hexa_x500, x500
from cosim.trajectory import Limits, plan
from cosim.trajectory.baselines import BASELINES
from cosim.trajectory.missions import cube_mission
from cosim.trajectory.multiaxis import Concatenation, Hold, StraightLine, point_to_point


def dataclass_parameters(default, renames: dict[str, str] | None = None) -> list[tuple]:
    """The scalar FMU parameter names of a params dataclass with their values: a tuple field
    ``inertia`` becomes ``inertia[1]`` .. ``inertia[n]``; ``renames`` maps a field to the FMU
    name (``length`` -> ``length0``)."""
    renames = renames or {}
    out: list[tuple] = []
    for f in dataclasses.fields(default):
        value = getattr(default, f.name)
        name = renames.get(f.name, f.name)
        if isinstance(value, tuple | list):
            out += [(f"{name}[{i + 1}]", v) for i, v in enumerate(value)]
        else:
            out.append((name, value))
    return out


# ----------------------------------------------------------------------------- one place


def _parameters(variables_fn) -> dict:
    return {v["name"]: v["start"] for v in N.table(variables_fn) if v["causality"] == "parameter"}


@pytest.mark.parametrize(
    "default, variables, renames",
    [
        (BldcParams(), lib.bldc_variables, {}),
        (CraneParams(), lib.crane_variables, {"length": "length0"}),
        (ControllerParams(), lib.ctrl_params_variables, {}),
    ],
    ids=["bldc_motor", "crane", "controller"],
)
def test_dataclass_defaults_are_the_c_table(default, variables, renames):
    """Every field's default is the C variable table's start value, name for name."""
    ours = dict(dataclass_parameters(default, renames))
    table = _parameters(variables)
    assert ours.keys() == table.keys()
    for name, value in ours.items():
        assert value == table[name] and type(value) is type(table[name]), name


def test_airframe_defaults_are_the_c_table():
    table = _parameters(lib.mr_airframe_variables)
    af = x500()
    for name, value in dataclass_parameters(af):
        field, _, index = name.partition("[")
        if field in ("layout", "source", "spin", "rotor_angles_deg"):
            continue
        assert value == table[name], name
    assert table["layout"] == 0 and list(LAYOUTS)[0] == af.layout == "quad_x"
    # per-rotor slots: all 0 in the table = the layout's own angles and spins
    assert all(table[f"spin[{i}]"] == 0 for i in range(1, 7))
    assert af.rotor_angles_deg == LAYOUTS["quad_x"][0] and af.spin == LAYOUTS["quad_x"][1]
    assert af.arm_length == 0.174 * math.sqrt(2.0)  # the C literal is this double
    assert BldcParams().K_b == 60.0 / (2.0 * math.pi * 920.0)
    assert ControllerParams().max_tilt == math.radians(60.0)


def test_every_table_names_units_and_descriptions():
    for fn in (lib.bldc_variables, lib.mr_body_variables, lib.ctrl_variables, lib.crane_variables,
               lib.sensors_variables, lib.bridge_variables):  # fmt: skip
        rows = N.table(fn)
        names = [r["name"] for r in rows]
        assert len(names) == len(set(names))
        assert all(r["description"] for r in rows)
        # numbers carry a unit; a CHOICE (an FMI String) names its choices instead; a String
        # (the bridge's address) has none
        assert all(r["unit"] or (r["type"] == "Choice" and r["text"]) or r["type"] == "String"
                   for r in rows)  # fmt: skip
        kinds = {r["causality"] for r in rows}
        assert kinds == {"parameter", "input", "output"}


def test_validation_message_names_the_parameter_and_its_range():
    with pytest.raises(ValueError) as err:
        BldcParams(L_e=-1e-5)
    assert str(err.value) == "L_e must be a finite number > 0, got -1e-05"
    with pytest.raises(
        ValueError, match=re.escape(f"max_tilt must be in [0.001, {math.pi / 2 - 1e-3}], got 2.0")
    ):
        ControllerParams(max_tilt=2.0)
    with pytest.raises(ValueError, match="rank-deficient"):
        Airframe(rotor_angles_deg=(10.0, 10.0, 10.0, 10.0))


def test_build_digest_is_the_sources_digest():
    """The extension was built from the C sources in this tree (what cosim/fmus/build.py's hash
    covers through cosim/_core_digest.py)."""
    from cosim import _core_digest

    built = ffi.string(lib.cosim_core_digest()).decode()
    assert built == _core_digest.DIGEST
    if (_csources.FMUS / "common" / "cosim_model.h").is_file():
        assert built == _csources.digest()


# ----------------------------------------------------------------------------- CPython agreement


def test_hypot_is_cpythons_math_hypot():
    """The controller's tilt limit and the crane's swing use math.hypot's algorithm
    (correctly rounded; libm's hypot differs in about 0.5 % of cases)."""
    rng = np.random.default_rng(7)
    for scale in (1e-300, 1e-3, 1.0, 1e3, 1e300):
        a = (rng.standard_normal(100_000) * scale).tolist()
        b = (rng.standard_normal(100_000) * scale * rng.uniform(0, 3, 100_000)).tolist()
        assert all(lib.cosim_hypot(x, y) == math.hypot(x, y) for x, y in zip(a, b, strict=True))
    assert lib.cosim_hypot(0.0, 0.0) == 0.0 and math.isnan(lib.cosim_hypot(math.nan, 1.0))
    assert lib.cosim_hypot(math.inf, math.nan) == math.inf


@pytest.mark.parametrize("complex_eigenvalues", [False, True], ids=["real", "complex"])
def test_exp_rosenbrock_matches_the_matrix_function(complex_eigenvalues):
    """h φ₁(hA) f against the eigen-decomposition in numpy, both branches of the C kernel."""
    if complex_eigenvalues:
        a = np.array([[-2000.0, -2.0e5], [3.5e5, -45.0]])
    else:
        a = np.array([[-2000.0, -207.6], [351.9, -45.0]])
    f = np.array([3.0, -40.0])
    h = 1.25e-4
    lam, vec = np.linalg.eig(h * a)
    assert np.all(np.iscomplex(lam)) == complex_eigenvalues
    phi = vec @ np.diag(np.expm1(lam) / lam) @ np.linalg.inv(vec)
    expected = np.real(h * phi @ f)
    got = exp_rosenbrock_2x2(a[0, 0], a[0, 1], a[1, 0], a[1, 1], f[0], f[1], h)
    assert np.allclose(got, expected, rtol=1e-11, atol=0.0)


def test_bldc_holds_omega0_at_the_stationary_voltage():
    p = BldcParams(mode=1, omega0=640.0)
    motor = BldcMotor(p)
    for _ in range(50):
        motor.step(1e-3, omega_ref=p.omega0)
    assert motor.omega == pytest.approx(p.omega0, rel=1e-9)
    assert motor.voltage == pytest.approx(stationary_voltage(p, p.omega0), rel=1e-9)


# ----------------------------------------------------------------------------- mixer


def _exact_pinv(m: np.ndarray) -> np.ndarray:
    """Mᵀ(M Mᵀ)⁻¹ in exact rational arithmetic of the (exact) double entries."""
    n = m.shape[1]
    mf = [[Fraction(float(m[r, c])) for c in range(n)] for r in range(4)]
    g = [[sum(mf[r][k] * mf[c][k] for k in range(n)) for c in range(4)] for r in range(4)]
    a = [row[:] + [Fraction(int(i == j)) for j in range(4)] for i, row in enumerate(g)]
    for c in range(4):
        p = next(r for r in range(c, 4) if a[r][c] != 0)
        a[c], a[p] = a[p], a[c]
        a[c] = [v / a[c][c] for v in a[c]]
        for r in range(4):
            if r != c and a[r][c] != 0:
                f = a[r][c]
                a[r] = [x - f * y for x, y in zip(a[r], a[c], strict=True)]
    inv = [row[4:] for row in a]
    return np.array(
        [[float(sum(mf[k][i] * inv[k][j] for k in range(4))) for j in range(4)] for i in range(n)]
    )


@pytest.mark.parametrize("airframe", [x500(), hexa_x500()], ids=["quad", "hexa"])
def test_pseudo_inverse_is_exact_to_rounding(airframe):
    """The closed form Mᵀ(M Mᵀ)⁻¹ against exact arithmetic (≤ 1e-15 of each column's size)
    and against numpy's SVD pseudo-inverse (which itself is off by up to 1e-14 here)."""
    mixer = Mixer(airframe)
    exact = _exact_pinv(mixer.matrix)
    col = np.max(np.abs(exact), axis=0)
    assert np.max(np.abs(mixer.pinv - exact) / col) <= 1e-15
    assert np.allclose(mixer.pinv, np.linalg.pinv(mixer.matrix), rtol=0, atol=2e-14 * col.max())
    assert np.allclose(mixer.matrix @ mixer.pinv, np.eye(4), atol=1e-14)


@pytest.mark.parametrize("airframe", [x500(), hexa_x500()], ids=["quad", "hexa"])
def test_body_wrench_equals_the_mixer_matrix(airframe):
    body = MultirotorBody(airframe)
    rng = np.random.default_rng(3)
    for _ in range(20):
        omega = rng.uniform(-300.0, 1000.0, airframe.n_rotors)
        body.step(1e-6, **{f"omega_{i + 1}": float(w) for i, w in enumerate(omega)})
        expected = body.mixer.matrix @ (omega * np.abs(omega))
        assert np.allclose(body.wrench(), expected, rtol=1e-13, atol=1e-15)
        assert np.allclose(body.mixer.wrench(omega), expected, rtol=1e-13, atol=1e-15)


def test_body_rejects_non_finite_inputs_by_name():
    body = MultirotorBody(x500())
    with pytest.raises(ValueError, match="omega_2"):
        body.step(1e-3, omega_2=math.nan)
    with pytest.raises(ValueError, match="dt"):
        body.step(math.inf, omega_1=700.0)
    with pytest.raises(ValueError, match="omega_9"):
        body.step(1e-3, omega_9=700.0)
    state = body.state
    body.step(1e-3, omega_1=700.0)
    assert body.state != state


# ----------------------------------------------------------------------------- evaluator


def _times(duration: float) -> np.ndarray:
    """Before, across (dense, with every segment edge region) and after the motion."""
    return np.concatenate(
        [np.linspace(-0.5, duration + 0.5, 2001), [0.0, duration, duration * (1 - 1e-12)]]
    )


PROFILES = [
    plan(64.0, period=1.0),
    plan(-3.0, period=0.3),
    plan(2 * math.pi, period=1.0),
    plan(1.5, Limits(velocity=1.0, acceleration=2.0, jerk=10.0, pop=500.0)),
    plan(0.5, period=0.7, duration=15.0),
    plan(0.8, period=0.4, sine_at="crackle"),
    plan(-0.6, period=0.5, sine_at="snap"),
]
PROFILE_IDS = ["base_case", "negative", "yaw", "limits", "stretched", "crackle", "snap"]


@pytest.mark.parametrize("profile", PROFILES, ids=PROFILE_IDS)
def test_smooth_profile_evaluate_equals_derivatives(profile):
    t = _times(profile.duration)
    vector = profile.derivatives(t)
    scalar = np.array([profile.evaluate(float(x)) for x in t]).T
    scale = np.max(np.abs(vector), axis=1, keepdims=True)
    assert scale.min() > 0.0
    assert np.max(np.abs(scalar - vector) / scale) <= 1e-12
    assert profile.evaluate(-1.0) == (0.0,) * 7
    assert profile.evaluate(profile.duration + 1.0) == (profile.distance,) + (0.0,) * 6


@pytest.mark.parametrize("profile", PROFILES, ids=PROFILE_IDS)
def test_block_fast_path_matches_the_one_time_path(profile):
    """Dense sorted times take the blocked path (one libm sine per block, the others by the
    angle addition); shuffled, the same times take the one-time path: equal to a few ulp of
    each derivative's peak, and exactly at the end."""
    t = np.linspace(0.0, profile.duration, 400_001)
    fast = profile.derivatives(t)
    perm = np.random.default_rng(1).permutation(t.size)
    slow = np.empty_like(fast)
    slow[:, perm] = profile.derivatives(t[perm])
    scale = np.max(np.abs(slow), axis=1, keepdims=True)
    assert np.max(np.abs(fast - slow) / scale) <= 1e-14
    assert fast[0, -1] == profile.distance and np.all(fast[1:, -1] == 0.0)


def _as_columns(trajectory, t: np.ndarray) -> np.ndarray:
    d = trajectory.derivatives(t)
    return d.transpose(1, 0, 2).reshape(7 * len(trajectory.axes), -1).T


@pytest.mark.parametrize(
    "trajectory",
    [
        cube_mission(),
        point_to_point([1, 2, 3, 0], [-5, 2, 1, -2], period=0.5),
        Hold([1.0, -2.0, 3.0, 0.5], 2.0),
        StraightLine([0, 0, 0, 0], [1, 2, 0, 0], BASELINES["min_snap"](1.0, 3.0)),
        Concatenation(
            [
                point_to_point([0, 0], [1, 1], axes=("x", "y"), period=0.4),
                Hold([1, 1], 0.3, axes=("x", "y")),
                point_to_point([1, 1], [0, 2], axes=("x", "y"), period=0.2),
            ]
        ),
        Concatenation(
            [
                StraightLine([0, 0], [1, 2], BASELINES["min_jerk"](1.0, 2.0), axes=("x", "y")),
                point_to_point([1, 2], [0, 0], axes=("x", "y"), period=0.3),
            ]
        ),
    ],
    ids=["cube", "line", "hold", "baseline_profile", "concatenation_2d", "mixed_sequence"],
)
def test_columns_at_equals_derivatives(trajectory):
    t = _times(trajectory.duration)
    vector = _as_columns(trajectory, t)
    scalar = np.array([trajectory.columns_at(float(x)) for x in t])
    assert scalar.shape == vector.shape == (t.size, 7 * len(trajectory.axes))
    scale = np.maximum(np.max(np.abs(vector), axis=0), 1e-300)
    assert np.max(np.abs(scalar - vector) / scale) <= 1e-12
    assert all(type(v) is float for v in trajectory.columns_at(0.37 * trajectory.duration))


# ----------------------------------------------------------------------------- memory safety


def _driver(tmp_path, extra: list[str]) -> subprocess.CompletedProcess:
    fmus = _csources.FMUS
    exe = tmp_path / "test_models"
    sources = [str(fmus / "tests" / "test_models.c"), *(str(fmus / s) for s in _csources.SOURCES)]
    cmd = ["gcc", *_csources.CFLAGS, "-g", *extra, f"-I{fmus}", "-o", str(exe), *sources, "-lm"]
    subprocess.run(cmd, check=True, capture_output=True, text=True, timeout=300)
    return exe


def test_c_driver_is_clean_under_valgrind_or_sanitizers(tmp_path):
    """fmus/tests/test_models.c: every model, misuse and 1 s of the quad closed loop in C."""
    require("gcc", "builds the C test driver")
    if not (_csources.FMUS / "tests" / "test_models.c").is_file():
        pytest.skip("the C test driver is not in this installation (source checkout only)")
    if shutil.which("valgrind"):
        exe = _driver(tmp_path, [])
        run = subprocess.run(
            ["valgrind", "-q", "--error-exitcode=99", "--leak-check=full", str(exe)],
            capture_output=True, text=True, timeout=600,
        )  # fmt: skip
        tool = "valgrind memcheck"
    else:
        try:
            exe = _driver(tmp_path, ["-fsanitize=address,undefined", "-fno-sanitize-recover=all"])
        except subprocess.CalledProcessError as exc:
            unavailable(f"neither valgrind nor the sanitizer runtimes are available: {exc.stderr}")
        run = subprocess.run([str(exe)], capture_output=True, text=True, timeout=600)
        tool = "ASan + UBSan"
    assert run.returncode == 0, f"{tool}: {run.stdout}\n{run.stderr}"
    assert run.stdout.strip().endswith("0 failed"), run.stdout
    assert run.stderr.strip() == "", f"{tool} reported: {run.stderr}"


def test_binding_frees_nothing_by_hand():
    """Every C struct of a binding is owned by cffi (ffi.new): dropping the object frees it."""
    import gc
    import weakref

    motor = BldcMotor()
    ref = weakref.ref(motor)
    del motor
    gc.collect()
    assert ref() is None
    assert dataclasses.is_dataclass(BldcParams)
