"""`flightstack hil`: PX4 SITL flies the co-simulated vehicle (docs/hil.md).

Brought up in this order, all in one run folder ``--out``:

1. the co-simulation ``cosim run px4_cube`` (a child process: its own interpreter, so the
   flight's setpoint loop never waits for it), with the bridge's port and pace and the sensor
   setting passed as ``--set``; its results go to ``<out>/cosim/`` (log ``cosim.log``);
2. PX4 SITL with its MAVLink-simulator quad-X airframe (PX4 1.15: ``PX4_SYS_AUTOSTART=10016``,
   ``PX4_SIM_MODEL=none_iris``), niced, in a fresh working folder; it connects to the bridge,
   which steps it in lockstep; console and flight logs in ``<out>/px4/``;
3. once PX4 is ready for takeoff, the x500's geometry and thrust model
   (:mod:`flightstack.px4.params`) set over MAVLink on PX4's GCS link;
4. ``flightstack offboard`` (in this process) with the arguments after ``--``, its record in
   ``<out>/flight/``;
5. when the flight has ended: the co-simulation is stopped (SIGINT: it writes its results and
   exits), then PX4; every child is reaped (SIGTERM, SIGKILL after timeouts);
6. ``hil.json``: what was brought up and how it ended. The report on top
   (:mod:`flightstack.report.hil`: ``<out>/summary.md``, ``hil.json``'s metrics and plots) and
   the series of sensor settings are the command's (:mod:`flightstack.commands.hil`).

``--isolate`` runs all of it in new network and mount namespaces (only loopback, a private
/tmp: PX4's instance lock and ports cannot meet another PX4 on the machine), as
``flightstack sitl --isolate`` does. The sensor setting is one of
:data:`flightstack.px4.sensors.SENSOR_SETTINGS`.
``--distributed RUN_ID`` runs only the co-simulation's master; its nodes are started elsewhere
(compose's ``hil`` profile).

``--scenario-events FILE`` (docs/hil.md, "Wind and motor faults under PX4") runs the
co-simulation on ``<out>/scenario.toml`` instead: the PX4 scenario with FILE's wind (a ``wind``
component wired to the body) and events, and each motor's thrust efficiency wired to the body
(:func:`events_scenario`); while it flies, PX4's GCS link is recorded
(:mod:`flightstack.px4.hil_status`, ``<out>/px4_status.jsonl``). Without it nothing changes:
the same scenario, the same command, the same co-simulation inputs.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import pathlib
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass

from flightstack.exitcodes import EXIT_FLIGHT, EXIT_INTERRUPTED, EXIT_OK
from flightstack.px4.sensors import SENSOR_SETTINGS

#: PX4 1.15's MAVLink-simulator quad-X (Generic Iris, 10016_none_iris): PX4 connects to TCP 4560
HIL_ENV = {"PX4_SYS_AUTOSTART": "10016", "PX4_SIM_MODEL": "none_iris"}
SCENARIO = "px4_cube"
#: the TCP port PX4 1.15 (instance 0) connects to
PX4_PORT = 4560
#: s of co-simulated time allowed before the first run (PX4's start, the estimator, takeoff)
#: and after the last (landing)
BEFORE_FLIGHT = 180.0
AFTER_FLIGHT = 120.0
#: s per run besides the trajectory, prestream and hold (mode switches, margins)
PER_RUN = 10.0
#: what PX4 said on its GCS link during a flight with scenario events
#: (:mod:`flightstack.px4.hil_status`), in the run folder
STATUS_FILE = "px4_status.jsonl"


def stop_time(flight) -> float:
    """Co-simulated seconds long enough for ``flight`` (parsed offboard arguments): the runs'
    durations plus allowances; the co-simulation is stopped when the flight ends anyway."""
    from cosim.trajectory.missions import MISSIONS
    from flightstack.mission.missions import load_mission

    n_runs = len(flight.runs) if flight.runs else len(flight.setpoints) * len(flight.reference)
    try:
        scale = 1.0 if flight.scale == "fit" else float(flight.scale)
        if flight.mission in MISSIONS or pathlib.Path(flight.mission).is_file():
            duration = load_mission(flight.mission, scale).duration
        else:
            duration = 60.0
    except (ValueError, OSError):
        duration = 60.0  # the flight itself will say what is wrong
    per_run = duration + flight.hold + flight.prestream + PER_RUN
    return float(math.ceil(BEFORE_FLIGHT + n_runs * per_run + AFTER_FLIGHT))


def _say(text: str) -> None:
    print(f"flightstack hil: {text}", flush=True)


#: the keys of a ``--scenario-events`` file: its events (as a scenario's ``[[events]]``) and
#: the wind (the wind FMU's parameters, fmus/wind/wind.c)
EVENTS_FILE_KEYS = ("events", "wind")


@dataclass(frozen=True)
class ScenarioEvents:
    """What ``--scenario-events`` adds to the co-simulation: the wind FMU's parameters (None:
    no wind) and the events (``cosim.spec.events.Event``), from ``source``."""

    source: str
    wind: dict | None
    events: tuple

    def describe(self) -> list[dict]:
        out = []
        for e in self.events:
            when = f"t = {e.at:g} s" if e.at is not None else f"when {e.when}"
            out.append({"event": e.label, "when": when, "what": e.describe()})
        return out


def scenario_events(args, sim_time: float) -> ScenarioEvents | None:
    """``args.scenario_events`` read for the PX4 scenario ``args.scenario`` and a run of
    ``sim_time`` s, its times moved by ``args.events_offset`` s; None without it."""
    from cosim.spec.scenario import load_scenario

    source = getattr(args, "scenario_events", None)
    if not source:
        return None
    names = {c.name for c in load_scenario(args.scenario).components}
    extra = read_scenario_events(source, names, math.inf)
    return shifted(extra, float(getattr(args, "events_offset", 0.0) or 0.0), sim_time)


def shifted(extra: ScenarioEvents, offset: float, stop: float) -> ScenarioEvents:
    """``extra`` with every event's ``at`` and the wind's gust start moved by ``offset`` s (the
    co-simulated time at which the flight's part of the run begins), each checked against the
    run's ``stop`` [s]."""
    from dataclasses import replace

    events = []
    for e in extra.events:
        if e.at is not None:
            e = replace(e, at=e.at + offset)
            if not (0.0 <= e.at <= stop):
                raise ValueError(f"--scenario-events {extra.source}: {e.label} at t = {e.at:g} s "
                                 f"(with --events-offset {offset:g}) is outside the "
                                 f"co-simulation's 0 .. {stop:g} s")  # fmt: skip
        events.append(e)
    wind = extra.wind
    if wind is not None and offset and "gust_start" in wind:
        wind = {**wind, "gust_start": float(wind["gust_start"]) + offset}
    return ScenarioEvents(extra.source, wind, tuple(events))


def read_scenario_events(source: str, components: set[str], stop: float) -> ScenarioEvents:
    """The wind and events of ``source``: a TOML file with ``[[events]]`` (as in a scenario:
    ``at`` / ``when``, ``set`` / ``override`` / ``duration`` / ``stop``; docs/cosim.md) and
    an optional ``[wind]`` table (the wind FMU's parameters), or a scenario (a shipped name
    such as ``quad_cube_motor_fault``, or a scenario file: its ``wind`` component's
    parameters and its events). ``components``: the names the events may use (the PX4
    scenario's, plus ``wind`` when there is wind); ``stop``: the co-simulated run's length
    [s]. ValueError (one line, ``file:line`` where the file says it) for what cannot be."""
    from cosim.spec.events import parse_events
    from cosim.spec.scenario import _Reader, load_scenario, shipped_scenarios

    path = pathlib.Path(source)
    if source in shipped_scenarios() or (path.is_file() and _is_scenario(path)):
        sc = load_scenario(source)
        winds = [c for c in sc.components if c.kind == "wind"]
        wind = dict(winds[0].parameters) if winds else None
        events = sc.events
        names = components | ({"wind"} if wind is not None else set())
        for e in events:
            used = {c for c, _ in (*e.set, *e.override)} | ({e.when.component} if e.when else set())
            missing = sorted(used - names)
            if missing:
                raise ValueError(f"--scenario-events {source}: {e.label} names "
                                 f"{', '.join(missing)}, which the PX4 scenario does not have "
                                 f"(it has {', '.join(sorted(names))})")  # fmt: skip
            if e.at is not None and e.at > stop:
                raise ValueError(f"--scenario-events {source}: {e.label} at t = {e.at:g} s is "
                                 f"after the co-simulation's end ({stop:g} s)")  # fmt: skip
    else:
        if not path.is_file():
            raise ValueError(f"--scenario-events: no such file or shipped scenario: {source}")
        text = path.read_text(encoding="utf-8")
        r = _Reader(text, path)
        r.only_keys(r.data, (), EVENTS_FILE_KEYS, "")
        wind = r.data.get("wind")
        if wind is not None and not isinstance(wind, dict):
            raise r.err(("wind",), "wind must be a table of the wind FMU's parameters")
        names = components | ({"wind"} if wind is not None else set())
        events = parse_events(r, names, 0.0, stop)
    if not events and wind is None:
        raise ValueError(f"--scenario-events {source}: neither [[events]] nor a wind")
    return ScenarioEvents(str(source), wind, tuple(events))


def _is_scenario(path: pathlib.Path) -> bool:
    """A scenario file (it has components), not a file of events."""
    import tomllib

    if path.suffix.lower() in (".ssp", ".ssd"):
        return True
    try:
        return "components" in tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError):
        return False  # the events reader says what is wrong, with its line


