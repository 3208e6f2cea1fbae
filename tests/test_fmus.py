"""The native FMUs: build, modelDescription hygiene, fmpy validation, equality with the models.

The FMUs are built once per session into a temporary folder. Every comparison runs the same
step sequence through the FMU (fmpy, FMI 2.0 CS) and through the model's Python binding; both
run the same C code compiled with the same flags, so they must agree bit for bit.
"""

from __future__ import annotations

import math
import zipfile

import numpy as np
import pytest
from conftest import session_fmus, unavailable
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from cosim.fmi import FmuError, FmuInitError, FmuInstance
from cosim.fmus.build import KINDS, ensure_built
from cosim.models.bldc import BldcMotor, BldcParams
from cosim.models.controller import ControllerParams, GeometricController
from cosim.models.crane import Crane, CraneParams
from cosim.models.multirotor import Aerodynamics, MultirotorBody, hexa_x500, x500

TOL = 0.0  # bit for bit


@pytest.fixture(scope="session")
def fmus():
    return session_fmus()


def close(a, b, tol=TOL):
    a, b = np.asarray(a, float), np.asarray(b, float)
    if tol == 0.0:
        return a.shape == b.shape and np.array_equal(a, b)
    return np.all(np.abs(a - b) <= tol * np.maximum(1.0, np.abs(b)))


# ------------------------------------------------------------------ build and description


def test_every_kind_built(fmus):
    assert set(fmus) == set(KINDS)
    for kind, path in fmus.items():
        assert path.name == f"{kind}.fmu" and path.stat().st_size > 0


@pytest.mark.parametrize("kind", list(KINDS))
def test_fmpy_validate_clean(fmus, kind):
    assert validate_fmu(str(fmus[kind])) == []


@pytest.mark.parametrize("kind", list(KINDS))
def test_every_variable_has_unit_and_description(fmus, kind):
    md = read_model_description(str(fmus[kind]))
    units = {u.name for u in md.unitDefinitions}
    assert md.coSimulation is not None and md.fmiVersion == "2.0"
    assert md.coSimulation.modelIdentifier == kind
    # px4_bridge's connection to PX4 cannot be rewound (tests/test_fmi_conformance.py)
    assert md.coSimulation.canGetAndSetFMUstate is (kind != "px4_bridge")
    names = [v.name for v in md.modelVariables]
    assert len(names) == len(set(names))
    for v in md.modelVariables:
        assert v.description, v.name
        if v.type == "Real" and not (kind == "table" and v.causality == "output"):
            assert v.unit in units, v.name  # (the table's columns carry the file's units)
        if v.causality in ("output", "local") and v.variability != "constant":
            # computed by the model's initialisation from the parameters (locals: the state
            # derivatives and event indicators of model exchange)
            assert v.initial == "calculated" and v.start is None, v.name
        else:
            assert v.start is not None, v.name
    outputs = [v for v in md.modelVariables if v.causality == "output"]
    assert [u.variable for u in md.outputs] == outputs


@pytest.mark.parametrize("kind", list(KINDS))
def test_native_layout_binary_and_sources(fmus, kind):
    """binaries/linux64/<id>.so exporting only fmi2* functions, sources/ with every file of
    <SourceFiles>, no Python inside."""
    import subprocess
    import zipfile

    md = read_model_description(str(fmus[kind]))
    with zipfile.ZipFile(fmus[kind]) as z:
        names = set(z.namelist())
    assert f"binaries/linux64/{kind}.so" in names
    assert not any(n.endswith(".py") or n.startswith("resources/") for n in names)
    sources = md.buildConfigurations[0].sourceFileSets[0].sourceFiles
    assert sources and all(f"sources/{f}" in names for f in sources)
    assert any(n.endswith(".h") for n in names)
    from cosim.fmi.cache import extracted

    folder = extracted(fmus[kind])
    nm = subprocess.run(["nm", "-D", "--defined-only", f"{folder}/binaries/linux64/{kind}.so"],
                        capture_output=True, text=True)  # fmt: skip
    if nm.returncode != 0:
        unavailable(f"nm (binutils) does not run: {nm.stderr.strip()}")
    exported = {line.split()[-1] for line in nm.stdout.splitlines() if line.strip()}
    assert exported and all(name.startswith("fmi2") for name in exported), exported
    assert {"fmi2Instantiate", "fmi2DoStep", "fmi2GetFMUstate"} <= exported


