"""docker-compose.yml: checked statically, its commands run as local processes, its entrypoint and
health checks run on their own, and (marker ``docker``) brought up for real on a Docker engine.

No YAML library is installed, so a small reader for the subset the compose files use (block
mappings, block sequences, JSON flow sequences, quoted and plain scalars, comments, anchors,
aliases and ``<<`` merge keys) is below.

The ``docker`` test skips, saying why, when no engine is reachable; with ``CI=true`` it fails
instead (``.ci/run`` starts an engine first: ``.ci/docker-engine up``).
"""

from __future__ import annotations

import copy
import csv
import json
import os
import re
import shlex
import shutil
import socket
import stat
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

import pytest
from conftest import readline_within, unavailable

ROOT = Path(__file__).resolve().parent.parent
COMPOSE = ROOT / "docker-compose.yml"
OVERRIDE = ROOT / "docker-compose.override.yml"
HOST_NETWORK = ROOT / "docker" / "compose.host-network.yml"
TLS = ROOT / "docker" / "compose.tls.yml"
DOCKERFILE = ROOT / "docker" / "Dockerfile"
ENTRYPOINT = ROOT / "docker" / "entrypoint.sh"
HEALTHCHECK = ROOT / "docker" / "healthcheck.py"
LOCK = ROOT / "docker" / "requirements.lock"
SCENARIO = ROOT / "cosim" / "scenarios" / "quad_cube.toml"
CHECK_LABEL = "org.cosim-smooth.check"  # .ci/docker-engine down removes what carries it
RUN_ID = re.compile(r"^quad_cube-\d{8}-\d{6}-[0-9a-f]{4}$")


# --------------------------------------------------------------------------- YAML subset
def _scalar(text: str):
    text = text.strip()
    if text.startswith(("[", "{")):
        return json.loads(text)
    if text.startswith('"'):
        return json.loads(text)
    if text.startswith("'"):
        return text[1:-1].replace("''", "'")
    return text


def _strip_comment(line: str) -> str:
    out, quote = [], None
    for i, ch in enumerate(line):
        if quote:
            if ch == quote and line[i - 1] != "\\":
                quote = None
        elif ch in "\"'":
            quote = ch
        elif ch == "#" and (i == 0 or line[i - 1] in " \t"):
            break
        out.append(ch)
    return "".join(out).rstrip()


def read_yaml_subset(text: str):
    lines = []
    for n, raw in enumerate(text.splitlines(), 1):
        if "\t" in raw[: len(raw) - len(raw.lstrip())]:
            raise ValueError(f"line {n}: tab in indentation")
        s = _strip_comment(raw)
        if s.strip():
            lines.append((n, len(s) - len(s.lstrip()), s.strip()))
    pos = 0
    anchors: dict[str, object] = {}

    def alias(n: int, name: str):
        if name not in anchors:
            raise ValueError(f"line {n}: unknown alias *{name}")
        return copy.deepcopy(anchors[name])

    def block(indent):
        nonlocal pos
        if lines[pos][2].startswith("- "):
            items = []
            while pos < len(lines) and lines[pos][1] == indent and lines[pos][2].startswith("- "):
                items.append(_scalar(lines[pos][2][2:]))
                pos += 1
            return items
        mapping, merged = {}, []
        while pos < len(lines) and lines[pos][1] == indent:
            n, _, s = lines[pos]
            m = re.match(r"^([A-Za-z0-9_.\-]+|<<):(?:\s+(.*))?$", s)
            if not m:
                raise ValueError(f"line {n}: expected 'key: value', got {s!r}")
            key, value = m.group(1), m.group(2)
            if key in mapping or (key == "<<" and merged):
                raise ValueError(f"line {n}: duplicate key {key!r}")
            pos += 1
            anchor = None
            if value is not None and value.startswith("&"):
                anchor, _, rest = value[1:].partition(" ")
                value = rest.strip() or None
            if value is None:
                if pos >= len(lines) or lines[pos][1] <= indent:
                    raise ValueError(f"line {n}: {key!r} has no value")
                result = block(lines[pos][1])
            elif value.startswith("*"):
                result = alias(n, value[1:])
            else:
                result = _scalar(value)
            if anchor:
                anchors[anchor] = copy.deepcopy(result)
            if key == "<<":
                if not isinstance(result, dict):
                    raise ValueError(f"line {n}: '<<' needs a mapping")
                merged.append(result)
            else:
                mapping[key] = result
        if pos < len(lines) and lines[pos][1] > indent:
            raise ValueError(f"line {lines[pos][0]}: unexpected indentation")
        for base in merged:  # YAML merge: keys given explicitly win
            for k, v in base.items():
                mapping.setdefault(k, v)
        return mapping

    doc = block(0)
    if pos != len(lines):
        raise ValueError(f"line {lines[pos][0]}: unparsed")
    return doc


def test_yaml_reader_rejects_what_it_cannot_read():
    assert read_yaml_subset('a:\n  b: "x # y"  # c\n  l:\n    - 1\n') == {
        "a": {"b": "x # y", "l": ["1"]}
    }
    with pytest.raises(ValueError, match="duplicate"):
        read_yaml_subset("a: 1\na: 2\n")
    with pytest.raises(ValueError, match="no value"):
        read_yaml_subset("a:\nb: 1\n")
    with pytest.raises(ValueError, match="unknown alias"):
        read_yaml_subset("a: *nope\n")


