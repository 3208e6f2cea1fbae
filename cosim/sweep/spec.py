"""Sweep files (TOML) and ``--vary`` flags -> a validated :class:`SweepSpec`, with ``file:line``
errors (the scenario's own locator, ``cosim.spec.KeyLocator``).

A sweep file (see ``cosim/sweeps/motor_resistance.toml``)::

    scenario = "quad_cube"      # a shipped scenario name, or a TOML file (relative to this file)
    stop_time = 10.0            # s, optional: overrides the scenario's
    backend = "native"          # or "python" (default: native)
    output = "out/sweeps"       # sweeps go to <output>/<sweep id>/ (default out/sweeps)

    [sweep]
    method = "grid"             # "grid" | "random" | "lhs" | "sobol"
    samples = 64                # random, lhs, sobol (sobol: base samples, a power of 2)
    seed = 1                    # random, lhs, sobol
    batch = 8                   # cases per task (default: chosen from the measured case time)

    [sweep.parameters]          # "component.parameter" (globs link several: one value for all)
    "motor_*.R_e" = { low = 0.08, high = 0.12, count = 5 }      # grid: count values
    "body.mass" = { low = 1.8, high = 2.2, log = true }        # log-spaced / log-uniform
    "controller.layout" = { values = ["quad_x"] }              # the values themselves
    "sensors.seed" = { range = [1, 1000] }                     # integers, both ends included

    [sweep.set]                 # fixed overrides, as --set
    "controller.mass" = 2.0

    [sweep.outputs]
    metrics = ["tracking_error_rms_m", "max_tilt_deg"]   # default: every summary metric
    signals = ["body.x", "body.z"]                        # kept per case (default none)
    every = 0.01                                          # s, decimation of the signals

This module knows the file format and the scenario (names and structure); the checks against
the FMUs (parameter names, types, the values the model accepts) are ``cosim.sweep.check``.
"""

from __future__ import annotations

import fnmatch
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from cosim.spec import KeyLocator, Scenario, ScenarioError, load_scenario
from cosim.spec.locator import toml_syntax_error
from cosim.spec.scenario import flag_value

METHODS = ("grid", "random", "lhs", "sobol")
BACKENDS = ("native", "python")
TOP_KEYS = ("name", "description", "scenario", "stop_time", "backend", "output", "sweep")
SWEEP_KEYS = ("method", "samples", "seed", "batch", "parameters", "set", "outputs")
PARAM_KEYS = ("values", "low", "high", "count", "log", "range")
OUTPUT_KEYS = ("metrics", "signals", "every", "limits")
#: metrics of ``cosim.results.metrics`` that measure this machine, not the model: a sweep
#: keeps the wall time in its own column and leaves these out
WALL_METRICS = ("wall_time_s", "real_time_factor", "macro_steps_per_s")
COMMAND_LINE = "<command line>"