def test_interface_names(fmus):
    """Variable names promised in the interfaces."""

    def names(kind, causality):
        md = read_model_description(str(fmus[kind]))
        return {v.name for v in md.modelVariables if v.causality == causality}

    traj = names("trajectory", "output")
    for a in ("x", "y", "z", "psi"):
        assert {p + a for p in ("", "v", "a", "j", "s", "c", "p")} <= traj
    assert {"voltage", "omega_ref"} <= names("bldc_motor", "input")
    assert {"omega", "current", "torque", "power", "energy"} <= names("bldc_motor", "output")
    assert {"R_e", "L_e", "K_b", "K_tau", "J_M", "J_R", "gamma_M", "K_d", "mode"} <= names(
        "bldc_motor", "parameter"
    )
    body_out = set(MultirotorBody(x500()).output_names)
    assert body_out <= names("multirotor_body", "output")
    assert {f"omega_{i}" for i in range(1, 7)} <= names("multirotor_body", "input")
    ctrl = GeometricController(ControllerParams(), x500())
    assert set(ctrl.input_names) <= names("controller", "input")
    assert {f"omega_ref_{i}" for i in range(1, 7)} <= names("controller", "output")
    assert {"ax", "ay", "ar"} <= names("crane", "input")
    assert set(Crane.output_names) <= names("crane", "output")


def test_ensure_built_skips_fresh_and_rebuilds_stale(tmp_path):
    first = ensure_built(tmp_path, kinds=["bldc_motor"])["bldc_motor"]
    mtime = first.stat().st_mtime_ns
    assert ensure_built(tmp_path, kinds=["bldc_motor"])["bldc_motor"].stat().st_mtime_ns == mtime
    first.with_name(first.name + ".sha256").write_text("0" * 64 + "\n")  # sources "changed"
    again = ensure_built(tmp_path, kinds=["bldc_motor"])["bldc_motor"]
    assert again.stat().st_mtime_ns != mtime
    assert validate_fmu(str(again)) == []
    with pytest.raises(ValueError, match="FMU kind must be one of"):
        ensure_built(tmp_path, kinds=["rotor"])


def test_cli_build(tmp_path, capsys):
    from cosim.cli import main

    assert main(["fmus", "build", "--out", str(tmp_path), "crane"]) == 0
    out = capsys.readouterr().out
    assert f"crane: {tmp_path / 'crane.fmu'}" in out
    assert (tmp_path / "crane.fmu").is_file()
    assert main(["fmus", "build", "--out", str(tmp_path), "cranes"]) == 2
    assert main(["fmus", "build", "--out", str(tmp_path), "--fmi3", "crane"]) == 0
    fmi3 = tmp_path / "fmi3" / "crane.fmu"
    assert f"crane: {fmi3}" in capsys.readouterr().out
    with zipfile.ZipFile(fmi3) as z:
        assert 'fmiVersion="3.0"' in z.read("modelDescription.xml").decode()
    assert main(["fmus", "build", "--out", str(tmp_path), "--fmi3", "jsbsim_body"]) == 2
    assert "FMI 2.0 only" in capsys.readouterr().err


# ------------------------------------------------------------------ FMU == model


def run_against(fmu: FmuInstance, model, steps, output_keys: dict[str, str]):
    """Step FMU and model with the same (dt, inputs); return max |difference| per output."""
    worst = 0.0
    names = list(output_keys)
    for dt, inputs in steps:
        fmu.step(dt, inputs)
        model.step(dt, **inputs)
        got = fmu.get(names)
        ref = model.outputs()
        want = [ref[output_keys[n]] for n in names]
        assert close(got, want), (fmu.time, dict(zip(names, np.subtract(got, want), strict=True)))
        worst = max(worst, float(np.max(np.abs(np.subtract(got, want)))))
    return worst


BLDC_NAMES = ("omega", "current", "torque", "power", "energy", "applied_voltage", "omega_dot")
#: FMU output -> model output key
BLDC_OUT = {k: ("voltage" if k == "applied_voltage" else k) for k in BLDC_NAMES}


def bldc_steps(n=150, dt=1e-3):
    """Step changes of the references, uneven step sizes."""
    steps = []
    for k in range(n):
        h = dt * (1.0 if k % 7 else 0.5)
        steps.append((h, {"voltage": 6.0 + 4.0 * (k > 60), "omega_ref": 400.0 + 300.0 * (k > 80)}))
    return steps


@pytest.mark.parametrize("mode", [0, 1])
def test_bldc_fmu_equals_model(fmus, mode):
    params = {"mode": mode, "L_e": 4e-5, "R_e": 0.12}
    with FmuInstance(fmus["bldc_motor"], "m", params) as fmu:
        model = BldcMotor(BldcParams(mode=mode, L_e=4e-5, R_e=0.12))
        initial = model.outputs()
        assert close(fmu.get(list(BLDC_OUT)), [initial[v] for v in BLDC_OUT.values()])
        run_against(fmu, model, bldc_steps(), BLDC_OUT)
        assert fmu.get(["omega"])[0] > 100.0  # the motor really spun up


