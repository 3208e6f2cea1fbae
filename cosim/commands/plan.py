"""`cosim plan`: plan one profile (smooth, a classical baseline, shaped) or a named mission."""

from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np

from cosim.trajectory import DERIVATIVE_NAMES, Limits, Profile, plan

LIMIT_OPTIONS = ("velocity", "acceleration", "jerk", "snap", "crackle", "pop")


def register(subparsers, name: str) -> None:
    p = subparsers.add_parser(
        name,
        help="plan a rest-to-rest profile or a mission and print/write it",
        description="Plan a smooth (sinusoidal-pop) rest-to-rest profile within the given "
        "limits, a classical baseline, or a named mission.",
    )
    p.add_argument("--distance", type=float, help="signed displacement (m or rad)")
    p.add_argument(
        "--from",
        dest="from_state",
        metavar="P,V,A,J,S,C",
        help="plan from this state (position, velocity .. crackle, optionally pop) to --to "
        "(docs/planner.md, 'Planning from any state')",
    )
    p.add_argument("--to", metavar="P,V", help="the target position and velocity of --from")
    for limit in LIMIT_OPTIONS:
        p.add_argument(f"--{limit}", type=float, metavar=limit[0].upper(), help=f"{limit} limit")
    group = p.add_mutually_exclusive_group()
    group.add_argument("--period", type=float, help="pop period P (s)")
    group.add_argument(
        "--settling-time", type=float, help="actuator settling time T_s (s): P = best n·T_s"
    )
    group.add_argument(
        "--motor-settling",
        choices=("eq11", "mechanical"),
        help="P = best multiple of the default motor's settling time at the x500's hover speed: "
        "eq11 = the paper's eq. (11), mechanical = the rotor-speed time constant",
    )
    p.add_argument("--duration", type=float, help="target duration (s)")
    p.add_argument(
        "--sine-at",
        choices=("pop", "crackle", "snap"),
        default="pop",
        help="the sinusoidal derivative: pop (default, continuous to pop, for multirotors), "
        "crackle, or snap (continuous to snap: cranes, manipulators)",
    )
    p.add_argument(
        "--suppress-frequency",
        type=float,
        nargs="+",
        action="extend",
        default=[],
        metavar="W",
        help="angular frequency (rad/s) to leave without residual vibration (repeatable)",
    )
    p.add_argument(
        "--profile",
        default="smooth",
        help="smooth (default) or a baseline: min_jerk, min_snap, min_crackle, bang_bang, "
        "min_acceleration, min_torque, vmax (baselines take --distance and --duration)",
    )
    p.add_argument("--shaper", choices=("zv", "zvd"), help="input shaper applied to the profile")
    p.add_argument("--shaper-frequency", type=float, metavar="W", help="shaper ω (rad/s)")
    p.add_argument("--shaper-damping", type=float, default=0.0, metavar="Z", help="shaper ζ")
    p.add_argument(
        "--mission",
        help="a named mission (e.g. cube) or a waypoint file (.csv/.toml), planned as the "
        "flight stack plans it (mode, corridor, limits, period, yaw); its largest distance from "
        "the waypoints' polyline is reported",
    )
    p.add_argument("--scale", type=float, default=1.0, help="mission scale factor (default 1)")
    p.add_argument(
        "--move",
        nargs="+",
        metavar="KEY=VALUE",
        help="a point-to-point move of x, y, z, psi given by the trajectory FMU's parameter "
        "names (distance_x=0.5 velocity_limit_x=0.3 period=0.25 ...; limits 0 = none, "
        "period 0 = free) plus settling_time, duration and suppress=W[,W...] (rad/s)",
    )
    p.add_argument("--waypoints", metavar="FILE", help="a .csv/.toml waypoint file (as --mission)")
    p.add_argument(
        "--plan-out",
        metavar="FILE",
        help="write the plan for the trajectory FMU's `plan` parameter (format 1; docs/fmus.md)",
    )
    p.add_argument(
        "--plan-axis",
        default="x",
        metavar="AXIS",
        help="with --distance: the axis the profile moves in the plan (default x)",
    )
    p.add_argument("--json", action="store_true", help="print the plan as one JSON object")
    p.add_argument("--csv", metavar="FILE", help="write the sampled profile as CSV")
    p.add_argument("--dt", type=float, default=0.001, help="CSV sampling step (s), default 1 ms")
    p.add_argument("--plot", metavar="FILE", help="draw the derivatives stacked (PNG)")
    p.set_defaults(func=run, parser=p)


