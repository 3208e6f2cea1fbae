"""µs per setReal + doStep + getReal of each FMU through fmpy, next to the bare model call and
the bare C step.

    .venv/bin/python benchmarks/fmu_step.py [--out build/fmus] [--steps 2000]

For each kind the same step is timed three times in this process: through the FMU, by the master's
own host (``cosim.fmi.FmuInstance.do_step``: the FMU's fmi2SetReal, fmi2DoStep and fmi2GetReal
through cffi function pointers -> the FMI layer -> the C model), by calling the model's Python API
directly (``model.step(dt, **inputs)`` + ``model.outputs()``; for the trajectory,
``columns_at(t)``: the cffi binding of the C core) and by calling the C step itself through
cffi with the inputs written into the C struct and the outputs read from it (the cost a native
FMU's doStep pays plus one cffi call: the ``gain`` row, a model without physics, is that
harness's own cost). The difference FMU - model is the FMI overhead; the ratio is printed too.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from cosim.fmi import FmuInstance  # noqa: E402
from cosim.fmi.catalogue import build_fmus  # noqa: E402
from cosim.models.bldc import BldcMotor, BldcParams  # noqa: E402
from cosim.models.controller import ControllerParams, GeometricController  # noqa: E402
from cosim.models.crane import Crane, CraneParams  # noqa: E402
from cosim.models.multirotor import MultirotorBody, x500  # noqa: E402
from cosim.trajectory.multiaxis import point_to_point  # noqa: E402


def cases():
    """kind -> (dt, inputs, outputs, bare-model callable factory)."""
    hover = x500().hover_omega()
    ctrl_inputs = dict.fromkeys(GeometricController.reference_names, 0.0)
    ctrl_inputs.update(dict.fromkeys(GeometricController.state_names, 0.0))
    ctrl_inputs.update(qw=1.0, z_ref=1.0)
    axes = ("x", "y", "z", "psi")
    traj_out = [p + a for a in axes for p in ("", "v", "a", "j", "s", "c", "p")]

    def bare_model(model, inputs, dt):
        def call():
            model.step(dt, **inputs)
            return model.outputs()

        return call

    def bare_trajectory(dt):
        ref = point_to_point([0, 0, 0, 0], [64.0, 0, 0, 0], axes=axes, period=1.0)
        clock = [0.0]

        def call():  # the scalar path the FMU takes (derivatives(t) is the array path)
            clock[0] += dt
            return ref.columns_at(clock[0])

        return call

    return {
        "trajectory": (1e-2, {}, traj_out, lambda: bare_trajectory(1e-2)),
        "bldc_motor": (
            1e-3,
            {"omega_ref": 600.0},
            ["omega", "current", "torque", "power", "energy"],
            lambda: bare_model(BldcMotor(BldcParams()), {"omega_ref": 600.0}, 1e-3),
        ),
        "multirotor_body": (
            1e-3,
            {f"omega_{i}": hover for i in range(1, 5)},
            list(MultirotorBody(x500()).output_names),
            lambda: bare_model(
                MultirotorBody(x500()), {f"omega_{i}": hover for i in range(1, 5)}, 1e-3
            ),
        ),
        "controller": (
            1e-3,
            ctrl_inputs,
            [f"omega_ref_{i}" for i in range(1, 5)],
            lambda: bare_model(GeometricController(ControllerParams(), x500()), ctrl_inputs, 1e-3),
        ),
        "crane": (
            1e-3,
            {"ax": 0.1, "ay": 0.05, "ar": 0.0},
            list(Crane.output_names[:13]),
            lambda: bare_model(Crane(CraneParams()), {"ax": 0.1, "ay": 0.05, "ar": 0.0}, 1e-3),
        ),
        # the floor: no Python model; its "model" is the C step through cffi
        "gain": (1e-3, {"u": 0.5}, ["y"], lambda: c_step_cases()["gain"]()),
    }


#: parameters of the FMUs timed: the trajectory plays the bare model's move (64 m along x at
#: P = 1 s, its point-to-point default; its mission, the start value, is the cube)
PARAMETERS = {"trajectory": {"mission": ""}}


def time_fmu(path, dt, inputs, outputs, steps, parameters=None) -> float:
    """µs per setReal + doStep + getReal through the master's own path (``FmuInstance.bind``
    and ``do_step``: one call each, value references resolved beforehand)."""
    with FmuInstance(path, "bench", parameters or {}, logging=False) as inst:
        inst.bind(list(inputs), outputs)
        values = [float(v) for v in inputs.values()]
        do_step = inst.do_step
        t = 0.0
        for _ in range(min(200, steps)):  # warm-up
            do_step(t, dt, values)
            t += dt
        start = time.perf_counter()
        for _ in range(steps):
            do_step(t, dt, values)
            t += dt
        return (time.perf_counter() - start) / steps * 1e6


def c_step_cases():
    """kind -> factory of a callable doing one raw C step (inputs in, step, outputs out)."""
    from cosim._native import ffi, lib

    hover = x500().hover_omega()

    def bldc():
        m = BldcMotor(BldcParams())
        c, u = m._m, m._m.u
        y = ffi.cast("double *", ffi.addressof(c, "y"))

        def call():
            u.omega_ref = 600.0
            lib.bldc_step(c, 1e-3)
            return ffi.unpack(y, 5)

        return call

    def body():
        b = MultirotorBody(x500())
        c, om = b._b, b._b.u.omega
        y = ffi.cast("double *", ffi.addressof(c, "y"))
        speeds = [hover] * 4

        def call():
            om[0:4] = speeds
            lib.mr_body_step(c, 1e-3)
            return ffi.unpack(y, 16)

        return call

    def controller():
        g = GeometricController(ControllerParams(), x500())
        c, u = g._c, g._c.u
        values = [0.0] * 31
        values[2], values[24] = 1.0, 1.0  # z_ref, qw

        def call():
            u[0:31] = values
            lib.ctrl_step(c, 1e-3)
            return ffi.unpack(c.y, 4)

        return call

    def crane():
        k = Crane(CraneParams())
        c, u = k._c, k._c.u
        y = ffi.cast("double *", ffi.addressof(c, "y"))

        def call():
            u.ax, u.ay, u.ar = 0.1, 0.05, 0.0
            lib.crane_step(c, 1e-3)
            return ffi.unpack(y, 13)

        return call

    def gain():  # no physics: the cost of this harness itself (one cffi call, one output)
        g = ffi.new("gain_model *")
        p = ffi.new("gain_params *")
        lib.gain_params_default(p)
        lib.gain_init(g, p)
        u, y = g.u, ffi.addressof(g, "y")

        def call():
            u.u = 0.5
            lib.gain_step(g, 1e-3)
            return ffi.unpack(ffi.cast("double *", y), 1)

        return call

    def trajectory():
        ref = point_to_point([0, 0, 0, 0], [64.0, 0, 0, 0], period=1.0)
        seg, cols = ref._seg, ffi.new("double[28]")
        clock = [0.0]

        def call():
            clock[0] += 1e-2
            lib.traj_segment_columns(seg, 4, clock[0], cols)
            return ffi.unpack(cols, 28)

        return call

    return {"trajectory": trajectory, "bldc_motor": bldc, "multirotor_body": body,
            "controller": controller, "crane": crane, "gain": gain}  # fmt: skip


def time_bare(call, steps) -> float:
    for _ in range(min(200, steps)):
        call()
    start = time.perf_counter()
    for _ in range(steps):
        call()
    return (time.perf_counter() - start) / steps * 1e6


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="build/fmus", help="FMU folder (built if stale)")
    parser.add_argument("--steps", type=int, default=2000, help="timed steps per case")
    parser.add_argument("--repeat", type=int, default=3, help="best of this many runs")
    args = parser.parse_args(argv)
    if args.steps < 1 or args.repeat < 1:
        parser.error("--steps and --repeat must be >= 1")
    paths = build_fmus(args.out)
    raw = c_step_cases()
    print(f"{'FMU':16s} {'in':>3s} {'out':>3s} {'FMU µs':>9s} {'model µs':>9s} {'C step µs':>9s} "
          f"{'overhead µs':>11s} {'ratio':>6s}")  # fmt: skip
    for kind, (dt, inputs, outputs, factory) in cases().items():
        fmu_us = min(time_fmu(paths[kind], dt, inputs, outputs, args.steps, PARAMETERS.get(kind))
                     for _ in range(args.repeat))  # fmt: skip
        bare_us = min(time_bare(factory(), args.steps) for _ in range(args.repeat))
        c_us = min(time_bare(raw[kind](), args.steps) for _ in range(args.repeat))
        ratio = fmu_us / bare_us if bare_us > 0 else math.inf
        print(f"{kind:16s} {len(inputs):3d} {len(outputs):3d} {fmu_us:9.1f} {bare_us:9.2f} "
              f"{c_us:9.2f} {fmu_us - bare_us:11.1f} {ratio:6.2f}")  # fmt: skip
    print(
        "model µs: the Python API (a cffi binding of the C core); C step µs: the C step alone "
        "through one cffi call, inputs and outputs through the C struct"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