def test_yaml_reader_anchors_aliases_and_merge_keys():
    doc = read_yaml_subset(
        "x: &base\n  k: 1\n  e:\n    A: a\ny:\n  <<: *base\n  k: 2\nz: *base\n"
        "w: &w\n  <<: *base\n  e: [1]\nv:\n  <<: *w\n"
    )
    assert doc["y"] == {"k": "2", "e": {"A": "a"}}  # explicit keys win over merged ones
    assert doc["z"] == {"k": "1", "e": {"A": "a"}}
    assert doc["v"] == {"k": "1", "e": [1]}
    doc["z"]["e"]["A"] = "changed"  # aliases are copies
    assert doc["x"]["e"]["A"] == "a"


# --------------------------------------------------------------------------- static checks
@pytest.fixture(scope="module")
def compose():
    return read_yaml_subset(COMPOSE.read_text())


@pytest.fixture(scope="module")
def components():
    return list(tomllib.loads(SCENARIO.read_text())["components"])


def expand(text: str, env: dict[str, str]) -> str:
    """Compose's ${VAR:-default} interpolation."""

    def sub(m):
        name, default = m.group(1), m.group(3) or ""
        return env.get(name) or default

    return re.sub(r"\$\{([A-Z_][A-Z0-9_]*)(:-([^}]*))?\}", sub, text)


def argv_of(svc: dict, env: dict[str, str], run_id: str = "R1") -> list[str]:
    """What a service runs: entrypoint + command, completed as docker/entrypoint.sh does."""
    argv = [expand(a, env) for a in [*svc.get("entrypoint", []), *svc.get("command", [])]]
    if argv and argv[0] == "cosim-entrypoint":
        argv = argv[1:]
    if argv[:2] in (["cosim", "node"], ["cosim", "run"]) and "--run-id" not in argv:
        argv += ["--run-id", run_id]
        if argv[1] == "run" and "--out" not in argv:
            argv += ["--out", f"/app/out/{run_id}"]
    if argv[:2] == ["flightstack", "sitl"] and "--workdir" not in argv:
        argv[2:2] = ["--workdir", f"/app/out/{run_id}/px4"]
        argv += [] if "--out" in argv else ["--out", f"/app/out/{run_id}"]
    sensors = (svc.get("environment") or {}).get("COSIM_HIL_SENSORS")
    if argv[:2] == ["flightstack", "hil"]:
        if sensors is not None and "--sensors" not in argv:
            argv[2:2] = ["--sensors", expand(sensors, env)]
        if "--out" not in argv:
            argv[2:2] = ["--out", f"/app/out/{run_id}"]
    return argv


def test_services_cover_setup_router_every_component_master_and_sitl(compose, components):
    services = compose["services"]
    assert set(services) == {"setup", "router", "master", "sitl", "hil", *components}
    assert services["sitl"]["profiles"] == ["sitl"] and services["hil"]["profiles"] == ["hil"]
    assert services["setup"]["command"] == ["setup"]
    node = compose["x-node"]
    for name in components:
        svc = services[name]
        # one node definition: the same entrypoint, only the component differs
        assert svc["entrypoint"] == node["entrypoint"] and svc["command"] == [name]
        argv = argv_of(svc, {})
        assert argv[:2] == ["cosim", "node"] and argv[argv.index("--component") + 1] == name
        assert svc["healthcheck"]["test"] == ["CMD", "cosim-healthcheck", "node"]
        assert svc["depends_on"] == {"router": {"condition": "service_healthy"}}
        assert re.fullmatch(r"on-failure:[1-5]", svc["restart"]), svc["restart"]
    router = services["router"]
    assert router["healthcheck"]["test"] == ["CMD", "cosim-healthcheck", "router"]
    assert re.fullmatch(r"on-failure:[1-5]", router["restart"])
    master = services["master"]
    assert master["depends_on"] == {
        "setup": {"condition": "service_completed_successfully"},
        "router": {"condition": "service_healthy"},
        **{c: {"condition": "service_healthy"} for c in components},
    }
    assert "restart" not in master  # a run is run once
    for name, svc in services.items():
        if name not in ("setup", "router"):
            assert svc["environment"]["COSIM_ZENOH_MODE"] == "client"
            assert svc["environment"]["COSIM_ZENOH_CONNECT"].startswith("tcp/router:")
    assert (ROOT / services["setup"]["build"]["dockerfile"]).resolve() == DOCKERFILE


def test_services_are_hardened_and_share_one_amd64_image(compose):
    services = compose["services"]
    images = {svc["image"] for svc in services.values()}
    assert images == {"${COSIM_IMAGE:-cosim-smooth:latest}"}
    for name, svc in services.items():
        assert svc["platform"] == "linux/amd64", name
        assert svc["cap_drop"] == ["ALL"] and "no-new-privileges:true" in svc["security_opt"]
        assert svc["init"] == "true", name
        if name == "setup":  # root only to chown a ./out Docker made, with three capabilities
            assert svc["user"] == "0:0" and svc["cap_add"] == ["CHOWN", "SETUID", "SETGID"]
        else:
            assert svc["user"] == "${COSIM_UID:-1000}:${COSIM_GID:-1000}", name
            assert "cap_add" not in svc
            assert expand(svc["user"], {}) == "1000:1000"


def test_run_id_is_new_per_up_unless_given(compose):
    """No fixed default run id: the commands carry none, the setup service draws one."""
    text = COMPOSE.read_text()
    assert "COSIM_RUN_ID:-compose" not in text
    for name, svc in compose["services"].items():
        raw = [*svc.get("entrypoint", []), *svc.get("command", [])]
        assert "--run-id" not in raw, name
    assert compose["services"]["setup"]["environment"]["COSIM_RUN_ID"] == "${COSIM_RUN_ID:-}"
    for name, svc in compose["services"].items():
        mounts = [v.split(":")[:2] for v in svc.get("volumes", [])]
        assert ["run-meta", "/run/cosim"] in mounts, name
        if name != "setup":
            assert "run-meta:/run/cosim:ro" in svc["volumes"], name


