"""Seeded mutation fuzzing of the project's input files: scenario TOML, SSD, sweep TOML, plan
files and zenoh JSON5 configs (tests/test_fuzz_inputs.py runs a few hundred mutations of each,
benchmarks/fuzz_inputs.py tens of thousands).

Each target has a valid seed file, a loader (what the project does with such a file) and the
refusals it accepts (the project's own error types). A mutation either loads or is refused in
one line that names the file and a line of it (``<file>:<line>``); anything else (another
exception, a refusal without ``file:line`` or over several lines) is a finding, kept with the
mutated text so it can be replayed.
"""

from __future__ import annotations

import random
import re
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

#: replacement values for a TOML or JSON5 value (wrong types, out of range, odd strings)
VALUES = (
    "0", "-1", "1", "2.5", "1e309", "-1e309", "nan", "inf", "-inf", "1e-320", "9" * 30,
    '""', "''", '"x"', '"' + "a" * 300 + '"', '"../../x"', '"\\u0000"', '"a.b"', '"*.*"',
    '"motor_*.R_e"', '"quad_cube"', "[]", "[[]]", "{}", "[1, \"a\"]", "{ a = 1 }", "true",
    "false", "[0.0, 1e309]", '"1.0"', '"tcp/127.0.0.1:0"', '"tls/[::1]:99999"',
)  # fmt: skip
#: replacement attribute values for XML
ATTRS = ("", "-1", "0", "1", "nan", "inf", "1e309", "x", "a.b", "../x.fmu", "true", "2.0",
         "resources/none.fmu", "a" * 300, "&amp;", "file:///etc/passwd", "http://x/y")  # fmt: skip
#: characters inserted at random places
CHARS = list("[]{}=\",.:#\n\t \\'<>/&;") + ["0", "1", "a", "-", "+", "e", "\u00e9", "\x00"]
#: plan tokens
PLAN_TOKENS = ("0", "-1", "1", "1e309", "nan", "inf", "1e-320", "64", "8", "x", "line",
               "hold", "sequence", "widths", "shaper", "start", "end", "at", "period", "gain",
               "distance", "duration", "a" * 80, "0.5")  # fmt: skip


def _lines(text: str) -> list[str]:
    return text.split("\n")


def _op_delete(text: str, rng: random.Random) -> str:
    if not text:
        return text
    i = rng.randrange(len(text))
    return text[:i] + text[i + rng.randint(1, 8) :]


def _op_insert(text: str, rng: random.Random) -> str:
    i = rng.randrange(len(text) + 1)
    return text[:i] + rng.choice(CHARS) + text[i:]


def _op_truncate(text: str, rng: random.Random) -> str:
    return text[: rng.randrange(len(text) + 1)]


def _op_line(text: str, rng: random.Random) -> str:
    lines = _lines(text)
    i, j = rng.randrange(len(lines)), rng.randrange(len(lines))
    kind = rng.randrange(3)
    if kind == 0:
        del lines[i]
    elif kind == 1:
        lines.insert(j, lines[i])
    else:
        lines[i], lines[j] = lines[j], lines[i]
    return "\n".join(lines)


def _op_value(sep: str) -> Callable[[str, random.Random], str]:
    """Replace the value after one ``sep`` (``=`` in TOML, ``:`` in JSON5) with another."""
    pattern = re.compile(rf"{re.escape(sep)}\s*([^,\n}}\]]+)")

    def op(text: str, rng: random.Random) -> str:
        found = list(pattern.finditer(text))
        if not found:
            return text
        m = rng.choice(found)
        return text[: m.start(1)] + rng.choice(VALUES) + text[m.end(1) :]

    return op


def _op_key(text: str, rng: random.Random) -> str:
    """Rename one key (a typo) or drop one array element."""
    found = list(re.finditer(r"\b[A-Za-z_][A-Za-z0-9_]*\b", text))
    if not found:
        return text
    m = rng.choice(found)
    return text[: m.end()] + rng.choice(("x", "_", "s", "")) + text[m.end() :]


def _op_attr(text: str, rng: random.Random) -> str:
    found = list(re.finditer(r'="([^"]*)"', text))
    if not found:
        return text
    m = rng.choice(found)
    return text[: m.start(1)] + rng.choice(ATTRS) + text[m.end(1) :]


def _op_element(text: str, rng: random.Random) -> str:
    """Drop or duplicate one element that fits on its line (``<x .../>``)."""
    lines = _lines(text)
    single = [i for i, ln in enumerate(lines) if re.search(r"<[^/!?][^>]*/>\s*$", ln)]
    if not single:
        return text
    i = rng.choice(single)
    if rng.random() < 0.5:
        del lines[i]
    else:
        lines.insert(i, lines[i])
    return "\n".join(lines)