@dataclass(frozen=True)
class Parameter:
    """One swept quantity: ``name`` as written (``motor_*.R_e``), the (component, parameter)
    pairs it sets, and its values (``values``), continuous range (``low``/``high``, ``log``;
    ``count`` for a grid) or integer range (``integer``: ``low``..``high`` both included)."""

    name: str
    targets: tuple[tuple[str, str], ...]
    values: tuple | None = None
    low: float | None = None
    high: float | None = None
    count: int | None = None
    log: bool = False
    integer: bool = False
    line: int | None = None

    def grid(self) -> tuple:
        """The values of a grid axis."""
        if self.values is not None:
            return self.values
        if self.integer:
            return tuple(range(int(self.low), int(self.high) + 1))
        import numpy as np

        if self.count == 1:
            return (float(self.low),)
        if self.log:
            return tuple(float(v) for v in np.geomspace(self.low, self.high, self.count))
        return tuple(float(v) for v in np.linspace(self.low, self.high, self.count))

    def from_unit(self, u: float):
        """The value at ``u`` in [0, 1) of the unit interval (random designs)."""
        if self.values is not None:
            return self.values[min(len(self.values) - 1, int(u * len(self.values)))]
        if self.integer:
            n = int(self.high) - int(self.low) + 1
            return int(self.low) + min(n - 1, int(u * n))
        if self.log:
            lo, hi = math.log(self.low), math.log(self.high)
            return float(math.exp(lo + u * (hi - lo)))
        return float(self.low + u * (self.high - self.low))


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep: the scenario (fixed overrides applied), the design and the outputs."""

    name: str
    path: str  # the sweep file, or "<command line>"
    scenario: Scenario
    method: str
    parameters: tuple[Parameter, ...]
    samples: int | None = None
    seed: int = 0
    batch: int | None = None
    fixed: dict[str, dict[str, object]] = field(default_factory=dict)
    metrics: tuple[str, ...] | None = None  # None: every summary metric
    signals: tuple[tuple[str, str], ...] = ()
    every: float | None = None  # s
    #: metric -> its largest acceptable value (``[sweep.outputs] limits``): the report counts
    #: the cases within every limit and maps where they are (the tolerance map)
    limits: dict[str, float] = field(default_factory=dict)
    backend: str = "native"
    output: Path = Path("out/sweeps")
    description: str = ""
    source: dict = field(default_factory=dict)  # how to rebuild it (sweep.json, --resume)
    locator: KeyLocator | None = field(default=None, compare=False, repr=False)

    def error(self, key: tuple, message: str) -> ScenarioError:
        """``file:line: message``; for a sweep made of flags, ``--flag: message``."""
        if self.path == COMMAND_LINE:
            return ScenarioError(_flag(key), None, message)
        line = self.locator.line(key) if self.locator else None
        return ScenarioError(self.path, line, message)

    def parameter_key(self, p: Parameter) -> tuple:
        return ("sweep", "parameters", p.name)


def _flag(key: tuple) -> str:
    """The flag of ``cosim sweep SCENARIO ...`` that wrote a key of the sweep document."""
    if key[:2] == ("sweep", "parameters") and len(key) > 2:
        return f"--vary {key[2]}"
    if key[:2] == ("sweep", "set"):
        return "--set"
    if key[:2] == ("sweep", "outputs") and len(key) > 2:
        return {"metrics": "--metrics", "signals": "--signals",
                "every": "--every"}.get(key[2], "cosim sweep")  # fmt: skip
    return {"stop_time": "--stop-time", "backend": "--backend"}.get(key[0] if key else "",
                                                                   "cosim sweep")


def _err(path, loc: KeyLocator | None, key: tuple, message: str) -> ScenarioError:
    # a key the file lacks altogether (a missing top-level key or table): its first line
    return ScenarioError(str(path), (loc.line(key) or 1) if loc else None, message)


def load_sweep(path: str | Path) -> SweepSpec:
    """Parse a sweep file; ``ScenarioError`` (a ValueError) naming ``file:line``."""
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"sweep file {str(p)!r} does not exist")
    return parse_sweep(p.read_text(encoding="utf-8"), p)


def shipped_sweeps() -> dict[str, Path]:
    """Name -> path of the sweep files shipped in ``cosim/sweeps``."""
    from importlib import resources

    folder = resources.files("cosim.sweeps")
    return {q.name[:-5]: Path(str(q)) for q in folder.iterdir() if q.name.endswith(".toml")}


def parse_sweep(text: str, path: str | Path = "<sweep>") -> SweepSpec:
    """Parse the TOML text of a sweep file (see the module docstring)."""
    path = Path(path)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise toml_syntax_error(path, text, exc) from None
    loc = KeyLocator(text)

    def err(key, message):
        return _err(path, loc, key, message)

    _only(data, (), TOP_KEYS, "", err)
    ref = data.get("scenario")
    if not isinstance(ref, str) or not ref:
        raise err(("scenario",), "scenario must name a shipped scenario or a TOML file")
    scen_path = ref
    if ref.endswith(".toml") and not Path(ref).is_absolute():
        scen_path = str((path.parent / ref).resolve())
    try:
        sc = load_scenario(scen_path)
    except ScenarioError:
        raise
    except ValueError as exc:
        raise err(("scenario",), str(exc)) from None
    sw = data.get("sweep", {})
    if not isinstance(sw, dict):
        raise err(("sweep",), "sweep must be a table")
    _only(sw, ("sweep",), SWEEP_KEYS, " in [sweep]", err)
    method = sw.get("method", "grid")
    if method not in METHODS:
        raise err(("sweep", "method"), f"sweep.method must be one of {', '.join(METHODS)}, "
                                       f"got {method!r}")  # fmt: skip
    samples = _int(sw, "samples", None, 1, err)
    seed = _int(sw, "seed", 0, 0, err)
    batch = _int(sw, "batch", None, 1, err)
    if method != "grid" and samples is None:
        raise err(("sweep", "method"), f"sweep.method = {method!r} needs sweep.samples "
                                       "(an integer >= 1)")  # fmt: skip
    if method == "sobol" and samples is not None and samples & (samples - 1):
        raise err(("sweep", "samples"), f"sweep.samples must be a power of 2 for method "
                                        f"'sobol' (base samples of the Saltelli design), got "
                                        f"{samples}")  # fmt: skip
    if method == "grid" and samples is not None:
        raise err(("sweep", "samples"), "sweep.samples is for random designs; a grid has the "
                                        "product of its axes' counts")  # fmt: skip
    fixed_raw = sw.get("set", {})
    if not isinstance(fixed_raw, dict):
        raise err(("sweep", "set"), 'sweep.set must be a table of "component.parameter" = value')
    fixed: dict[str, dict[str, object]] = {}
    for key, value in fixed_raw.items():
        k = ("sweep", "set", key)
        if not isinstance(value, bool | int | float | str):
            raise err(k, f"sweep.set.{key} must be a number, boolean or string")
        for comp, pname in expand(sc, key, lambda m, k=k: err(k, m)):
            fixed.setdefault(comp, {})[pname] = value
    if fixed:
        try:
            sc = sc.with_parameters(fixed)
        except ValueError as exc:
            raise err(("sweep", "set"), str(exc)) from None
    raw_params = sw.get("parameters", {})
    if not isinstance(raw_params, dict) or not raw_params:
        raise err(("sweep", "parameters"), "a sweep needs [sweep.parameters] with at least one "
                                           "\"component.parameter\" = { ... }")  # fmt: skip
    params = tuple(_parameter(sc, name, table, method, loc.line(("sweep", "parameters", name)),
                              lambda key, m: err(key, m)) for name, table in raw_params.items())
    _no_overlap(params, lambda p, m: err(("sweep", "parameters", p.name), m))
    outputs = sw.get("outputs", {})
    if not isinstance(outputs, dict):
        raise err(("sweep", "outputs"), "sweep.outputs must be a table")
    _only(outputs, ("sweep", "outputs"), OUTPUT_KEYS, " in [sweep.outputs]", err)
    metrics = outputs.get("metrics")
    if metrics is not None:
        if not isinstance(metrics, list) or not all(isinstance(m, str) for m in metrics):
            raise err(("sweep", "outputs", "metrics"), "sweep.outputs.metrics must be an array "
                                                        "of metric names")  # fmt: skip
        metrics = tuple(metrics)
    signals = _signals(sc, outputs.get("signals", []),
                       lambda i, m: err(("sweep", "outputs", "signals", i), m))  # fmt: skip
    every = outputs.get("every")
    if every is not None:
        if isinstance(every, bool) or not isinstance(every, int | float) or not (
            math.isfinite(every) and every > 0
        ):
            raise err(("sweep", "outputs", "every"), f"sweep.outputs.every must be a number > 0 "
                                                      f"(s), got {every!r}")  # fmt: skip
        every = float(every)
    limits = outputs.get("limits", {})
    if not isinstance(limits, dict) or not all(_number(v) for v in limits.values()):
        raise err(("sweep", "outputs", "limits"), "sweep.outputs.limits must be a table of "
                  "metric = its largest acceptable value (a finite number), e.g. "
                  "{ tracking_error_max_m = 0.5 }")  # fmt: skip
    limits = {str(k): float(v) for k, v in limits.items()}
    backend = data.get("backend", "native")
    if backend not in BACKENDS:
        raise err(("backend",), f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    stop = data.get("stop_time")
    if stop is not None:
        try:
            sc = sc.with_overrides(stop_time=stop)
        except ValueError as exc:
            raise err(("stop_time",), str(exc)) from None
    output = data.get("output", "out/sweeps")
    if not isinstance(output, str):
        raise err(("output",), "output must be a folder (a string)")
    spec = SweepSpec(
        name=_name(data, path, err), path=str(path), scenario=sc, method=method,
        parameters=params, samples=samples, seed=seed, batch=batch, fixed=fixed,
        metrics=metrics, signals=signals, every=every, limits=limits, backend=backend,
        output=Path(output),
        description=str(data.get("description", "")),
        source={"kind": "file", "path": str(Path(path).resolve()), "text": text},
        locator=loc,
    )  # fmt: skip
    check_design_size(spec)
    return spec


def _name(data, path: Path, err) -> str:
    name = data.get("name", path.stem if str(path) != COMMAND_LINE else "sweep")
    if not isinstance(name, str) or not re.match(r"^[A-Za-z0-9_.-]+$", name):
        raise err(("name",), f"name must be letters, digits, '_', '-' or '.', got {name!r}")
    return name


def _only(table: dict, key: tuple, accepted, what: str, err) -> None:
    for k in table:
        if k not in accepted:
            raise err((*key, k), f"unknown key {k!r}{what} (accepted: {', '.join(accepted)})")


def _int(table: dict, key: str, default, minimum: int, err):
    v = table.get(key, default)
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, int) or v < minimum:
        raise err(("sweep", key), f"sweep.{key} must be an integer >= {minimum}, got {v!r}")
    return v


def expand(sc: Scenario, pattern: str, err) -> list[tuple[str, str]]:
    """``component.parameter`` with globs (fnmatch) on the component -> the matching
    (component, parameter) pairs, in the scenario's component order; an event's field
    (``events[0].at``, ``events[0].set.motor_3.efficiency``: ``cosim.spec.events``) ->
    ``[(EVENT_TARGET, pattern)]``."""
    from cosim.spec.events import EVENT_TARGET, event_target

    found = event_target(sc.events, pattern)
    if isinstance(found, str):
        raise err(f"{pattern!r}: {found}")
    if found is not None:
        return [(EVENT_TARGET, pattern)]
    comp, dot, pname = pattern.partition(".")
    if not dot or not comp or not pname:
        raise err(f"{pattern!r} must be 'component.parameter' (globs allowed: 'motor_*.R_e')")
    names = [c.name for c in sc.components]
    hits = [n for n in names if fnmatch.fnmatchcase(n, comp)]
    if not hits:
        what = "matches no component" if any(ch in comp for ch in "*?[") else "is no component"
        raise err(f"{comp!r} {what} of scenario {sc.name!r} (components: {', '.join(names)})")
    return [(n, pname) for n in hits]


def _number(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _parameter(sc, name: str, table, method: str, line, err) -> Parameter:
    key = ("sweep", "parameters", name)
    targets = tuple(expand(sc, name, lambda m: err(key, m)))
    if not isinstance(table, dict):
        raise err(key, f"sweep.parameters.{name!r} must be a table: {{ low = .., high = .. }}, "
                       "{ values = [..] } or { range = [lo, hi] }")  # fmt: skip
    _only(table, key, PARAM_KEYS, f" in sweep.parameters.{name!r}", err)
    forms = [f for f in ("values", "low", "range") if f in table]
    if len(forms) != 1 or ("high" in table) != ("low" in table):
        raise err(key, f"sweep.parameters.{name!r} takes exactly one of values = [..], "
                       "low/high, range = [lo, hi]")  # fmt: skip
    log = table.get("log", False)
    if not isinstance(log, bool):
        raise err((*key, "log"), f"{name}: log must be true or false, got {log!r}")
    count = table.get("count")
    if count is not None and (isinstance(count, bool) or not isinstance(count, int) or
                              not 1 <= count <= MAX_CASES):  # fmt: skip
        raise err((*key, "count"), f"{name}: count must be an integer in 1 .. {MAX_CASES} (the "
                  f"largest design), got {count!r}")  # fmt: skip
    if "values" in table:
        values = table["values"]
        if not isinstance(values, list) or not values:
            raise err((*key, "values"), f"{name}: values must be a non-empty array (an empty "
                                        "grid runs nothing)")  # fmt: skip
        for i, v in enumerate(values):
            if not (isinstance(v, bool | str) or _number(v)):
                raise err((*key, "values", i), f"{name}: values must be finite numbers, booleans "
                                               f"or strings, got {v!r}")  # fmt: skip
        kinds = {"number" if _number(v) else type(v).__name__ for v in values}
        if len(kinds) > 1:
            raise err((*key, "values"), f"{name}: values must all be of one type, got {values!r}")
        if count is not None or log:
            raise err(key, f"{name}: count and log are for low/high ranges, not values")
        return Parameter(name, targets, values=tuple(values), line=line)
    if "range" in table:
        r = table["range"]
        if (not isinstance(r, list) or len(r) != 2 or not all(
                isinstance(v, int) and not isinstance(v, bool) for v in r) or r[0] > r[1]):
            raise err((*key, "range"), f"{name}: range must be [low, high], two integers with "
                                       f"low <= high, got {r!r}")  # fmt: skip
        if count is not None or log:
            raise err(key, f"{name}: range = [lo, hi] takes every integer; count and log are "
                           "for low/high")  # fmt: skip
        if r[1] - r[0] >= MAX_CASES:
            raise err((*key, "range"), f"{name}: range = [lo, hi] holds at most {MAX_CASES} "
                      f"integers (the largest design), got {r!r}")  # fmt: skip
        return Parameter(name, targets, low=r[0], high=r[1], integer=True, line=line)
    low, high = table["low"], table["high"]
    for k, v in (("low", low), ("high", high)):
        if not _number(v):
            raise err((*key, k), f"{name}: {k} must be a finite number, got {v!r}")
    if low > high:
        raise err((*key, "low"), f"{name}: low ({low}) must be <= high ({high})")
    if log and low <= 0:
        raise err((*key, "low"), f"{name}: log = true needs low > 0, got {low}")
    if method == "grid" and count is None:
        raise err(key, f"{name}: a grid needs count (the number of values from low to high)")
    if method != "grid" and count is not None:
        raise err((*key, "count"), f"{name}: count is for grids; method {method!r} draws "
                                   "sweep.samples values")  # fmt: skip
    if count is not None and count > 1 and low == high:
        raise err((*key, "count"), f"{name}: {count} values from low = high = {low} are one value")
    return Parameter(name, targets, low=float(low), high=float(high), count=count, log=log,
                     line=line)  # fmt: skip


def _no_overlap(params, err) -> None:
    seen: dict[tuple[str, str], str] = {}
    for p in params:
        for t in p.targets:
            if t in seen:
                raise err(p, f"{t[0]}.{t[1]} is set by {seen[t]!r} and {p.name!r}")
            seen[t] = p.name


def _signals(sc: Scenario, values, err) -> tuple[tuple[str, str], ...]:
    if not isinstance(values, list):
        raise err(0, "sweep.outputs.signals must be an array of 'component.variable' strings")
    names = {c.name for c in sc.components}
    out = []
    for i, v in enumerate(values):
        if not isinstance(v, str) or "." not in v:
            raise err(i, f"signals entry must be 'component.variable', got {v!r}")
        comp, var = v.split(".", 1)
        if comp not in names:
            raise err(i, f"unknown component {comp!r} in signals entry {v!r} (components: "
                         f"{', '.join(sorted(names))})")  # fmt: skip
        out.append((comp, var))
    return tuple(out)


#: the largest design a sweep accepts (a typo in a count should not fill a disk)
MAX_CASES = 1_000_000


def n_cases(spec: SweepSpec) -> int:
    if spec.method == "grid":
        return math.prod(len(p.grid()) for p in spec.parameters)
    if spec.method == "sobol":
        return spec.samples * (len(spec.parameters) + 2)
    return spec.samples


def check_design_size(spec: SweepSpec) -> None:
    n = n_cases(spec)
    if n < 1:
        raise spec.error(("sweep", "parameters"), "the design is empty: no case to run")
    if n > MAX_CASES:
        raise spec.error(("sweep",), f"the design has {n} cases; at most {MAX_CASES} accepted")


# --------------------------------------------------------------------------- command line
scalar = flag_value  # a flag's value (cosim.spec.scenario.flag_value)


def parse_vary(text: str, random: bool) -> tuple[str, dict]:
    """``--vary NAME=LOW:HIGH:COUNT`` (grid), ``NAME=LOW:HIGH`` (random designs),
    ``NAME=V1,V2,...`` (values) -> (name, the table a sweep file would hold)."""
    name, sep, rhs = text.partition("=")
    name, rhs = name.strip(), rhs.strip()
    if not sep or not name or not rhs:
        raise ValueError(f"--vary takes COMPONENT.PARAMETER=LOW:HIGH:COUNT, got {text!r}")
    if ":" in rhs:
        parts = rhs.split(":")
        want = 2 if random else 3
        if len(parts) != want:
            form = "LOW:HIGH (with --samples)" if random else "LOW:HIGH:COUNT"
            raise ValueError(f"--vary {name}: expected {form}, got {rhs!r}")
        try:
            low, high = float(parts[0]), float(parts[1])
        except ValueError:
            raise ValueError(f"--vary {name}: low and high must be numbers, got {rhs!r}") from None
        table: dict = {"low": low, "high": high}
        if not random:
            try:
                table["count"] = int(parts[2])
            except ValueError:
                raise ValueError(
                    f"--vary {name}: COUNT must be an integer, got {parts[2]!r}") from None
        return name, table
    values = [scalar(raw) for raw in rhs.split(",")]
    return name, {"values": values}


def spec_from_flags(
    scenario: str,
    vary: list[str],
    *,
    samples: int | None = None,
    seed: int = 0,
    method: str | None = None,
    stop_time: float | None = None,
    settings: list[str] = (),
    backend: str = "native",
    output: str = "out/sweeps",
    metrics: list[str] | None = None,
    signals: list[str] = (),
    every: float | None = None,
    batch: int | None = None,
) -> SweepSpec:
    """The sweep of ``cosim sweep SCENARIO --vary ...``, written as a sweep file and parsed by
    :func:`parse_sweep` (one set of checks; errors name the flag instead of a line)."""
    if not vary:
        raise ValueError("cosim sweep SCENARIO needs at least one --vary COMPONENT.PARAMETER=...")
    method = method or ("random" if samples is not None else "grid")
    random = method != "grid"
    params = dict(parse_vary(v, random) for v in vary)
    fixed = {}
    for text in settings:
        key, sep, raw = text.partition("=")
        if not sep:
            raise ValueError(f"--set takes COMPONENT.PARAMETER=VALUE, got {text!r}")
        fixed[key.strip()] = scalar(raw)
    sc_ref = scenario if not scenario.endswith(".toml") else str(Path(scenario).resolve())
    doc = {"name": Path(scenario).stem if scenario.endswith(".toml") else scenario,
           "scenario": sc_ref, "backend": backend, "output": output,
           "sweep": {"method": method, "seed": seed, "parameters": params, "set": fixed,
                     "outputs": {"signals": list(signals)}}}  # fmt: skip
    if samples is not None:
        doc["sweep"]["samples"] = samples
    if batch is not None:
        doc["sweep"]["batch"] = batch
    if stop_time is not None:
        doc["stop_time"] = stop_time
    if metrics is not None:
        doc["sweep"]["outputs"]["metrics"] = list(metrics)
    if every is not None:
        doc["sweep"]["outputs"]["every"] = every
    text = to_toml(doc)
    try:
        spec = parse_sweep(text, COMMAND_LINE)
    except ScenarioError as exc:
        raise ValueError(f"cosim sweep {scenario}: {exc.message}") from None
    name = Path(scenario).stem if scenario.endswith(".toml") else scenario
    from dataclasses import replace

    return replace(spec, name=name, path=COMMAND_LINE,
                   source={"kind": "flags", "text": text}, locator=None)  # fmt: skip


def to_toml(doc: dict) -> str:
    """A small TOML writer for the documents :func:`spec_from_flags` builds."""
    lines: list[str] = []

    def value(v) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, int | float):
            return repr(v)
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        if isinstance(v, dict):
            return "{ " + ", ".join(f"{k} = {value(x)}" for k, x in v.items()) + " }"
        raise TypeError(type(v))

    def table(prefix: str, d: dict) -> None:
        subs = {k: v for k, v in d.items()
                if isinstance(v, dict) and prefix != "sweep.parameters"}
        for k, v in d.items():
            if k in subs and prefix in ("", "sweep"):
                continue
            lines.append(f"{value(k) if '.' in k or '*' in k else k} = {value(v)}")
        for k, v in subs.items():
            if prefix in ("", "sweep"):
                name = f"{prefix}.{k}" if prefix else k
                lines.append(f"\n[{name}]")
                table(name, v)

    table("", doc)
    return "\n".join(lines) + "\n"