def test_every_service_command_is_a_real_cli_invocation(compose):
    from cosim.bus import router_parser
    from cosim.cli import build_parser

    parser = build_parser()
    for name, svc in compose["services"].items():
        cmd = argv_of(svc, {})
        if name == "setup":
            assert cmd == ["setup"]
        elif cmd[0] == "cosim":
            args = parser.parse_args(cmd[1:])
            assert callable(args.func), name
            assert args.run_id == "R1"
        elif cmd[:3] == ["python", "-m", "cosim.bus"]:
            args = router_parser().parse_args(cmd[3:])
            assert args.command == "router" and args.listen == ["tcp/0.0.0.0:7447"]
        elif cmd[0] == "flightstack":
            import flightstack.cli as fs
            args = fs.build_parser().parse_args(cmd[1:])
            if args.command == "hil":
                assert args.out == "/app/out/R1" and args.distributed is None
                assert args.sensors == ("default",)
                offboard = fs.build_parser().parse_args(args.then[1:])
                assert offboard.command == "offboard" and offboard.mission == "cube"
                continue
            assert args.command == "sitl" and args.workdir == "/app/out/R1/px4"
            offboard = fs.build_parser().parse_args(args.then[1:])
            assert offboard.command == "offboard" and offboard.out == "/app/out/R1"
        else:
            raise AssertionError(f"service {name}: unknown program {cmd[0]!r}")


def test_hil_profile_runs_px4_the_cosimulation_and_the_flight_in_one_service(compose):
    """The hil profile's one service: PX4 from the mounted build, the co-simulation and the
    flight (published through the router), the sensor setting from COSIM_HIL_SENSORS."""
    hil = compose["services"]["hil"]
    for env, sensors in (({}, ("default",)), ({"COSIM_HIL_SENSORS": "perfect"}, ("perfect",))):
        import flightstack.cli as fs
        args = fs.build_parser().parse_args(argv_of(hil, env)[1:])
        assert args.command == "hil" and args.sensors == sensors and args.distributed is None
        assert args.fmu_dir == "/app/build/fmus" and args.out == "/app/out/R1"
        flight = fs.build_parser().parse_args(args.then[1:])
        assert (flight.mission, flight.scale, flight.no_zenoh) == ("cube", "0.15", False)
    assert hil["environment"]["PX4_SITL_BIN"] == "/px4/bin/px4"
    assert "${PX4_SITL_DIR:-./docker/no-px4}:/px4:ro" in hil["volumes"]
    assert set(hil["depends_on"]) == {"setup", "router"}


def _literal_ports(path: Path) -> list[str]:
    code = "\n".join(_strip_comment(line) for line in path.read_text().splitlines())
    return re.findall(r"(?<![-\w])(\d{4,5})(?![\w}])", re.sub(r"\$\{[^}]*\}", "", code))


def test_ports_are_configurable_and_published_on_loopback_only(compose):
    for path in (COMPOSE, OVERRIDE, HOST_NETWORK):
        assert _literal_ports(path) == [], f"hard-coded ports in {path.name}"
    for svc in compose["services"].values():
        assert "ports" not in svc  # published by docker-compose.override.yml only
    published = read_yaml_subset(OVERRIDE.read_text())["services"]
    assert list(published) == ["router"]
    assert published["router"]["ports"] == [
        "127.0.0.1:${COSIM_ZENOH_PORT:-7447}:${COSIM_ZENOH_PORT:-7447}"
    ]
    router = compose["services"]["router"]
    assert "COSIM_ZENOH_PORT" in " ".join(router["command"])
    env = {"COSIM_ZENOH_PORT": "7555"}
    assert expand(compose["services"]["body"]["environment"]["COSIM_ZENOH_CONNECT"], env) == (
        "tcp/router:7555"
    )


def test_host_network_override_keeps_every_service_on_loopback(compose):
    over = read_yaml_subset(HOST_NETWORK.read_text())
    base = {n for n, s in compose["services"].items() if "profiles" not in s}
    assert set(over["services"]) == base
    for name, svc in over["services"].items():
        assert svc["network_mode"] == "host", name
        assert "ports" not in svc
        if name not in ("setup", "router"):
            assert svc["environment"]["COSIM_ZENOH_CONNECT"] == (
                "tcp/127.0.0.1:${COSIM_ZENOH_PORT:-7447}"
            )
    assert over["services"]["setup"]["build"] == {"network": "host"}
    listen = over["services"]["router"]["command"]
    assert listen[-1] == "tcp/127.0.0.1:${COSIM_ZENOH_PORT:-7447}"
    assert over["networks"]["default"] == {"external": "true", "name": "host"}


def test_dockerfile_pins_its_base_builds_in_a_stage_and_runs_as_non_root(compose):
    text = DOCKERFILE.read_text()
    base = re.search(r"^ARG BASE_IMAGE=(\S+)$", text, re.M).group(1)
    assert re.fullmatch(r"debian:bookworm-\d{8}-slim@sha256:[0-9a-f]{64}", base), base
    args = compose["services"]["setup"]["build"]["args"]
    assert args["BASE_IMAGE"] == f"${{COSIM_BASE_IMAGE:-{base}}}"
    stages = re.split(r"^FROM ", text, flags=re.M)[1:]
    assert [s.split()[0:3] for s in stages] == [
        ["${BASE_IMAGE}", "AS", "base"],
        ["base", "AS", "build"],
        ["base", "AS", "runtime"],
    ]
    build, runtime = stages[1], stages[2]
    for tool in ("gcc", "libc6-dev", "python3-dev"):
        assert tool in build and tool not in runtime
    assert "--require-hashes" in build and "pip check" in build and "cosim fmus build" in build
    assert re.search(r"^USER cosim$", runtime, re.M)
    assert re.search(r'^ENTRYPOINT \["cosim-entrypoint"\]$', runtime, re.M)
    ignored = set((ROOT / ".dockerignore").read_text().split())
    assert {".git", ".venv", "out", "build"} <= ignored