def _op_token(text: str, rng: random.Random) -> str:
    found = list(re.finditer(r"\S+", text))
    if not found:
        return text
    m = rng.choice(found)
    what = rng.randrange(3)
    new = "" if what == 0 else rng.choice(PLAN_TOKENS)
    if what == 2:
        new = m.group(0) + " " + new
    return text[: m.start()] + new + text[m.end() :]


@dataclass
class Target:
    """One kind of input file: its seed, how the project loads it, how it is mutated."""

    name: str
    suffix: str
    seed: Callable[[Path], str]  # the valid text (may write files it needs beside it)
    load: Callable[[Path], object]  # raises a refusal or returns
    refusals: tuple[type[BaseException], ...]
    ops: tuple[Callable[[str, random.Random], str], ...]
    #: the location a refusal must give; None: ``<file>:<line>``
    where: Callable[[Path], str] | None = None


@dataclass
class Finding:
    target: str
    index: int
    text: str
    problem: str


@dataclass
class Report:
    target: str
    runs: int = 0
    loaded: int = 0
    refused: int = 0
    findings: list[Finding] = field(default_factory=list)


def mutate(target: Target, text: str, rng: random.Random) -> str:
    for _ in range(rng.choice((1, 1, 2, 3))):
        text = rng.choice(target.ops)(text, rng)
    return text


def check_one(target: Target, path: Path) -> str | None:
    """None when ``path`` loads or is refused as it should be, else what went wrong."""
    try:
        target.load(path)
    except target.refusals as exc:
        msg = str(exc)
        where = target.where(path) if target.where else re.escape(str(path)) + r":\d+"
        if "\n" in msg.strip():
            return f"refusal over several lines: {msg!r}"
        if not re.search(where, msg):
            return f"refusal without file:line: {msg}"
        return ""
    except Exception as exc:  # noqa: BLE001 - a traceback: the finding itself
        import traceback

        return "traceback: " + "".join(traceback.format_exception(exc)[-3:]).strip()
    return None


def fuzz(target: Target, folder: Path, n: int, seed: int) -> Report:
    """``n`` mutations of the target's seed (``random.Random(seed)``), each checked."""
    folder.mkdir(parents=True, exist_ok=True)
    base = target.seed(folder)
    rng = random.Random(f"{target.name}-{seed}")
    report = Report(target.name)
    path = folder / f"fuzz{target.suffix}"
    for i in range(n):
        text = mutate(target, base, rng)
        path.write_text(text, encoding="utf-8", errors="surrogatepass")
        problem = check_one(target, path)
        report.runs += 1
        if problem is None:
            report.loaded += 1
        elif problem == "":
            report.refused += 1
        else:
            report.findings.append(Finding(target.name, i, text, problem))
    return report


# --------------------------------------------------------------------------- the targets
def _scenario_seed(folder: Path) -> str:
    from cosim.spec import shipped_scenarios

    return shipped_scenarios()["quad_cube_motor_fault"].read_text()


def _load_scenario(path: Path):
    from cosim.spec import load_scenario

    return load_scenario(path)


def _sweep_seed(folder: Path) -> str:
    from cosim.sweep.spec import shipped_sweeps

    return shipped_sweeps()["motor_resistance"].read_text()


def _load_sweep(path: Path):
    from cosim.sweep.spec import load_sweep

    return load_sweep(path)


def _ssd_seed(folder: Path) -> str:
    """An SSD (and its FMUs, .ssv files beside it) exported from the shipped crane scenario."""
    from cosim.archive import extract
    from cosim.fmi import resolve_fmus
    from cosim.spec import load_scenario
    from cosim.ssp import export_ssp

    sc = load_scenario("crane_smooth")
    ssp = export_ssp(sc, resolve_fmus(sc), folder / "seed.ssp")
    unpacked = folder / "ssp"
    if not unpacked.is_dir():
        extract(ssp, unpacked)
    with zipfile.ZipFile(ssp) as z:
        text = z.read("SystemStructure.ssd").decode()
    for p in unpacked.iterdir():  # the .ssd goes beside its resources
        target = folder / p.name
        if not target.exists():
            p.rename(target)
    return text


def _load_ssd(path: Path):
    from cosim.spec.ssp import load_ssp

    return load_ssp(path)


JSON5_SEED = """\
// a zenoh configuration as `cosim bus certs` writes them (TLS, access control)
{
  mode: "client",
  connect: { endpoints: ["tls/127.0.0.1:7447"] },
  scouting: { multicast: { enabled: false } },
  transport: {
    link: {
      tls: {
        root_ca_certificate: "ca.pem",
        connect_private_key: "node.key",
        connect_certificate: "node.pem",
        enable_mtls: true,
      },
    },
  },
  access_control: {
    enabled: true,
    default_permission: "deny",
    rules: [
      { id: "data", messages: ["put", "declare_subscriber"], flows: ["ingress", "egress"],
        permission: "allow", key_exprs: ["cosim/**"] },
    ],
    subjects: [{ id: "nodes", cert_common_names: ["node"] }],
    policies: [{ rules: ["data"], subjects: ["nodes"] }],
  },
}
"""