def test_four_motor_instances_with_different_parameters(fmus):
    variants = [
        {"R_e": 0.10, "L_e": 5e-5, "mode": 1},
        {"R_e": 0.20, "L_e": 8e-5, "mode": 1},
        {"R_e": 0.15, "J_R": 4e-5, "mode": 0},
        {"K_b": 0.012, "K_tau": 0.012, "mode": 0},
    ]
    fmu_list = [FmuInstance(fmus["bldc_motor"], f"motor_{i}", p) for i, p in enumerate(variants)]
    models = [BldcMotor(BldcParams(**p)) for p in variants]
    try:
        for dt, inputs in bldc_steps(100):
            for fmu, model in zip(fmu_list, models, strict=True):  # interleaved stepping
                fmu.step(dt, inputs)
                model.step(dt, **inputs)
        finals = []
        for fmu, model in zip(fmu_list, models, strict=True):
            got = fmu.get(list(BLDC_OUT))
            ref = model.outputs()
            assert close(got, [ref[v] for v in BLDC_OUT.values()])
            finals.append(got[0])
        assert len({round(w, 6) for w in finals}) == 4  # each instance has its own parameters
    finally:
        for fmu in fmu_list:
            fmu.close()


BODY_OUT = {k: k for k in MultirotorBody(x500()).output_names}


@pytest.mark.parametrize("layout", ["quad_x", "hexa_x"])
def test_multirotor_body_fmu_equals_model(fmus, layout):
    af = x500() if layout == "quad_x" else hexa_x500()
    n = af.n_rotors
    params = {"layout": layout, "mass": af.mass, "inertia[1]": af.inertia[0],
              "inertia[2]": af.inertia[1], "inertia[3]": af.inertia[2], "drag[1]": 0.1}  # fmt: skip
    model = MultirotorBody(af.with_(drag=(0.1, 0.0, 0.0)), aero=Aerodynamics())  # FMU's air
    w = af.hover_omega()
    steps = []
    for k in range(120):
        speeds = {f"omega_{i + 1}": w * (1.0 + 0.02 * math.sin(0.1 * k + i)) for i in range(n)}
        steps.append((2e-3, speeds))
    with FmuInstance(fmus["multirotor_body"], "body", params) as fmu:
        run_against(fmu, model, steps, BODY_OUT)
        # the unused channels of a quad are ignored
        if n == 4:
            before = fmu.get(["z"])
            fmu.step(2e-3, {"omega_5": 5000.0, "omega_6": 5000.0})
            model.step(2e-3)
            assert close(fmu.get(["z"]), [model.outputs()["z"]])
            assert before != fmu.get(["z"])  # it kept falling


def test_controller_fmu_equals_model(fmus):
    gains = {"k_x[1]": 10.0, "k_i[3]": 1.0, "max_tilt": 0.5}
    params = ControllerParams(k_x=(10.0, 18.0, 18.0), k_i=(0.0, 0.0, 1.0), max_tilt=0.5)
    model = GeometricController(params, x500())
    out = {f"omega_ref_{i}": f"omega_ref_{i}" for i in range(1, 5)}
    out.update({k: k for k in ("thrust", "torque_x", "torque_y", "torque_z", "saturated")})
    steps = []
    for k in range(100):
        t = k * 5e-3
        steps.append((5e-3, {
            "x_ref": math.sin(t), "vx_ref": math.cos(t), "ax_ref": -math.sin(t),
            "jx_ref": -math.cos(t), "sx_ref": math.sin(t), "psi_ref": 0.2 * t, "vpsi_ref": 0.2,
            "x": 0.9 * math.sin(t), "z": -0.05, "vx": 0.8, "qw": math.cos(0.02),
            "qz": math.sin(0.02), "p": 0.1, "r": -0.05,
        }))  # fmt: skip
    with FmuInstance(fmus["controller"], "ctrl", gains) as fmu:
        run_against(fmu, model, steps, out)
        assert fmu.get(["omega_ref_5", "omega_ref_6"]) == [0.0, 0.0]  # quad: channels 5, 6 idle