def test_lock_pins_every_dependency_with_hashes():
    from packaging.requirements import Requirement

    pins: dict[str, tuple[str, int]] = {}
    for block in re.split(r"\n(?=\S)", LOCK.read_text()):
        m = re.match(r"^([A-Za-z0-9_.\-]+)==(\S+)", block)
        if m:
            pins[m.group(1).lower().replace("_", "-")] = (m.group(2), block.count("--hash=sha256:"))
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    for dep in deps:
        req = Requirement(dep)
        name = req.name.lower().replace("_", "-")
        assert name in pins, f"{name} is not in {LOCK.name}: regenerate it (docs/compose.md)"
        version, hashes = pins[name]
        assert req.specifier.contains(version, prereleases=True), (dep, version)
        assert hashes >= 1, f"{name}: no hash"
    assert all(h >= 1 for _, h in pins.values())


# --------------------------------------------------------------------------- entrypoint, health
def _fake_program(bin_dir: Path, name: str) -> None:
    path = bin_dir / name
    path.write_text('#!/bin/sh\nprintf "%s\\n" "$0" "$@"\n')
    path.chmod(0o755)


def _entrypoint(tmp_path: Path, *argv: str, **env: str) -> subprocess.CompletedProcess:
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir(exist_ok=True)
    _fake_program(bin_dir, "cosim")
    full = {
        "PATH": f"{bin_dir}:/usr/bin:/bin",
        "COSIM_RUN_ID_FILE": str(tmp_path / "run-id"),
        "COSIM_RESULTS_DIR": str(tmp_path / "out"),
        **env,
    }
    return subprocess.run(
        ["sh", str(ENTRYPOINT), *argv], env=full, capture_output=True, text=True, timeout=30
    )


def test_entrypoint_setup_draws_a_run_id_the_services_then_use(tmp_path):
    (tmp_path / "out").mkdir()
    ids = set()
    for _ in range(2):
        r = _entrypoint(tmp_path, "setup", COSIM_UID=str(os.getuid()), COSIM_GID=str(os.getgid()))
        assert r.returncode == 0, r.stderr
        run_id = (tmp_path / "run-id").read_text().strip()
        assert RUN_ID.match(run_id) and f"results in ./out/{run_id}" in r.stdout
        ids.add(run_id)
        node = _entrypoint(tmp_path, "cosim", "node", "--component", "body")
        assert node.stdout.split("\n")[1:-1] == ["node", "--component", "body", "--run-id", run_id]
    assert len(ids) == 2  # a new id per `up`
    run = _entrypoint(tmp_path, "cosim", "run", "quad_cube", "--distributed")
    assert run.stdout.split("\n")[-5:-1] == [
        "--run-id",
        run_id,
        "--out",
        f"{tmp_path}/out/{run_id}",
    ]
    given = _entrypoint(tmp_path, "cosim", "run", "--run-id", "mine", "--out", "x")
    assert given.stdout.split("\n")[1:-1] == ["run", "--run-id", "mine", "--out", "x"]
    other = _entrypoint(tmp_path, "cosim", "plan", "--distance", "1")
    assert other.stdout.split("\n")[1:-1] == ["plan", "--distance", "1"]


def test_entrypoint_setup_takes_a_given_run_id_and_refuses_a_bad_one(tmp_path):
    (tmp_path / "out").mkdir()
    uid = {"COSIM_UID": str(os.getuid()), "COSIM_GID": str(os.getgid())}
    assert _entrypoint(tmp_path, "setup", COSIM_RUN_ID="flight-7", **uid).returncode == 0
    assert (tmp_path / "run-id").read_text() == "flight-7\n"
    bad = _entrypoint(tmp_path, "setup", COSIM_RUN_ID="a/b", **uid)
    assert bad.returncode == 2 and "COSIM_RUN_ID must be" in bad.stderr


@pytest.mark.skipif(os.geteuid() != 0, reason="handing ./out to another uid needs root")
def test_entrypoint_setup_hands_a_root_made_out_folder_to_the_service_user(tmp_path):
    tmp_path = Path(tempfile.mkdtemp(prefix="cosim-setup-"))  # traversable by the other uid
    tmp_path.chmod(0o755)
    out = tmp_path / "out"
    out.mkdir()
    os.chown(out, 0, 0)
    r = _entrypoint(tmp_path, "setup", COSIM_UID="4242", COSIM_GID="4243")
    assert r.returncode == 0, r.stderr
    assert (out.stat().st_uid, out.stat().st_gid) == (4242, 4243)
    (out / "someone-else").write_text("")  # a used folder is never taken over
    os.chown(out, 0, 0)
    out.chmod(0o755)
    r = _entrypoint(tmp_path, "setup", COSIM_UID="4242", COSIM_GID="4243")
    assert r.returncode == 2 and "not writable by uid 4242" in r.stderr
    assert "COSIM_UID" in r.stderr and out.stat().st_uid == 0
    shutil.rmtree(tmp_path)