def events_scenario(base: str, extra: ScenarioEvents, path: pathlib.Path) -> pathlib.Path:
    """Write to ``path`` the scenario ``base`` (the PX4 scenario) with ``extra``: the wind
    component (its outputs to the body's wind inputs), each motor's ``thrust_efficiency`` to
    the body (so that a motor's efficiency fault reaches the thrust; 1 until an event sets
    it: the same thrust to the last bit), the events, and the wind and efficiencies recorded.
    The scenario is read back (structural checks); the FMU checks (tunable parameters,
    variables) are the co-simulation's, before its first step."""
    from dataclasses import replace

    from cosim.spec.build import to_toml
    from cosim.spec.scenario import ComponentSpec, Connection, load_scenario

    sc = load_scenario(base)
    bodies = [c.name for c in sc.components if c.kind == "multirotor_body"]
    if len(bodies) != 1:
        raise ValueError(f"--scenario-events: the scenario {base} needs one multirotor_body, "
                         f"has {len(bodies)}")  # fmt: skip
    body = bodies[0]
    motors = {}
    for c in sc.connections:
        if c.target == body and c.input.startswith("omega_") and c.output == "omega":
            motors[c.source] = c.input.removeprefix("omega_")
    components = list(sc.components)
    connections = list(sc.connections)
    record = list(sc.record)
    for motor, k in motors.items():
        connections.append(Connection(motor, "thrust_efficiency", body, f"thrust_efficiency_{k}"))
        record.append((motor, "thrust_efficiency"))
    if extra.wind is not None:
        if any(c.name == "wind" for c in components):
            raise ValueError(f"--scenario-events: the scenario {base} has a wind already")
        components.append(ComponentSpec("wind", "wind", None, dict(extra.wind)))
        for a in "xyz":
            connections.append(Connection("wind", f"wind_{a}", body, f"wind_{a}"))
            record.append(("wind", f"wind_{a}"))
    derived = replace(sc, name=f"{sc.name}_events", components=tuple(components),
                      connections=tuple(connections), record=tuple(dict.fromkeys(record)),
                      events=tuple(extra.events),
                      description=f"{sc.description} (with {extra.source})")  # fmt: skip
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(f"# {base} with the wind and events of {extra.source} (flightstack hil "
                    f"--scenario-events)\n" + to_toml(derived), encoding="utf-8")  # fmt: skip
    load_scenario(path)
    return path