@pytest.mark.parametrize("mode", [0, 1])
def test_crane_fmu_equals_model(fmus, mode):
    model = Crane(CraneParams(mode=mode, length=0.6, alpha0=0.05))
    keys = {k: k for k in Crane.output_names}
    steps = []
    for k in range(150):
        t = k * 2e-3
        if mode == 0:
            steps.append((2e-3, {"ax": math.sin(3 * t), "ay": 0.5 * math.cos(2 * t), "ar": 0.0}))
        else:
            steps.append((2e-3, {"fx": 5.0 * math.sin(3 * t), "fy": 2.0, "ar": 0.1}))
    with FmuInstance(fmus["crane"], "crane", {"mode": mode, "length0": 0.6, "alpha0": 0.05}) as f:
        run_against(f, model, steps, keys)
        assert f.get(["length"])[0] == pytest.approx(model.outputs()["length"], abs=0)


TRAJ_AXES = ("x", "y", "z", "psi")
TRAJ_OUT = [p + a for a in TRAJ_AXES for p in ("", "v", "a", "j", "s", "c", "p")]


def run_trajectory(fmu, trajectory, dt, n, delay=0.0):
    """The FMU's outputs are ``trajectory.columns_at`` (the planner's one-time evaluation) at
    the end of each step, bit for bit; axes the trajectory does not move stay 0."""
    for _ in range(n):
        fmu.step(dt)  # the FMU reports the outputs at the end of the step
        cols = dict(zip(trajectory.column_names(), trajectory.columns_at(fmu.time - delay),
                        strict=True))  # fmt: skip
        want = [cols.get(name, 0.0) for name in TRAJ_OUT]
        assert close(fmu.get(TRAJ_OUT), want), fmu.time


def test_trajectory_fmu_point_to_point_default_is_the_papers_base_case(fmus):
    from cosim.trajectory import plan

    base = plan(64.0, period=1.0)
    with FmuInstance(fmus["trajectory"], "traj", {"mission": ""}) as fmu:
        assert fmu.get(["motion_end"])[0] == 16.0
        for _ in range(170):
            fmu.step(0.1)
            got = fmu.get(["x", "vx", "ax", "jx", "sx", "cx", "px"])
            assert close(got, base.evaluate(fmu.time))
            assert fmu.get(["y", "vz", "psi"]) == [0.0, 0.0, 0.0]
        assert fmu.get(["x", "vx"]) == [64.0, 0.0]
    peaks = base.peaks()  # the paper's Figure 2 numbers
    assert (peaks["velocity"], peaks["acceleration"], peaks["jerk"]) == (8.0, 2.0, 1.0)


P2P = {"mission": "", "start_x": 1.0, "distance_x": 3.0, "distance_y": -2.0, "distance_psi": 1.0,
       "velocity_limit_x": 1.5, "acceleration_limit_y": 2.0, "pop_limit_psi": 500.0,
       "path_jerk_limit": 4.0, "period": 0.3, "delay": 0.5}  # fmt: skip


def test_trajectory_fmu_point_to_point_equals_planner(fmus):
    """The FMU plans the fixed-period move in C: the planner's move, bit for bit."""
    from cosim.trajectory import Limits
    from cosim.trajectory.multiaxis import point_to_point

    ref = point_to_point(
        [1.0, 0.0, 0.0, 0.0],
        [4.0, -2.0, 0.0, 1.0],
        axes=TRAJ_AXES,
        limits={
            "x": Limits(velocity=1.5),
            "y": Limits(acceleration=2.0),
            "z": Limits(),
            "psi": Limits(pop=500.0),
        },  # fmt: skip
        path_limits=Limits(jerk=4.0),
        period=0.3,
    )
    with FmuInstance(fmus["trajectory"], "p2p", P2P) as fmu:
        assert fmu.get(["motion_end"])[0] == 0.5 + ref.duration
        run_trajectory(fmu, ref, 0.05, int((ref.duration + 1.0) / 0.05), delay=0.5)
        assert fmu.get(["x", "y", "psi"]) == pytest.approx([4.0, -2.0, 1.0], abs=1e-12)


def test_trajectory_fmu_cube_mission(fmus):
    from cosim.trajectory.missions import MISSIONS

    ref = MISSIONS["cube"](scale=0.1)
    with FmuInstance(fmus["trajectory"], "cube", {"mission": "cube", "mission_scale": 0.1}) as f:
        run_trajectory(f, ref, 0.25, int(35.0 / 0.25))
        assert f.get(["motion_end"])[0] == ref.duration == 34.0