def run(args: argparse.Namespace) -> int:
    parser: argparse.ArgumentParser = args.parser
    if not (math.isfinite(args.dt) and args.dt > 0):
        parser.error(f"argument --dt: must be a finite number > 0, got {args.dt!r}")
    if args.from_state is not None or args.to is not None:
        return _run_from(args)
    chosen = [o for o in ("mission", "move", "waypoints") if getattr(args, o)]
    if len(chosen) > 1 or (chosen and args.distance is not None):
        given = [f"--{o}" for o in chosen] + ["--distance"] * (args.distance is not None)
        parser.error(f"give one of --distance, --mission, --move, --waypoints, got {given}")
    if args.mission or args.move or args.waypoints:
        return _run_mission(args)
    if args.distance is None:
        parser.error(
            "the following arguments are required: --distance (or --mission, --move, --waypoints)"
        )
    profile = build_profile(args)
    if args.plan_out:
        _write_plan(args, profile, axis=args.plan_axis)
    if args.json:
        print(json.dumps(describe(profile, args.profile)))
    elif not args.csv and not args.plot and not args.plan_out:
        print(_text(describe(profile, args.profile)))
    if args.csv:
        t, d = profile.sample(args.dt)
        header = "t," + ",".join(DERIVATIVE_NAMES)
        np.savetxt(
            args.csv,
            np.column_stack([t, d.T]),
            delimiter=",",
            header=header,
            comments="",
            fmt="%.15g",
        )
    if args.plot:
        plot_profile(profile, args.plot, title=_title(args))
    _say_written(args, f"profile {args.profile}", profile.duration, len(DERIVATIVE_NAMES))
    return 0


def _numbers(parser, flag: str, text: str, lo: int, hi: int, what: str) -> list[float]:
    """``text`` as lo..hi comma-separated finite numbers, or the parser's one-line error."""
    try:
        values = [float(x) for x in text.split(",")]
    except ValueError:
        values = []
    if not lo <= len(values) <= hi or not all(math.isfinite(v) for v in values):
        parser.error(f"argument {flag}: expected {what} (finite numbers), got {text!r}")
    return values


def _run_from(args: argparse.Namespace) -> int:
    """`cosim plan --from P,V,A,J,S,C --to P,V`: plan_from, written as `cosim plan` writes."""
    from cosim.trajectory import State, plan_from

    parser: argparse.ArgumentParser = args.parser
    if args.from_state is None or args.to is None:
        parser.error("--from and --to go together (a start state and a target)")
    others = [f"--{o}" for o in ("distance", "mission", "move", "waypoints")
              if getattr(args, o) is not None]  # fmt: skip
    others += ["--profile"] * (args.profile != "smooth") + ["--shaper"] * bool(args.shaper)
    others += ["--suppress-frequency"] * bool(args.suppress_frequency)
    others += ["--sine-at"] * (args.sine_at != "pop") + ["--plan-out"] * bool(args.plan_out)
    if others:
        parser.error(f"--from/--to take no {', '.join(others)}")
    start = _numbers(parser, "--from", args.from_state, 1, 7, "P,V,A,J,S,C[,POP]")
    target = _numbers(parser, "--to", args.to, 1, 2, "P,V")
    limits = Limits(**{k: getattr(args, k) for k in LIMIT_OPTIONS})
    settling = args.settling_time
    if args.motor_settling:
        settling = motor_settling_time(args.motor_settling)
    try:
        profile = plan_from(State(*start), State(*target), limits, period=args.period,
                            settling_time=settling, duration=args.duration)  # fmt: skip
    except ValueError as exc:
        parser.error(str(exc))
    info = {
        "profile": "plan_from",
        "start": dict(zip(DERIVATIVE_NAMES, profile.start.as_tuple(), strict=True)),
        "target": {"position": profile.target.position, "velocity": profile.target.velocity},
        "distance": profile.distance,
        "duration": profile.duration,
        "period": profile.period,
        "brake_duration": profile.brake_duration,
        "cruise_velocity": profile.cruise_velocity,
        "peaks": profile.peaks(),
    }
    if args.json:
        print(json.dumps(info))
    elif not args.csv and not args.plot:
        print(
            "\n".join([
                "profile   plan_from",
                "start     " + ", ".join(f"{v:.9g}" for v in profile.start.as_tuple()),
                f"target    {profile.target.position:.12g} at {profile.target.velocity:.9g}",
                f"duration  {profile.duration:.12g} s (brake {profile.brake_duration:.9g} s)",
                f"period P  {profile.period:.12g} s",
                f"cruise    {profile.cruise_velocity:.9g}",
                "peaks     " + ", ".join(f"{k} {v:.9g}" for k, v in info["peaks"].items()),
            ])
        )  # fmt: skip
    if args.csv:
        t, d = profile.sample(args.dt)
        np.savetxt(args.csv, np.column_stack([t, d.T]), delimiter=",",
                   header="t," + ",".join(DERIVATIVE_NAMES), comments="", fmt="%.15g")  # fmt: skip
    if args.plot:
        plot_profile(profile, args.plot, title=f"plan from {args.from_state} to {args.to}")
    _say_written(args, "profile plan_from", profile.duration, len(DERIVATIVE_NAMES))
    return 0