class Child:
    """A child process in its own process group, with its output in a file."""

    def __init__(self, name: str, cmd: list[str], log: pathlib.Path, env=None):
        self.name, self.cmd, self.log_path = name, cmd, log
        log.parent.mkdir(parents=True, exist_ok=True)
        self._log = open(log, "wb")  # noqa: SIM115 - closed in stop()
        self.proc = subprocess.Popen(
            cmd, stdout=self._log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
            start_new_session=True, env=env,
        )  # fmt: skip

    def alive(self) -> bool:
        return self.proc.poll() is None

    def last_lines(self, n: int = 3) -> str:
        try:
            lines = self.log_path.read_text(errors="replace").strip().splitlines()
        except OSError:
            return ""
        return " | ".join(lines[-n:])

    def stop(self, first=signal.SIGINT, wait: float = 300.0) -> int | None:
        """``first``, then SIGTERM, then SIGKILL to the process group; the exit code."""
        from flightstack.px4.sitl import stop_group

        code = stop_group(self.proc, first, wait, grace=10.0, sweep=True)
        self._log.close()
        return code


@dataclass(frozen=True)
class Offboard:
    """How a bring-up parses and flies the ``offboard ARGS`` given after ``--``: the command
    layer's parser and entry point (``flightstack.cli``), handed down so that this module does
    not import the command layer."""

    parse: Callable[[list[str]], argparse.Namespace]
    fly: Callable[[list[str]], int]