def _plans():
    """Trajectories only the Python planner makes, as the FMU gets them: plan texts."""
    from cosim.trajectory import Limits, plan
    from cosim.trajectory.multiaxis import Concatenation, Hold, StraightLine
    from cosim.trajectory.planfile import move_from_parameters
    from cosim.trajectory.shaping import ShapedProfile, zvd

    lim = Limits(velocity=0.8, acceleration=1.5, jerk=6.0)
    reduced = plan(1.2, lim, period=0.2, sine_at="snap")  # the paper's crane variant
    zvd_shaped = ShapedProfile(plan(0.7, lim, period=0.1), zvd(3.0, 0.05))
    point = [0.0, 0.0, 1.0, 0.0]
    return {
        "settling time, delay": move_from_parameters(
            {**{k: v for k, v in P2P.items() if k not in ("delay", "mission")}, "period": 0.0,
             "settling_time": 0.05}
        ),  # fmt: skip
        "target duration": move_from_parameters(
            {"distance_z": 2.0, "velocity_limit_z": 1.0, "period": 0.25, "duration": 6.0}
        ),  # fmt: skip
        "two suppressed frequencies": move_from_parameters(
            {
                "distance_x": 1.0,
                "velocity_limit_x": 0.5,
                "acceleration_limit_x": 1.0,
                "period": 0.2,
                "suppress": [3.1, 7.3],
            }
        ),  # fmt: skip
        "reduced family and ZVD": Concatenation(
            [
                Hold(point, 0.3),
                StraightLine(point, [1.2, 0.0, 1.0, 0.0], reduced),
                StraightLine([1.2, 0.0, 1.0, 0.0], [1.2, 0.7, 1.0, 0.5], zvd_shaped),
            ]
        ),  # fmt: skip
    }


@pytest.mark.parametrize("name", list(_plans()))
def test_trajectory_fmu_plays_a_plan_bit_for_bit(fmus, name, tmp_path):
    """What the FMU cannot plan in C comes as a plan (text or file): the same bits."""
    from cosim.trajectory.planfile import plan_text, write_plan

    ref = _plans()[name]
    text = plan_text(ref)
    delay = 0.5 if "delay" in name else 0.0
    with FmuInstance(fmus["trajectory"], "plan", {"plan": text, "delay": delay}) as fmu:
        assert fmu.get(["motion_end"])[0] == delay + ref.duration
        run_trajectory(fmu, ref, 0.01, int((ref.duration + delay + 0.2) / 0.01), delay=delay)
    path = tmp_path / "move.plan"
    write_plan(path, ref)
    with FmuInstance(fmus["trajectory"], "file", {"plan": str(path)}) as fmu:
        run_trajectory(fmu, ref, 0.05, int((ref.duration + 0.2) / 0.05))


def test_crane_smooth_plan_is_what_cosim_plan_writes(tmp_path):
    """The plan shipped in crane_smooth.toml regenerates byte for byte from its command."""
    import shlex
    import tomllib

    from cosim.cli import main
    from cosim.spec import shipped_scenarios

    path = shipped_scenarios()["crane_smooth"]
    shipped = tomllib.loads(path.read_text())["components"]["trajectory"]["parameters"]["plan"]
    command = shipped.splitlines()[1].removeprefix("# ")
    assert command.startswith("cosim plan --move")
    out = tmp_path / "crane_smooth.plan"
    assert main([*shlex.split(command)[1:], "--plan-out", str(out)]) == 0
    assert out.read_bytes() == shipped.encode()
    assert " shaper 0.5 0 0.5 " in shipped  # the ZV shaper at sqrt(g/L) is in the plan


@pytest.mark.parametrize(
    "text, message",
    [
        ("cosim-plan 1\naxes x q\nhold duration 1 at 0 0\n", "axis 'q' is not one of"),
        ("cosim-plan 1\naxes x\nsequence 3\nhold duration 1 at 0\n", "only 1 segments"),
        (
            "cosim-plan 1\naxes x\nline start 0 end 1 distance 64 period 1 gain 1 widths 1 2 4 8 "
            "wobble\n",
            "plan line 3: unexpected 'wobble'",
        ),
        (
            "cosim-plan 1\naxes x\nline start 0 end 1 distance 64 period 1 gain 1 "
            "widths 0.5 2 4 8\n",
            "plan line 3: widths[0] must be >= period + the earlier widths",
        ),
        ("cosim-plan 1\naxes x\nhold duration 1 at zero\n", "at must be a finite number"),
        (
            "cosim-plan 1\naxes x\nline start 0 end 1 distance 1 period 1 gain -1 widths 1 2\n",
            "gain must be a finite number > 0",
        ),
        ("cosim-plan 1\naxes x\n", "no segment after the axes"),
    ],
)
def test_bad_plan_fails_initialization_with_one_line(fmus, text, message):
    with pytest.raises(FmuInitError) as info:
        FmuInstance(fmus["trajectory"], "bad_plan", {"plan": text})
    assert message in str(info.value)
    assert "\n" not in [m for _, _, m in info.value.log if message in m][0]