def _say_written(args: argparse.Namespace, what: str, duration: float, columns: int) -> None:
    """One line per file written (on stderr when stdout carries the JSON object)."""
    out = sys.stderr if args.json else sys.stdout
    if args.csv:
        from cosim.trajectory.profile import sample_times

        rows = sample_times(duration, args.dt).size
        print(
            f"wrote {args.csv}: {what}, {rows} rows (every {args.dt:g} s over "
            f"{duration:.6g} s) x {columns + 1} columns (t and {columns} derivatives)",
            file=out,
        )
    if args.plot:
        print(f"wrote {args.plot}: {what}, plot of the derivatives (PNG)", file=out)
    if args.plan_out:
        print(f"wrote {args.plan_out}: {what}, plan for the trajectory FMU", file=out)


def build_profile(args: argparse.Namespace) -> Profile:
    parser: argparse.ArgumentParser = args.parser
    if args.profile == "smooth":
        limits = Limits(**{k: getattr(args, k) for k in LIMIT_OPTIONS})
        settling = args.settling_time
        if args.motor_settling:
            settling = motor_settling_time(args.motor_settling)
        profile = plan(
            args.distance,
            limits,
            period=args.period,
            settling_time=settling,
            duration=args.duration,
            suppress=args.suppress_frequency,
            sine_at=args.sine_at,
        )
    else:
        from cosim.trajectory.baselines import BASELINES

        if args.profile not in BASELINES:
            names = ", ".join(["smooth", *BASELINES])
            parser.error(f"argument --profile: unknown profile {args.profile!r} (one of {names})")
        if args.duration is None:
            parser.error(f"--profile {args.profile} needs --distance and --duration")
        extra = [f"--{k}" for k in LIMIT_OPTIONS if getattr(args, k) is not None]
        extra += ["--period"] * (args.period is not None)
        extra += ["--settling-time"] * (args.settling_time is not None)
        extra += ["--motor-settling"] * (args.motor_settling is not None)
        extra += ["--suppress-frequency"] * bool(args.suppress_frequency)
        extra += ["--sine-at"] * (args.sine_at != "pop")
        if extra:
            parser.error(f"--profile {args.profile} takes no {', '.join(extra)}")
        profile = BASELINES[args.profile](args.distance, args.duration)
    if args.shaper:
        from cosim.trajectory.shaping import ShapedProfile, zv, zvd

        if args.shaper_frequency is None:
            parser.error("--shaper needs --shaper-frequency W (rad/s)")
        make = {"zv": zv, "zvd": zvd}[args.shaper]
        profile = ShapedProfile(profile, make(args.shaper_frequency, args.shaper_damping))
    return profile


def motor_settling_time(kind: str) -> float:
    """Settling time (s) of the default BLDC motor + propeller at the x500's hover speed."""
    from cosim.models.bldc import BldcParams, mechanical_time_constant, settling_time
    from cosim.models.multirotor import x500

    motor, omega = BldcParams(), x500().hover_omega()
    if kind == "eq11":
        return settling_time(motor, omega)
    return mechanical_time_constant(motor, omega)


def describe(profile: Profile, name: str = "smooth") -> dict:
    """The plan as a JSON-ready dict: duration, period, gain, widths, peaks."""
    base = profile
    shapers = []
    while hasattr(base, "shaper") and hasattr(base, "base"):
        shapers.append(base.shaper)
        base = base.base
    out = {
        "profile": name,
        "distance": profile.distance,
        "duration": profile.duration,
        "period": getattr(base, "period", None),
        "gain": getattr(base, "gain", None),
        "widths": list(base.widths) if hasattr(base, "widths") else None,
        "peaks": profile.peaks(),
    }
    if shapers:
        out["shapers"] = [
            {"amplitudes": list(map(float, s.amplitudes)), "times": list(map(float, s.times))}
            for s in reversed(shapers)
        ]
    return out