def test_entrypoint_stops_sitl_early_without_a_px4_build(tmp_path):
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    _fake_program(bin_dir, "flightstack")
    r = _entrypoint(
        tmp_path,
        "flightstack",
        "sitl",
        "--",
        "offboard",
        PX4_SITL_BIN=str(tmp_path / "px4/bin/px4"),
    )
    assert r.returncode == 2 and r.stdout == ""
    assert "no PX4 SITL build mounted" in r.stderr and "PX4_SITL_DIR" in r.stderr
    assert (ROOT / "docker" / "no-px4").is_dir()  # the default mount: never an empty new folder
    assert "${PX4_SITL_DIR:-./docker/no-px4}:/px4:ro" in COMPOSE.read_text()
    fake = tmp_path / "build"
    (fake / "bin").mkdir(parents=True)
    (fake / "etc" / "init.d-posix").mkdir(parents=True)
    (fake / "etc" / "init.d-posix" / "rcS").write_text("")
    _fake_program(fake / "bin", "px4")
    ok = _entrypoint(tmp_path, "flightstack", "sitl", PX4_SITL_BIN=str(fake / "bin" / "px4"))
    assert ok.returncode == 0 and ok.stdout.split("\n")[1:-1] == ["sitl"]
    argv = ["flightstack", "sitl", "--", "offboard", "--mission", "cube"]
    ok = _entrypoint(tmp_path, *argv, PX4_SITL_BIN=str(fake / "bin" / "px4"), COSIM_RUN_ID="f1")
    out = tmp_path / "out" / "f1"
    assert ok.stdout.split("\n")[1:-1] == [
        "sitl", "--workdir", f"{out}/px4", "--", "offboard", "--mission", "cube", "--out", str(out)
    ]  # fmt: skip


def _healthcheck(*argv: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(HEALTHCHECK), *argv],
        env={**os.environ, **(env or {})},
        capture_output=True,
        text=True,
        timeout=60,
    )


def test_healthcheck_says_why_it_fails():
    r = _healthcheck("nonsense")
    assert r.returncode == 2 and "usage" in r.stderr
    r = _healthcheck("node", str(os.getpid()))  # pytest is no node
    assert r.returncode == 1 and r.stderr.startswith("unhealthy: LookupError")


# --------------------------------------------------------------------------- run the commands
def _stop_all(procs) -> None:
    """SIGTERM to every process still running, then SIGKILL to any not gone within 5 s."""
    procs = list(procs)
    for p in procs:
        if p.poll() is None:
            p.terminate()
    for p in procs:
        try:
            p.wait(timeout=5)
        except subprocess.TimeoutExpired:
            p.kill()


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_service_commands_run_as_local_processes(compose, tmp_path):
    """The router, every node and the master, as processes on loopback, for a 0.1 s run; the
    health checks of the router and of each node pass while they serve."""
    from cosim.fmus.build import ensure_built

    fmu_dir = tmp_path / "fmus"
    ensure_built(str(fmu_dir))
    port = str(free_port())
    run_id = f"compose-test-{os.getpid()}"
    env_vars = {"COSIM_ZENOH_PORT": port, "COSIM_STOP_TIME": "0.1"}

    def command(name):
        cmd = argv_of(compose["services"][name], env_vars, run_id)
        cmd = [a.replace("/app/build/fmus", str(fmu_dir)) for a in cmd]
        cmd = [a.replace("/app/out", str(tmp_path / "out")) for a in cmd]
        if cmd[0] == "cosim":
            return [sys.executable, "-m", "cosim.cli", *cmd[1:]]
        if cmd[0] == "python":
            return [sys.executable, *cmd[1:]]
        return cmd

    def environment(name):
        env = dict(os.environ)
        for k, v in compose["services"][name].get("environment", {}).items():
            # the router's host name inside compose is loopback here
            env[k] = expand(v, env_vars).replace("tcp/router:", "tcp/127.0.0.1:")
        return env

    router_cmd = [a.replace("tcp/0.0.0.0:", "tcp/127.0.0.1:") for a in command("router")]
    procs = {"router": subprocess.Popen(router_cmd, stdout=subprocess.PIPE, text=True)}
    try:
        assert "listening on" in readline_within(procs["router"].stdout, 20)
        health = _healthcheck("router", str(procs["router"].pid))
        assert health.returncode == 0, health.stderr
        nodes = [n for n, s in compose["services"].items() if "entrypoint" in s]
        for name in nodes:
            procs[name] = subprocess.Popen(
                command(name), env=environment(name),
                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            )  # fmt: skip
        for name in nodes:  # each node says "ready" once its token is declared
            assert "ready" in readline_within(procs[name].stderr, 60), name
            health = _healthcheck("node", str(procs[name].pid), env=environment(name))
            assert health.returncode == 0 and name in health.stdout, health.stderr
        master = subprocess.run(
            command("master"), env=environment("master"), capture_output=True, text=True,
            timeout=120,
        )  # fmt: skip
        assert master.returncode == 0, master.stderr + shlex.join(command("master"))
        out = tmp_path / "out" / run_id
        assert (out / "results.csv").is_file() and (out / "summary.md").is_file()
        rows = (out / "results.csv").read_text().splitlines()
        assert len(rows) == 1 + 101
        # the master told the nodes to stop: they exit 0 by themselves
        deadline = time.monotonic() + 15
        for name in nodes:
            procs[name].wait(timeout=max(0.1, deadline - time.monotonic()))
            assert procs[name].returncode == 0, (name, procs[name].stderr.read())
    finally:
        _stop_all(procs.values())