def bring_up(args, then: list[str], sensors: str, offboard: Offboard) -> int:
    """One bring-up (see the module docstring) with the sensor setting ``sensors``; the exit
    code. The caller reports on ``args.out`` when a flight record was written."""
    from flightstack.px4.params import ParameterError, set_parameters, x500_parameters
    from flightstack.px4.sitl import Px4Sitl

    binary = args.binary
    out = pathlib.Path(args.out).resolve()
    cosim_dir, flight_dir, px4_dir = out / "cosim", out / "flight", out / "px4"
    out.mkdir(parents=True, exist_ok=True)
    flight = None
    if then:
        flight_argv = [*then, "--out", str(flight_dir)]
        flight = offboard.parse(flight_argv)
    sim_time = args.sim_time if args.sim_time else (stop_time(flight) if flight else 60.0)
    settings = {
        # PX4 1.15 connects to 4560 + its instance (0): no other port (--isolate, or a
        # container, keeps it from meeting another PX4)
        "px4.port": PX4_PORT,
        "px4.realtime_factor": args.realtime_factor,
        "sensors.seed": args.seed,
    }
    settings.update({f"sensors.{k}": v for k, v in SENSOR_SETTINGS[sensors].items()})
    extra = scenario_events(args, sim_time)
    scenario = args.scenario  # without events: the scenario as it is, nothing added
    if extra is not None:
        scenario = str(events_scenario(args.scenario, extra, out / "scenario.toml"))
    cmd = [sys.executable, "-m", "cosim.cli", "run", scenario, "--out", str(cosim_dir),
           "--stop-time", repr(sim_time), "--no-progress", "--fmu-dir", args.fmu_dir,
           "--ready-file", str(out / ".cosim-stepping"),
           "--output-interval", repr(getattr(args, "output_interval", 0.004))]  # fmt: skip
    for text in args.sensor:
        name, sep, value = text.partition("=")
        if not sep or not name.strip():
            raise ValueError(f"--sensor takes PARAMETER=VALUE, got {text!r}")
        settings[f"sensors.{name.strip()}"] = value.strip()
    for key, value in settings.items():
        cmd += ["--set", f"{key}={value}"]
    if args.distributed:  # the nodes run elsewhere (compose's hil profile) with the same --set
        cmd += ["--distributed", "--no-spawn", "--run-id", args.distributed,
                "--startup-timeout", repr(args.ready_timeout)]  # fmt: skip
        _say("distributed: the nodes must be started with "
             + " ".join(f"--set {k}={v}" for k, v in settings.items()))  # fmt: skip
    info = {
        "scenario": args.scenario,
        "sensors": sensors,
        "sensor_parameters": list(args.sensor),
        "seed": args.seed,
        "realtime_factor": args.realtime_factor,
        "port": PX4_PORT,
        "distributed_run_id": args.distributed,
        "stop_time": sim_time,
        "output_interval": getattr(args, "output_interval", 0.004),
        "px4": str(binary),
        "px4_env": HIL_ENV,
        "cosim_command": cmd,
        "flight_arguments": then,
        "started_unix": time.time(),
    }
    if extra is not None:
        info["scenario_events"] = {
            "source": extra.source, "offset_s": float(getattr(args, "events_offset", 0.0) or 0.0),
            "scenario_file": scenario, "wind": extra.wind, "events": extra.describe()}  # fmt: skip

    (out / ".cosim-stepping").unlink(missing_ok=True)
    with_events = "" if extra is None else f" with the wind and events of {extra.source}"
    _say(f"co-simulation {args.scenario}{with_events} (up to {sim_time:g} s): {cosim_dir}")
    cosim = Child("co-simulation", cmd, cosim_dir / "cosim.log")
    env = dict(HIL_ENV)
    if args.px4_params:  # before PX4 boots: some (the estimator's) are only read at start
        rc = px4_dir / "rc"
        rc.mkdir(parents=True, exist_ok=True)
        (rc / "px4-rc.params").write_text(
            "#!/bin/sh\n# flightstack hil --px4-param: sourced by PX4's rcS after the airframe\n"
            + "".join(f"param set {name} {value:g}\n" for name, value in args.px4_params)
        )
        env["PATH"] = f"{rc}:{os.environ.get('PATH', '')}"  # rcS finds it before its own
        info["px4_boot_parameters"] = dict(args.px4_params)
    sitl = Px4Sitl(binary, keep=px4_dir, env=env, nice=args.nice)
    code = EXIT_OK
    cosim_code = px4_code = None
    listener = None
    wall0 = time.monotonic()

    def terminate(*_):  # SIGTERM stops everything like Ctrl-C, never leaves a child running
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, terminate)
    try:
        if not _wait(lambda: (out / ".cosim-stepping").exists(), cosim, args.ready_timeout):
            raise RuntimeError(f"the co-simulation did not start within {args.ready_timeout:g} s")
        _say(f"starting PX4 SITL {binary} (airframe 10016 none_iris; logs in {px4_dir})")
        sitl.start()
        ready = _wait(lambda: "Ready for takeoff" in sitl.output(), cosim, args.ready_timeout,
                      sitl)  # fmt: skip
        if not ready:
            raise RuntimeError(
                f"PX4 was not ready for takeoff within {args.ready_timeout:g} s "
                f"(console {sitl.log_path})"
            )
        info["px4_ready_after_s"] = round(time.monotonic() - wall0, 2)
        _say(f"PX4 ready for takeoff {info['px4_ready_after_s']:.1f} s after the start")
        defaults = _bridge_defaults()
        params = x500_parameters(omega_min=defaults["omega_min"], omega_max=defaults["omega_max"])
        try:
            info["px4_parameters"] = set_parameters(params, log=lambda m: _say(f"  {m}"))
        except ParameterError as exc:
            raise RuntimeError(f"setting the x500's parameters in PX4: {exc}") from None
        info["px4_parameter_sources"] = {p.name: p.source for p in params}
        if extra is not None:  # what PX4 says of the disturbance (its GCS link, now free)
            from flightstack.px4.hil_status import StatusListener

            listener = StatusListener(out / STATUS_FILE).start()
        if flight is not None:
            signal.signal(signal.SIGTERM, previous)  # the flight handles it: it lands
            code = offboard.fly(flight_argv)
            signal.signal(signal.SIGTERM, terminate)
            info["flight_exit_code"] = code
        else:
            _say(f"no flight: running until the co-simulation's stop time ({sim_time:g} s)")
            while cosim.alive():
                time.sleep(0.5)
        if flight is not None and not cosim.alive():
            _say(f"the co-simulation ended before the flight did: {cosim.last_lines()}")
            if code == EXIT_OK:
                code = EXIT_FLIGHT
    except KeyboardInterrupt:
        code = EXIT_INTERRUPTED
    except RuntimeError as exc:
        print(f"flightstack hil: {exc}", file=sys.stderr, flush=True)
        code = EXIT_FLIGHT
    finally:
        signal.signal(signal.SIGTERM, terminate)
        if listener is not None:
            error = listener.stop()
            info["px4_status"] = {"file": STATUS_FILE, "messages": listener.count,
                                  "error": error}  # fmt: skip
        try:
            if cosim.alive():
                _say("stopping the co-simulation (it writes its results)")
                # its stop time is only an upper bound: stopped when the flight has ended
                ended = "flight_exit_code" in info
                info["cosim_stopped_by_hil"] = "after the flight" if ended else "on a failure"
            cosim_code = cosim.stop(signal.SIGINT, wait=600.0)
            px4_code = sitl.stop() if sitl.proc is not None else None
        finally:
            signal.signal(signal.SIGTERM, previous)
            sitl.cleanup()
        if info.get("cosim_stopped_by_hil") == "after the flight" and cosim_code == 130:
            # its planned end: the stop time is only an upper bound (130: SIGINT, as sent)
            _say(f"co-simulation stopped after the flight, its results written; PX4 exit code "
                 f"{px4_code}")  # fmt: skip
        else:
            _say(f"co-simulation exit code {cosim_code} ({cosim.last_lines(1)}); PX4 exit code "
                 f"{px4_code}")  # fmt: skip
    info.update(cosim_exit_code=cosim_code, px4_exit_code=px4_code,
                wall_time_s=round(time.monotonic() - wall0, 2))  # fmt: skip
    info["status"] = bring_up_status(code)
    _say(f"status: {info['status']}")
    (out / "hil.json").write_text(json.dumps(info, indent=2, default=str) + "\n")
    (out / ".cosim-stepping").unlink(missing_ok=True)
    return code