def _json5_seed(folder: Path) -> str:
    for name in ("ca.pem", "node.key", "node.pem"):
        (folder / name).write_text("not a certificate\n")
    return JSON5_SEED


def _load_json5(path: Path):
    from cosim.bus import load_config_file

    return load_config_file(path)


class PlanError(ValueError):
    """The trajectory FMU's plan parser refused a plan file: ``<file>:<line>: <why>``."""


def _plan_seed(folder: Path) -> str:
    """The paper's cube mission (a sequence of lines and holds) as `cosim plan --plan-out`
    writes it."""
    from cosim.trajectory.missions import cube_mission
    from cosim.trajectory.planfile import plan_text

    return plan_text(cube_mission(0.05))


def _shaped_plan_seed(folder: Path) -> str:
    """The ZV-shaped plan shipped in crane_smooth.toml."""
    import tomllib

    from cosim.spec import shipped_scenarios

    crane = tomllib.loads(shipped_scenarios()["crane_smooth"].read_text())
    return crane["components"]["trajectory"]["parameters"]["plan"]


def _load_plan(path: Path):
    """The plan parser the trajectory FMU runs (fmus/trajectory/plan.c, in the C core), on the
    file's text: its refusal ``plan line N: ...`` becomes ``<file>:N: ...``; it must leave no
    allocation behind, refused or not."""
    from cosim._native import ffi, lib

    text = path.read_bytes()
    live: dict[int, object] = {}

    @ffi.callback("void *(void *, size_t)")
    def alloc(_ctx, size):
        buf = ffi.new("char[]", max(int(size), 1))
        ptr = ffi.cast("void *", buf)
        live[int(ffi.cast("uintptr_t", ptr))] = buf
        return ptr

    @ffi.callback("void (void *, void *)")
    def release(_ctx, ptr):
        live.pop(int(ffi.cast("uintptr_t", ptr)), None)

    mem = ffi.new("cosim_alloc *", {"alloc": alloc, "release": release, "ctx": ffi.NULL})
    plan = ffi.new("traj_plan *")
    msg = ffi.new("char[]", 512)
    rc = lib.traj_plan_parse(plan, ffi.new("char[]", text), mem, msg, 512)
    if rc == 0:
        lib.traj_plan_free(plan, mem)
    if live:
        raise AssertionError(f"the plan parser left {len(live)} allocations (rc {rc})")
    if rc != 0:
        why = ffi.string(msg).decode("utf-8", "replace")
        m = re.match(r"plan line (\d+): (.*)$", why, re.S)
        raise PlanError(f"{path}:{m.group(1)}: {m.group(2)}" if m else f"{path}: {why}")


def targets() -> dict[str, Target]:
    from cosim.bus import BusError
    from cosim.spec import ScenarioError

    toml_ops = (_op_delete, _op_insert, _op_truncate, _op_line, _op_value("="), _op_value("="),
                _op_value("="), _op_key)  # fmt: skip
    return {
        t.name: t
        for t in (
            Target("scenario", ".toml", _scenario_seed, _load_scenario, (ScenarioError,), toml_ops),
            Target("sweep", ".toml", _sweep_seed, _load_sweep, (ScenarioError,), toml_ops),
            Target(
                "ssd",
                ".ssd",
                _ssd_seed,
                _load_ssd,
                (ScenarioError,),
                (
                    _op_delete,
                    _op_insert,
                    _op_truncate,
                    _op_line,
                    _op_attr,
                    _op_attr,
                    _op_attr,
                    _op_element,
                    _op_element,
                    _op_key,
                ),
            ),  # fmt: skip
            *(
                Target(
                    name,
                    ".plan",
                    seed,
                    _load_plan,
                    (PlanError,),
                    (
                        _op_delete,
                        _op_insert,
                        _op_truncate,
                        _op_line,
                        _op_token,
                        _op_token,
                        _op_token,
                    ),
                )
                for name, seed in (("plan", _plan_seed), ("shaped_plan", _shaped_plan_seed))
            ),  # fmt: skip
            Target(
                "json5",
                ".json5",
                _json5_seed,
                _load_json5,
                (BusError,),
                (
                    _op_delete,
                    _op_insert,
                    _op_truncate,
                    _op_line,
                    _op_value(":"),
                    _op_value(":"),
                    _op_key,
                ),
            ),  # fmt: skip
        )
    }