def merged(base: dict, override: dict) -> dict:
    """Compose's merge of an override file: mappings merged key by key, the rest replaced."""
    out = copy.deepcopy(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = merged(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


@pytest.fixture(scope="module")
def tls_compose(compose):
    return merged(compose, read_yaml_subset(TLS.read_text()))


def test_tls_variant_gives_each_service_only_its_own_secrets(tls_compose):
    """Each service of the TLS override mounts the CA and its own certificate, key and zenoh
    config (compose secrets, from COSIM_CERTS_DIR), names that config in COSIM_ZENOH_CONFIG
    and connects to the router's TLS endpoint; the router enforces its config."""
    services = tls_compose["services"]
    secrets = tls_compose["secrets"]
    identities = [n for n, s in services.items() if "secrets" in s]
    assert sorted(identities) == sorted(["router", "master", "trajectory", "controller",
                                         "motor_1", "motor_2", "motor_3", "motor_4", "body"])
    for name in identities:
        svc = services[name]
        targets = sorted(s["target"] for s in svc["secrets"])
        assert targets == sorted(["ca.pem", f"{name}.pem", f"{name}.key", f"{name}.json5"])
        for s in svc["secrets"]:
            assert secrets[s["source"]]["file"] == "${COSIM_CERTS_DIR:-./certs}/" + s["target"]
        assert svc["environment"]["COSIM_ZENOH_CONFIG"] == f"/run/secrets/{name}.json5"
        if name != "router":
            assert svc["environment"]["COSIM_ZENOH_CONNECT"].startswith("tls/")
    assert "--zenoh-config" in services["router"]["command"]
    assert any(a.startswith("tls/") for a in services["router"]["command"])


def test_tls_variant_runs_as_local_processes(tls_compose, tmp_path):
    """The TLS override's router, nodes and master as processes on loopback, each with its own
    identity of `cosim bus certs` (the secrets' folder standing in for /run/secrets): health
    checks pass, the run is bitwise equal to a local one, run.json names the config."""
    from cosim.buscerts import write_certs
    from cosim.fmus.build import ensure_built
    from cosim.spec import load_scenario

    fmu_dir = tmp_path / "fmus"
    ensure_built(str(fmu_dir))
    port = str(free_port())
    certs = tmp_path / "certs"
    run_id = f"quad_cube-compose-tls-{os.getpid()}"  # the certificates' default: quad_cube-*
    write_certs(certs, load_scenario("quad_cube"), router=f"127.0.0.1:{port}")
    env_vars = {"COSIM_ZENOH_PORT": port, "COSIM_STOP_TIME": "0.1",
                "COSIM_ROUTER_HOST": "127.0.0.1", "COSIM_ROUTER_BIND": "127.0.0.1"}  # fmt: skip
    services = tls_compose["services"]

    def local(text: str) -> str:
        text = text.replace("/run/secrets/", f"{certs}/").replace("/app/build/fmus", str(fmu_dir))
        return text.replace("/app/out", str(tmp_path / "out"))

    def command(name):
        cmd = [local(a) for a in argv_of(services[name], env_vars, run_id)]
        if cmd[0] == "cosim":
            return [sys.executable, "-m", "cosim.cli", *cmd[1:]]
        return [sys.executable, *cmd[1:]] if cmd[0] == "python" else cmd

    def environment(name):
        env = {k: v for k, v in os.environ.items() if not k.startswith("COSIM_ZENOH_")}
        for k, v in services[name].get("environment", {}).items():
            env[k] = local(expand(v, env_vars))
        return env

    procs = {"router": subprocess.Popen(command("router"), env=environment("router"),
                                        stdout=subprocess.PIPE, text=True)}  # fmt: skip
    try:
        assert "listening on tls/127.0.0.1:" in readline_within(procs["router"].stdout, 20)
        health = _healthcheck("router", str(procs["router"].pid), env=environment("router"))
        assert health.returncode == 0, health.stderr
        nodes = [n for n, s in services.items() if "entrypoint" in s]
        for name in nodes:
            procs[name] = subprocess.Popen(
                command(name), env=environment(name),
                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            )  # fmt: skip
        for name in nodes:
            assert "ready" in readline_within(procs[name].stderr, 60), name
            health = _healthcheck("node", str(procs[name].pid), env=environment(name))
            assert health.returncode == 0 and name in health.stdout, health.stderr
        master = subprocess.run(command("master"), env=environment("master"),
                                capture_output=True, text=True, timeout=120)  # fmt: skip
        assert master.returncode == 0, master.stderr
        out = tmp_path / "out" / run_id
        record = json.loads((out / "run.json").read_text())
        assert record["bus"]["config"] == str(certs / "master.json5")
        assert record["bus"]["connect"] == [f"tls/127.0.0.1:{port}"]
        reference = tmp_path / "local"
        local_run = subprocess.run(
            [sys.executable, "-m", "cosim.cli", "run", "quad_cube", "--stop-time", "0.1",
             "--fmu-dir", str(fmu_dir), "--out", str(reference), "--no-progress", "--no-plots"],
            capture_output=True, text=True, timeout=300,
        )  # fmt: skip
        assert local_run.returncode == 0, local_run.stderr
        assert (out / "results.csv").read_bytes() == (reference / "results.csv").read_bytes()
    finally:
        _stop_all(procs.values())


# --------------------------------------------------------------------------- on a real engine
def _run(cmd: list[str], timeout: float, **kw) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, **kw)


def _engine() -> str | None:
    """None when a Docker engine answers, else why not."""
    if shutil.which("docker") is None:
        return "no docker client on PATH"
    try:
        r = _run(["docker", "version", "--format", "{{.Server.Version}}"], 30)
    except subprocess.TimeoutExpired:
        return "docker version timed out"
    if r.returncode != 0:
        return (r.stderr.strip().splitlines() or ["docker version failed"])[-1]
    return None


def compose_command() -> list[str]:
    """`docker compose` (v2) where it exists, else `docker-compose` (v1); COSIM_COMPOSE forces
    one (e.g. COSIM_COMPOSE=docker-compose on a machine that has both)."""
    forced = os.environ.get("COSIM_COMPOSE")
    if forced:
        return shlex.split(forced)
    if _run(["docker", "compose", "version"], 30).returncode == 0:
        return ["docker", "compose"]
    if shutil.which("docker-compose"):
        return ["docker-compose"]
    pytest.fail("a Docker engine answers but neither `docker compose` nor `docker-compose` exists")


@pytest.fixture(scope="module")
def engine():
    why = _engine()
    if why is not None:
        message = f"no Docker engine reachable ({why}); `.ci/docker-engine up` starts one"
        unavailable(message)  # a failure under CI=true


def _base_image_env() -> dict[str, str]:
    """COSIM_BASE_IMAGE from the environment or from what `.ci/docker-engine up` wrote."""
    if os.environ.get("COSIM_BASE_IMAGE"):
        return {"COSIM_BASE_IMAGE": os.environ["COSIM_BASE_IMAGE"]}
    state = Path(os.environ.get("COSIM_DOCKER_STATE", "/tmp/cosim-docker-engine")) / "env"
    if state.is_file():
        for line in state.read_text().splitlines():
            key, _, value = line.partition("=")
            if key == "COSIM_BASE_IMAGE" and value:
                return {key: value}
    return {}


def _csv_difference(a: Path, b: Path) -> str:
    """Where two results.csv files first differ, and the largest difference."""
    with open(a) as fa, open(b) as fb:
        ra, rb = list(csv.reader(fa)), list(csv.reader(fb))
    if ra[0] != rb[0] or len(ra) != len(rb):
        return f"header or row count differ: {len(ra)} vs {len(rb)} rows"
    worst, first = 0.0, None
    for i, (x, y) in enumerate(zip(ra[1:], rb[1:], strict=True), 1):
        for col, u, v in zip(ra[0], x, y, strict=True):
            if u != v:
                first = first or f"row {i} column {col}: {u} vs {v}"
                worst = max(worst, abs(float(u) - float(v)))
    return f"first difference {first}; largest {worst:.3g}"


@pytest.mark.docker
def test_compose_up_on_a_real_engine_matches_a_local_run(engine, tmp_path):
    """Build the image, run router + nodes + master in containers with host networking (every
    service on 127.0.0.1, the router on a free port), and compare the master's results with a
    local `cosim run` of the same scenario: bitwise equal; every container exits 0."""
    _compose_up_matches_local(tmp_path, os.environ.get("COSIM_CHECK_STOP_TIME", "34"))


@pytest.mark.docker
def test_compose_tls_up_on_a_real_engine_matches_a_local_run(engine, tmp_path):
    """The same with docker/compose.tls.yml: every service with its own identity of `cosim bus
    certs` as compose secrets, mutual TLS on loopback, the router enforcing the access control;
    bitwise equal to a local run (a shorter mission: the plain check covers the whole one)."""
    from cosim.buscerts import write_certs
    from cosim.spec import load_scenario

    port = free_port()
    certs = tmp_path / "certs"
    write_certs(certs, load_scenario("quad_cube"), router=f"127.0.0.1:{port}")
    uid, gid = _service_ids()
    if os.getuid() == 0:  # the services' user reads its key (0600 stays)
        for path in [certs, *certs.iterdir()]:
            os.chown(path, uid, gid)
    env = {"COSIM_CERTS_DIR": str(certs), "COSIM_ROUTER_BIND": "127.0.0.1",
           "COSIM_ROUTER_HOST": "127.0.0.1", "COSIM_ZENOH_PORT": str(port)}  # fmt: skip
    record = _compose_up_matches_local(
        tmp_path, os.environ.get("COSIM_CHECK_TLS_STOP_TIME", "4"), extra=[TLS], env_extra=env
    )
    assert record["bus"]["config"] == "/run/secrets/master.json5"
    assert record["bus"]["connect"] == [f"tls/127.0.0.1:{port}"]


def _service_ids() -> tuple[int, int]:
    """The ids the services run as: the caller's; under root the image's non-root user."""
    uid = os.getuid() or 1000
    gid = os.getgid() if os.getuid() else 1000
    return uid, gid


def _compose_up_matches_local(tmp_path: Path, stop_time: str, extra=(), env_extra=None) -> dict:
    """Build, `up ... master` with host networking (and the ``extra`` override files), every
    container exits 0, the results bitwise equal to a local run; returns run.json."""
    compose_cmd = compose_command()
    project = f"cosimcheck{os.getpid()}"
    image = f"cosim-smooth:check-{os.getpid()}"
    out = tmp_path / "out"
    out.mkdir()  # the caller's: setup hands it to COSIM_UID when that is another user
    uid, gid = _service_ids()
    labels = tmp_path / "labels.yml"  # marks what the check makes (.ci/docker-engine down)
    services = read_yaml_subset(COMPOSE.read_text())["services"]
    mark = f'      {CHECK_LABEL}: "{project}"\n'
    text = "services:\n"
    for name, svc in services.items():
        if "profiles" not in svc:
            text += f"  {name}:\n    labels:\n{mark}"
            if "build" in svc:
                text += f"    build:\n      labels:\n  {mark}"
    labels.write_text(text)
    env = {
        **os.environ,
        **_base_image_env(),
        "COSIM_IMAGE": image,
        "COSIM_ZENOH_PORT": str(free_port()),
        "COSIM_STOP_TIME": stop_time,
        "COSIM_OUT_DIR": str(out),
        "COSIM_UID": str(uid),
        "COSIM_GID": str(gid),
        **(env_extra or {}),
    }
    env.pop("COSIM_RUN_ID", None)
    files = ["-f", str(COMPOSE), "-f", str(HOST_NETWORK)]
    for override in extra:
        files += ["-f", str(override)]
    files += ["-f", str(labels)]
    base = [*compose_cmd, "--project-directory", str(ROOT), *files, "-p", project]
    log = tmp_path / "compose.log"
    timings = {}

    def compose(*args, timeout=900.0, check=True):
        t0 = time.monotonic()
        r = _run([*base, *args], timeout, env=env, cwd=ROOT)
        timings[args[0]] = time.monotonic() - t0
        with open(log, "a") as f:
            f.write(f"$ {shlex.join(args)}\n{r.stdout}{r.stderr}\n")
        if check and r.returncode != 0:
            tail = "\n".join((r.stdout + r.stderr).splitlines()[-30:])
            pytest.fail(f"{shlex.join(args)} exited {r.returncode}:\n{tail}")
        return r

    try:
        compose("build")
        up = compose("up", "--exit-code-from", "master", "master", check=False)
        compose("stop", "--timeout", "20")  # the router, which outlives the master
        ids = compose("ps", "-a", "-q").stdout.split()
        states = json.loads(_run(["docker", "inspect", *ids], 60).stdout)
        report = {
            s["Name"].lstrip("/"): (s["State"]["ExitCode"], s["RestartCount"]) for s in states
        }
        assert up.returncode == 0, f"up exited {up.returncode}: {log.read_text()[-3000:]}"
        assert len(report) == 2 + 1 + 7, report  # setup, router, master, seven nodes
        assert all(code == 0 and restarts == 0 for code, restarts in report.values()), report

        runs = [p for p in out.iterdir() if p.is_dir()]
        assert len(runs) == 1 and RUN_ID.match(runs[0].name), runs
        result = runs[0]
        for path in [result, *result.iterdir()]:
            st = path.stat()
            assert (st.st_uid, st.st_gid) == (uid, gid), path  # owned by the caller's ids
            assert not st.st_mode & stat.S_IWOTH, path
        record = json.loads((result / "run.json").read_text())
        assert (record["status"], record["mode"]) == ("ok", "distributed"), record["error"]

        reference = tmp_path / "local"
        local = _run(
            [sys.executable, "-m", "cosim.cli", "run", "quad_cube", "--stop-time", stop_time,
             "--run-id", "local-reference", "--out", str(reference), "--no-progress",
             "--no-plots"],
            900,
        )  # fmt: skip
        assert local.returncode == 0, local.stderr
        same = (result / "results.csv").read_bytes() == (reference / "results.csv").read_bytes()
        assert same, _csv_difference(result / "results.csv", reference / "results.csv")
        rows = len((result / "results.csv").read_text().splitlines()) - 1
        assert rows == round(float(stop_time) / 0.001) + 1
        print(
            f"\ncompose check ({' '.join(compose_cmd)}): build {timings['build']:.0f} s, "
            f"up {timings['up']:.0f} s, status {record['status']}, {rows} rows, real-time "
            f"factor {float(stop_time) / record['wall_time']:.2f}, bitwise equal to a local run"
        )
        return record
    finally:
        compose(
            "down", "--volumes", "--remove-orphans", "--timeout", "20", timeout=300, check=False
        )
        _run(["docker", "image", "rm", "--no-prune", image], 120)


def test_entrypoint_gives_hil_its_run_folder_and_its_sensor_setting(tmp_path):
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    _fake_program(bin_dir, "flightstack")
    (tmp_path / "run-id").write_text("R7\n")
    fake = tmp_path / "build"
    (fake / "bin").mkdir(parents=True)
    (fake / "etc" / "init.d-posix").mkdir(parents=True)
    (fake / "etc" / "init.d-posix" / "rcS").write_text("")
    (fake / "bin" / "px4").write_text("#!/bin/sh\n")
    (fake / "bin" / "px4").chmod(0o755)
    px4 = {"PX4_SITL_BIN": str(fake / "bin" / "px4")}
    hil = _entrypoint(tmp_path, "flightstack", "hil", "--nice", "3", "--", "offboard",
                      COSIM_HIL_SENSORS="perfect", **px4)  # fmt: skip
    assert hil.returncode == 0, hil.stderr
    assert hil.stdout.split("\n")[1:-1] == ["hil", "--out", f"{tmp_path}/out/R7", "--sensors",
                                            "perfect", "--nice", "3", "--", "offboard"]  # fmt: skip
    given = _entrypoint(tmp_path, "flightstack", "hil", "--sensors", "default", "--out", "x",
                        COSIM_HIL_SENSORS="perfect", **px4)  # fmt: skip
    assert given.stdout.split("\n")[1:-1] == ["hil", "--sensors", "default", "--out", "x"]
    node = _entrypoint(tmp_path, "cosim", "node", "--component", "body", COSIM_HIL_SENSORS="x")
    assert node.returncode == 0 and "--set" not in node.stdout  # only hil reads the setting
    bad = _entrypoint(tmp_path, "flightstack", "hil", COSIM_HIL_SENSORS="noisy", **px4)
    assert bad.returncode == 2 and "COSIM_HIL_SENSORS must be default or perfect" in bad.stderr
    missing = _entrypoint(tmp_path, "flightstack", "hil", PX4_SITL_BIN=str(tmp_path / "none"))
    assert missing.returncode == 2 and "no PX4 SITL build mounted" in missing.stderr