def bring_up_status(code: int) -> str:
    """How a bring-up ended, from its exit code: ``completed`` (the flight, if any, flew and
    landed; the co-simulation stopped after it as planned), ``interrupted`` (Ctrl-C or
    SIGTERM) or ``failed (exit code N)`` (the flight's or the bring-up's own failure: the
    console, ``flight/summary.md`` and ``hil.json`` say which)."""
    if code == EXIT_OK:
        return "completed"
    if code == EXIT_INTERRUPTED:
        return "interrupted (Ctrl-C or SIGTERM)"
    return f"failed (exit code {code})"


def _wait(predicate, cosim: Child, timeout: float, sitl=None) -> bool:
    """Wait until ``predicate()``; False on timeout; RuntimeError when a child died."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        if not cosim.alive():
            raise RuntimeError(f"the co-simulation exited ({cosim.proc.returncode}): "
                               f"{cosim.last_lines()}")  # fmt: skip
        if sitl is not None and sitl.proc is not None and sitl.proc.poll() is not None:
            tail = " | ".join(sitl.output().strip().splitlines()[-3:])
            raise RuntimeError(f"PX4 exited ({sitl.proc.returncode}): {tail}")
        time.sleep(0.1)
    return False


def _bridge_defaults() -> dict[str, float]:
    """The bridge's u -> omega map as the px4_bridge FMU has it (the C variable table)."""
    from cosim._native import ffi, lib

    p = ffi.new("bridge_params *")
    lib.bridge_params_default(p)
    return {"omega_min": p.omega_min, "omega_max": p.omega_max}