def _text(info: dict) -> str:
    lines = [
        f"profile   {info['profile']}",
        f"distance  {info['distance']:.12g}",
        f"duration  {info['duration']:.12g} s",
    ]
    if info["period"] is not None:
        lines.append(f"period P  {info['period']:.12g} s")
        lines.append(f"gain G    {info['gain']:.12g}")
        lines.append("widths    " + ", ".join(f"{w:.9g}" for w in info["widths"]) + " s")
    for shaper in info.get("shapers", []):
        lines.append(f"shaper    impulses {shaper['amplitudes']} at {shaper['times']} s")
    lines.append("peaks     " + ", ".join(f"{k} {v:.9g}" for k, v in info["peaks"].items()))
    return "\n".join(lines)


def _title(args: argparse.Namespace) -> str:
    if args.mission:
        return f"mission {args.mission}"
    if args.move or args.waypoints:
        return "move" if args.move else f"waypoints {args.waypoints}"
    return f"{args.profile} profile, distance {args.distance:g}"


#: the units of the seven derivatives of a position in metres (DERIVATIVE_NAMES' order)
DERIVATIVE_UNITS = ("m", "m/s", "m/s²", "m/s³", "m/s⁴", "m/s⁵", "m/s⁶")


def _laid_out(fig):
    """``fig`` on an Agg canvas, laid out: what is saved (and what tests/test_plots.py
    checks)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    fig.tight_layout()
    return fig


def _save(fig, path: str) -> None:
    fig.savefig(path, dpi=110)


def profile_figure(profile: Profile, title: str = ""):
    """The seven components stacked (the paper's Figure 2), each axis its quantity and unit
    (a rotation's profile: read rad for m)."""
    from matplotlib.figure import Figure

    t = np.linspace(0.0, profile.duration, 4001)
    d = profile.derivatives(t)
    fig = Figure(figsize=(8, 11))
    axes = fig.subplots(7, 1, sharex=True)
    for k, ax in enumerate(axes):
        ax.plot(t, d[k], lw=1.2)
        ax.set_ylabel(f"{DERIVATIVE_NAMES[k]}\n[{DERIVATIVE_UNITS[k]}]", fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    if title:
        axes[0].set_title(title)
    return _laid_out(fig)


def plot_profile(profile: Profile, path: str, title: str = "") -> None:
    """:func:`profile_figure` as a PNG at ``path``."""
    _save(profile_figure(profile, title), path)


def _write_plan(args: argparse.Namespace, trajectory, **kwargs) -> None:
    from cosim.trajectory.planfile import write_plan

    try:
        write_plan(args.plan_out, trajectory, comment=_plan_comment(args), **kwargs)
    except ValueError as exc:
        args.parser.error(f"argument --plan-out: {exc}")
    except OSError as exc:
        args.parser.error(f"argument --plan-out: cannot write {args.plan_out!r} ({exc})")


def _plan_comment(args: argparse.Namespace) -> str:
    """The command that made the plan (written into it)."""
    words = ["cosim plan"]
    for name in ("distance", "mission", "scale", "waypoints"):
        value = getattr(args, name)
        if value is not None and not (name == "scale" and not args.mission):
            words.append(f"--{name} {value}")
    if args.move:
        words.append("--move " + " ".join(args.move))
    return " ".join(words)


def _parse_move(args: argparse.Namespace) -> dict:
    values: dict = {}
    for item in args.move:
        key, sep, text = item.partition("=")
        if not sep:
            args.parser.error(f"argument --move: expected KEY=VALUE, got {item!r}")
        try:
            numbers = [float(v) for v in text.split(",")]
        except ValueError:
            args.parser.error(f"argument --move: {key} must be a number, got {text!r}")
        values[key] = numbers if key == "suppress" else numbers[0]
        if key != "suppress" and len(numbers) != 1:
            args.parser.error(f"argument --move: {key} takes one number, got {text!r}")
    return values


def _is_file(spec: str | None) -> bool:
    return bool(spec) and spec.lower().endswith((".csv", ".toml"))


def _mission(args: argparse.Namespace):
    """The trajectory of --mission, --move or --waypoints, and the waypoint plan of a file
    (``cosim.trajectory.missions.WaypointPlan``, else None)."""
    from cosim.trajectory.missions import MISSIONS, read_waypoints
    from cosim.trajectory.planfile import move_from_parameters

    parser: argparse.ArgumentParser = args.parser
    file = args.waypoints or (args.mission if _is_file(args.mission) else None)
    flag = "--waypoints" if args.waypoints else "--mission"
    try:
        if args.move:
            return move_from_parameters(_parse_move(args)), None
        if file:
            if args.scale != 1.0:
                parser.error(f"argument --scale: applies to named missions, not to {file}")
            waypoints = read_waypoints(file)
            return waypoints.trajectory, waypoints
    except ValueError as exc:
        parser.error(f"argument {'--move' if args.move else flag}: {exc}")
    if args.mission not in MISSIONS:
        parser.error(
            f"argument --mission: unknown mission {args.mission!r} (one of {', '.join(MISSIONS)}"
            ", or a waypoint file .csv/.toml)"
        )
    if not (math.isfinite(args.scale) and args.scale > 0):
        parser.error(f"argument --scale: must be a finite number > 0, got {args.scale!r}")
    return MISSIONS[args.mission](scale=args.scale), None


def _waypoint_info(waypoints) -> dict:
    """What a waypoint file asked for and how it was planned (JSON-ready)."""
    traj = waypoints.trajectory
    info = {
        "mode": waypoints.mode,
        "frame": waypoints.frame,
        "yaw": waypoints.yaw,
        "corridor": waypoints.corridor if math.isfinite(waypoints.corridor) else "inf",
        "max_deviation": waypoints.max_deviation(),
        "periods": list(waypoints.periods),
        "period": waypoints.period_line(),
        "limits": waypoints.limit_lines(),
        "warnings": list(waypoints.warnings),
    }
    stop = getattr(traj, "stop_duration", None)
    if stop is not None:
        info["stop_duration"] = stop
    return info


def _run_mission(args: argparse.Namespace) -> int:
    mission, waypoints = _mission(args)
    if args.plan_out:
        _write_plan(args, mission)
    t, d = mission.sample(args.dt)
    # d: (7, n_axes, n) -> columns axis-major: x, vx, ..., px, y, ...
    columns = mission.column_names()
    table = np.transpose(d, (1, 0, 2)).reshape(-1, t.size).T
    name = args.mission or ("move" if args.move else args.waypoints)
    info = {
        "mission": name,
        "duration": mission.duration,
        "axes": list(mission.axes),
        "columns": ["t", *columns],
    }
    if waypoints is not None:
        info.update(_waypoint_info(waypoints))
        for line in waypoints.warnings:
            print(f"cosim plan: warning: {line}", file=sys.stderr)
    if args.json or not (args.csv or args.plot or args.plan_out):
        print(json.dumps(info))
    elif waypoints is not None:
        corridor = info["corridor"]
        corridor = f"{corridor:g} m" if isinstance(corridor, float) else "unbounded"
        extra = ""
        if "stop_duration" in info:
            extra = f"; {info['duration']:.4g} s against {info['stop_duration']:.4g} s stopping"
        print(
            f"{name}: mode {waypoints.mode}, {info['duration']:.6g} s; largest distance from "
            f"the waypoints' polyline {info['max_deviation']:.3g} m (corridor {corridor}){extra}"
        )
    if args.csv:
        np.savetxt(
            args.csv,
            np.column_stack([t, table]),
            delimiter=",",
            header=",".join(["t", *columns]),
            comments="",
            fmt="%.15g",
        )
    if args.plot:
        _plot_mission(mission, args.plot, _title(args))
    _say_written(args, f"mission {name}", mission.duration, len(columns))
    return 0


def mission_figure(mission, title: str = ""):
    """A mission's seven derivatives stacked, one line per axis; each axis its quantity and
    unit (x, y, z in m; a heading psi in rad)."""
    from matplotlib.figure import Figure

    t = np.linspace(0.0, mission.duration, 4001)
    d = mission.derivatives(t)
    fig = Figure(figsize=(8, 11))
    axes = fig.subplots(7, 1, sharex=True)
    angles = [a for a in mission.axes if a == "psi"]
    for k, ax in enumerate(axes):
        for a, axis in enumerate(mission.axes):
            ax.plot(t, d[k, a], lw=1.1, label=axis)
        unit = DERIVATIVE_UNITS[k]
        if angles:
            unit += "; psi " + unit.replace("m", "rad", 1)
        ax.set_ylabel(f"{DERIVATIVE_NAMES[k]}\n[{unit}]", fontsize=8)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, ncol=len(mission.axes))
    if title:
        axes[0].set_title(title)
    axes[-1].set_xlabel("time [s]")
    return _laid_out(fig)


def _plot_mission(mission, path: str, title: str) -> None:
    _save(mission_figure(mission, title), path)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(1)