def test_plan_format_is_a_constant_of_the_fmu(fmus):
    from cosim.trajectory.planfile import PLAN_FORMAT

    with FmuInstance(fmus["trajectory"], "v") as fmu:
        assert fmu.fmu.getInteger([fmu.vr("plan_format")]) == [PLAN_FORMAT]


def test_cli_plan_out_rejects_what_no_plan_holds(tmp_path, capsys):
    from cosim.cli import main

    with pytest.raises(SystemExit):
        main(["plan", "--distance", "1", "--duration", "2", "--profile", "min_jerk",
              "--plan-out", str(tmp_path / "x.plan")])  # fmt: skip
    assert "only members of the smooth family" in capsys.readouterr().err


@pytest.mark.parametrize("kind", ["bldc_motor", "trajectory"])
def test_fmu_state_get_and_set_replays_exactly(fmus, kind):
    """fmi2GetFMUstate / fmi2SetFMUstate: stepping on from a restored state repeats the
    outputs bit for bit (the trajectory re-plans into fresh storage)."""
    params = {"mode": 0} if kind == "bldc_motor" else {"mission": "cube", "mission_scale": 0.2}
    inputs = {"voltage": 7.0} if kind == "bldc_motor" else None
    with FmuInstance(fmus[kind], "state", params) as fmu:
        names = fmu.names("output")
        names = [n for n in names if fmu.variables[n].type == "Real"]
        for _ in range(20):
            fmu.step(0.01, inputs)
        state = fmu.fmu.getFMUstate()
        t0 = fmu.time
        first = []
        for _ in range(30):
            fmu.step(0.01, inputs)
            first.append(fmu.get(names))
        fmu.fmu.setFMUstate(state)
        fmu.time = t0
        again = []
        for _ in range(30):
            fmu.step(0.01, inputs)
            again.append(fmu.get(names))
        fmu.fmu.freeFMUstate(state)
        assert first == again and first[0] != first[-1]


# ------------------------------------------------------------------ one process, all kinds


def test_all_five_kinds_in_one_process_closed_loop(fmus):
    """trajectory -> controller -> 4 motors (ESC) -> body -> controller, FMUs vs models."""
    from cosim.trajectory.multiaxis import point_to_point

    dt, n = 2e-3, 150
    af = x500()
    hover = af.hover_omega()
    traj_p = {"mission": "", "distance_x": 0.0, "distance_z": 0.5, "period": 0.1}
    motor_p = {"omega0": hover}
    traj = FmuInstance(fmus["trajectory"], "traj", traj_p)
    ctrl = FmuInstance(fmus["controller"], "ctrl")
    motors = [FmuInstance(fmus["bldc_motor"], f"motor_{i}", motor_p) for i in range(4)]
    body = FmuInstance(fmus["multirotor_body"], "body")
    crane = FmuInstance(fmus["crane"], "crane")
    all_fmus = [traj, ctrl, *motors, body, crane]
    ref_traj = point_to_point([0, 0, 0, 0], [0, 0, 0.5, 0], axes=TRAJ_AXES, period=0.1)
    m_ctrl = GeometricController(ControllerParams(), af)
    m_motors = [BldcMotor(BldcParams(omega0=hover)) for _ in range(4)]
    m_body = MultirotorBody(af, aero=Aerodynamics())  # the FMU's default air
    m_crane = Crane(CraneParams())
    state_names = list(GeometricController.state_names)
    ref_names = list(GeometricController.reference_names)

    def reference(values):
        return {r: values[r[: -len("_ref")]] for r in ref_names}

    try:
        # initial exchange: outputs at t = 0
        f_ref = traj.get_dict([r[:-4] for r in ref_names])
        f_state = body.get_dict(state_names)
        d0 = dict(zip(ref_traj.column_names(), ref_traj.columns_at(0.0), strict=True))
        for _ in range(n):
            # FMUs (Jacobi: every input from the previous communication point)
            ctrl.step(dt, {**reference(f_ref), **f_state})
            w_ref = ctrl.get([f"omega_ref_{i}" for i in range(1, 5)])
            for i, m in enumerate(motors):
                m.step(dt, {"omega_ref": w_ref[i]})
            w = [m.get(["omega"])[0] for m in motors]
            body.step(dt, {f"omega_{i + 1}": w[i] for i in range(4)})
            traj.step(dt)
            crane.step(dt, {"ax": 0.2, "ay": 0.0, "ar": 0.0})
            f_ref = traj.get_dict([r[:-4] for r in ref_names])
            f_state = body.get_dict(state_names)
            # the same loop with the models
            cols = {f"{p}{a}": d0[p + a] for p in ("", "v", "a", "j", "s") for a in TRAJ_AXES}
            m_ctrl.step(dt, **reference(cols), **{s: m_body.outputs()[s] for s in state_names})
            mw_ref = [m_ctrl.outputs()[f"omega_ref_{i}"] for i in range(1, 5)]
            for i, m in enumerate(m_motors):
                m.step(dt, omega_ref=mw_ref[i])
            m_body.step(dt, **{f"omega_{i + 1}": m.outputs()["omega"] for i, m in
                               enumerate(m_motors)})  # fmt: skip
            m_crane.step(dt, ax=0.2, ay=0.0, ar=0.0)
            d0 = dict(zip(ref_traj.column_names(), ref_traj.columns_at(traj.time), strict=True))
            assert close(w_ref, mw_ref) and close(w, [m.outputs()["omega"] for m in m_motors])
            assert close(list(f_state.values()), [m_body.outputs()[s] for s in state_names])
        assert close(crane.get(["x_rail"]), [m_crane.outputs()["x_rail"]])
        z, z_ref = f_state["z"], f_ref["z"]
        assert z_ref > 0.005 and abs(z - z_ref) < 0.2 * z_ref  # it climbs along the reference
    finally:
        for f in all_fmus:
            f.close()


# ------------------------------------------------------------------ simulate_fmu


SIMULATE = {
    "trajectory": ({"mission": "", "distance_x": 2.0, "period": 0.25}, 5.0, "x", 2.0),
    "bldc_motor": ({"mode": 0, "voltage": 8.0}, 0.5, "omega", None),
    # free fall in a vacuum (no body drag; the rotors stand still: no rotor drag)
    "multirotor_body": ({"omega_1": 0.0, "omega_2": 0.0, "omega_3": 0.0, "omega_4": 0.0,
                         "drag_area[3]": 0.0}, 0.5, "z", -0.5 * 9.81 * 0.25),
    "controller": ({"z_ref": 1.0}, 0.1, "thrust", None),
    "crane": ({"length0": 1.0, "alpha0": 0.1}, 2.0, "alpha", None),
    "gain": ({"k": 2.5, "offset": -0.5, "u": 3.0}, 0.1, "y", 2.5 * 3.0 - 0.5),
    # the CSV text itself (a file parameter with a newline): a ramp, linear
    "table": ({"file": "time,u\n0,0\n1,2\n"}, 0.5, "y1", 1.0),
    # perfect sensors at rest, level: the accelerometer reads -g on FRD z
    "sensors": ({"sfz": 9.80665, "perfect": True}, 0.5, "acc_z", -9.80665),
    # no PX4 (a free port): disarmed, no rotor speed
    "px4_bridge": ({"port": 0}, 0.05, "omega_ref_1", 0.0),
    # a mean wind of 3 m/s towards +y, no gust, no turbulence
    "wind": ({"mean_speed": 3.0, "mean_heading": 90.0}, 0.5, "wind_y", 3.0),
}  # fmt: skip


@pytest.mark.parametrize("kind", list(KINDS))
def test_simulate_fmu_with_start_values(fmus, kind):
    start, stop, signal, expected = SIMULATE[kind]
    result = simulate_fmu(str(fmus[kind]), start_values=start, stop_time=stop, output=[signal])
    assert result["time"][-1] == pytest.approx(stop)
    final = float(result[signal][-1])
    assert math.isfinite(final)
    if expected is not None:
        assert final == pytest.approx(expected, rel=1e-6, abs=1e-9)
    if kind == "bldc_motor":
        from cosim.models.bldc import stationary_omega

        assert final == pytest.approx(stationary_omega(BldcParams(), 8.0), rel=1e-3)
    if kind == "controller":
        assert final > x500().mass * x500().gravity  # climbing to z_ref = 1 m needs thrust
    if kind == "crane":  # the trolley held still: a 1 m pendulum released at 0.1 rad
        from scipy.special import ellipk

        t, alpha = result["time"], result["alpha"]
        assert alpha.max() == pytest.approx(0.1, rel=1e-3)
        assert alpha.min() == pytest.approx(-0.1, rel=1e-3)  # energy kept
        # two successive zero crossings are half a period apart; the period of the nonlinear
        # pendulum is 4 √(L/g) K(sin²(θ0/2))
        i = np.flatnonzero(np.sign(alpha[1:]) != np.sign(alpha[:-1]))
        crossings = [t[j] - alpha[j] * (t[j + 1] - t[j]) / (alpha[j + 1] - alpha[j]) for j in i]
        period = 4 * math.sqrt(1.0 / 9.81) * ellipk(math.sin(0.05) ** 2)
        assert 2 * (crossings[1] - crossings[0]) == pytest.approx(period, rel=1e-4)


# ------------------------------------------------------------------ errors


@pytest.mark.parametrize(
    "kind, params, message",
    [
        ("bldc_motor", {"L_e": -1e-5}, "L_e must be a finite number > 0, got -1e-05"),
        ("bldc_motor", {"R_e": math.nan}, "R_e must be a finite number > 0, got nan"),
        ("bldc_motor", {"mode": 3}, "mode must be 0 or 1"),
        ("multirotor_body", {"layout": "octo"}, "layout must be one of quad_x,hexa_x"),
        ("multirotor_body", {"mass": -2.0}, "mass must be a finite number > 0, got -2.0"),
        ("controller", {"max_tilt": 3.0}, "max_tilt must be in"),
        ("crane", {"length0": 0.01}, "length must be >= length_min"),
        ("gain", {"k": math.nan}, "k must be a finite number, got nan"),
        ("trajectory", {"mission": "dodecahedron"}, "mission must be one of cube"),
        ("trajectory", {"mission": "", "velocity_limit_x": 1.0, "period": 0.0},
         "period must be a finite"),
        ("trajectory", {"mission": "", "velocity_limit_x": -1.0},
         "velocity_limit_x must be a finite number >= 0"),
        ("trajectory", {"distance_x": 2.0},
         "distance_x belongs to the point-to-point move, which plays with mission = \"\""),
        ("trajectory", {"delay": math.inf}, "delay must be a finite number >= 0 s, got inf"),
        ("trajectory", {"plan": "cosim-plan 2\naxes x\n"}, "format version 2 is not supported"),
        ("trajectory", {"plan": "/no/such/plan.txt"}, "no file '/no/such/plan.txt'"),
    ],
)
def test_bad_parameter_fails_initialization_with_the_models_message(fmus, kind, params, message):
    for attempt in range(3):  # repeated: a failed instance must not corrupt the process
        with pytest.raises(FmuInitError) as info:
            FmuInstance(fmus[kind], f"bad_{attempt}", params)
        assert message in str(info.value)
        errors = [(s, c, m) for s, c, m in info.value.log if message in m]
        # the host logs (fmi2Status as an int, category, message): 3 is fmi2Error
        assert errors and all(s == 3 and c == "logStatusError" for s, c, _ in errors)
    # errors are logged with logging off too (only the debug events are not)
    without_log = FmuInstance.__new__(FmuInstance)
    with pytest.raises(FmuInitError):
        without_log.__init__(fmus[kind], "bad_quiet", params, logging=False)
    assert [m for _, _, m in without_log.log if message in m]
    with FmuInstance(fmus[kind], "good") as fmu:  # the FMU still works in this process
        fmu.step(1e-3)
        reals = [n for n in fmu.names("output") if fmu.variables[n].type == "Real"]
        assert all(math.isfinite(v) for v in fmu.get(reals))


def test_non_finite_input_is_refused_with_a_message(fmus):
    """A NaN input fails fmi2SetReal (nothing is written), with the input's name."""
    fmu = FmuInstance(fmus["bldc_motor"], "nan")
    try:
        with pytest.raises(FmuError):
            fmu.step(1e-3, {"omega_ref": math.nan})
        assert any("input omega_ref must be a finite number, got nan" in m for _, _, m in fmu.log)
    finally:
        fmu.close()
    with FmuInstance(fmus["bldc_motor"], "after") as ok:
        ok.step(1e-3, {"omega_ref": 100.0})
        assert ok.get(["omega"])[0] > 0.0


SUBPROCESS_CHECK = """
import sys
sys.modules["cosim"] = None  # as if this Python did not have the project installed
sys.modules["fmus"] = None
from fmpy import simulate_fmu
r = simulate_fmu(sys.argv[1], start_values={"mode": 0, "voltage": 5.0}, stop_time=0.05)
print("omega", r["omega"][-1])
"""


def test_fmu_runs_from_any_folder_without_the_project(fmus, tmp_path):
    """No Python inside the FMU: it runs in an interpreter that cannot import the project."""
    import subprocess
    import sys

    proc = subprocess.run(
        [sys.executable, "-c", SUBPROCESS_CHECK, str(fmus["bldc_motor"])],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    omega = float(proc.stdout.split("omega", 1)[1].split()[0])
    from cosim.models.bldc import stationary_omega

    assert omega > 100.0
    assert omega < stationary_omega(BldcParams(), 5.0)  # still spinning up after 50 ms
