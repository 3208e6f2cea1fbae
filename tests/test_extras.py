"""The core install and its extras (cosim/_extras.py, pyproject.toml, docs/install.md).

A subprocess hides every package of every extra behind a meta-path finder that refuses them
(as if only the core were installed), runs the core's commands on a small scenario, and runs
each command that needs an extra: one line on stderr, ``install cosim-smooth[<extra>] for
this``, exit code 2. The sdist is built from this tree and must hold no build artefact.
"""

from __future__ import annotations

import json
import pathlib
import re
import shutil
import subprocess
import sys
import tarfile
import textwrap
import tomllib

import pytest

from cosim._extras import EXTRAS, MissingExtra, hint, need

ROOT = pathlib.Path(__file__).resolve().parent.parent
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
#: the top-level import names of every extra's packages (what the finder refuses)
BLOCKED = ("dask", "distributed", "pyarrow", "mavsdk", "pymavlink", "jsbsim", "cryptography",
           "foxglove", "mcap", "mcap_protobuf", "rosbags")  # fmt: skip


def _name(requirement: str) -> str:
    """The distribution name of a requirement, extras kept: ``dask[distributed]>=1`` ->
    ``dask[distributed]``."""
    return re.match(r"[A-Za-z0-9_.\-]+(\[[^\]]*\])?", requirement.strip()).group(0).lower()


def test_extras_are_those_of_pyproject():
    optional = PYPROJECT["project"]["optional-dependencies"]
    for extra, packages in EXTRAS.items():
        assert tuple(_name(r) for r in optional[extra]) == packages, extra
    assert set(optional) == set(EXTRAS) | {"all", "test"}
    assert optional["all"] == [f"cosim-smooth[{','.join(EXTRAS)}]"]
    assert "cosim-smooth[all]" in optional["test"]
    core = {_name(r).partition("[")[0] for r in PYPROJECT["project"]["dependencies"]}
    extra_packages = {p.partition("[")[0] for ps in EXTRAS.values() for p in ps}
    assert not core & extra_packages, core & extra_packages
    # each package listed once (pyarrow was listed twice)
    assert len(core) == len(PYPROJECT["project"]["dependencies"])


def test_metadata_license_and_wheel_tag():
    project = PYPROJECT["project"]
    assert project["license"] == "MIT"  # an SPDX expression, not the deprecated table
    assert project["license-files"] == ["LICENSE"]
    assert (ROOT / "LICENSE").read_text().startswith("MIT License\n")
    assert PYPROJECT["tool"]["distutils"]["bdist_wheel"]["py_limited_api"] == "cp311"
    requires = PYPROJECT["build-system"]["requires"]
    assert "setuptools>=77" in requires  # PEP 639 license metadata


def test_need_names_the_extra_in_one_line():
    assert need("json", "tls") is json
    with pytest.raises(MissingExtra) as info:
        need("cosim_no_such_module.sub", "px4")
    assert (
        str(info.value)
        == "cosim_no_such_module is not installed: install cosim-smooth[px4] for this"
    )
    with pytest.raises(MissingExtra, match=r"^foxglove-sdk is not installed: install "
                       r"cosim-smooth\[mcap\] for this$"):  # fmt: skip
        need("foxglove_no_such", "mcap", "foxglove-sdk")
    assert isinstance(info.value, ValueError)  # the command lines' exit code 2
    with pytest.raises(KeyError, match="unknown extra"):
        hint("pyarrow")


def test_need_reraises_a_broken_package(tmp_path, monkeypatch):
    """A package that is there but imports a missing module of its own is not a missing
    extra: its own error is raised."""
    (tmp_path / "cosim_broken_pkg.py").write_text("import cosim_no_such_dependency\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(ModuleNotFoundError, match="cosim_no_such_dependency"):
        need("cosim_broken_pkg", "tls")
    sys.modules.pop("cosim_broken_pkg", None)


#: run in a subprocess: the finder, then each command line in this process; prints JSON
DRIVER = textwrap.dedent(
    """
    import contextlib, io, json, sys, time

    BLOCKED = set(sys.argv[1].split(","))

    class Refuse:
        "A meta-path finder: the packages of the extras are not installed."
        @staticmethod
        def find_spec(name, path=None, target=None):
            if name.partition(".")[0] in BLOCKED:
                raise ModuleNotFoundError(f"No module named {name!r}", name=name)
            return None

    sys.meta_path.insert(0, Refuse)
    sys._cosim_no_hard_exit = True
    from cosim.cli import main as cosim
    from flightstack.cli import main as flightstack

    out = []
    for line in json.loads(sys.argv[2]):
        prog, argv = line[0], line[1:]
        stdout, stderr = io.StringIO(), io.StringIO()
        t0 = time.monotonic()
        with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
            try:
                rc = (cosim if prog == "cosim" else flightstack)(argv)
            except SystemExit as exc:
                rc = exc.code
        out.append({"argv": line, "rc": rc, "stdout": stdout.getvalue(),
                    "stderr": stderr.getvalue(), "seconds": time.monotonic() - t0})
    loaded = sorted(m for m in sys.modules if m.partition(".")[0] in BLOCKED)
    print(json.dumps({"results": out, "loaded": loaded}))
    """
)


def _drive(commands, tmp_path) -> dict:
    """``commands`` run in one subprocess with the extras refused; the environment as the
    session's (tests/conftest.py: the FMU cache and the built FMUs shared by the session)."""
    proc = subprocess.run(
        [sys.executable, "-c", DRIVER, ",".join(BLOCKED), json.dumps(commands)],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.splitlines()[-1])


def test_core_runs_and_each_extra_is_named(tmp_path):
    run = tmp_path / "out" / "crane"
    fence = ["--scale", "0.1", "--takeoff-altitude", "2"]
    commands = [
        # the core: plan, a small scenario, a report of it, a mission checked for a flight
        [
            "cosim",
            "plan",
            "--distance",
            "1",
            "--velocity",
            "0.5",
            "--acceleration",
            "0.5",
            "--jerk",
            "2",
            "--period",
            "0.1",
        ],
        [
            "cosim",
            "run",
            "crane_smooth",
            "--stop-time",
            "0.3",
            "--publish-every",
            "0",
            "--out",
            str(run),
        ],
        ["cosim", "report", str(run)],
        ["flightstack", "offboard", "--mission", "cube", *fence, "--check-only"],
        # what needs an extra: (the commands, the extra it names)
        ["cosim", "sweep", "motor_resistance", "--out", str(tmp_path / "sweep")],
        [
            "cosim",
            "run",
            "crane_smooth",
            "--stop-time",
            "0.3",
            "--format",
            "parquet",
            "--publish-every",
            "0",
            "--out",
            str(tmp_path / "out" / "parquet"),
        ],
        [
            "cosim",
            "run",
            "crane_smooth",
            "--stop-time",
            "0.3",
            "--format",
            "mcap",
            "--publish-every",
            "0",
            "--out",
            str(tmp_path / "out" / "mcap"),
        ],
        ["cosim", "export", "mcap", str(run)],
        [
            "cosim",
            "run",
            "quad_cube_jsbsim",
            "--stop-time",
            "0.1",
            "--publish-every",
            "0",
            "--out",
            str(tmp_path / "out" / "jsbsim"),
        ],
        ["cosim", "bus", "certs", str(tmp_path / "certs")],
        ["flightstack", "offboard", "--mission", "cube", *fence, "--out", str(tmp_path / "fl")],
        ["flightstack", "sitl", "--", "offboard", "--mission", "cube", *fence],
        ["flightstack", "hil", "--out", str(tmp_path / "hil")],
    ]
    expected = [None] * 4 + ["sweep", "parquet", "mcap", "mcap", "jsbsim", "tls", "px4",
                             "px4", "px4"]  # fmt: skip
    answer = _drive(commands, tmp_path)
    for result, extra in zip(answer["results"], expected, strict=True):
        argv, lines = " ".join(result["argv"]), result["stderr"].splitlines()
        if extra is None:
            assert result["rc"] == 0, (argv, result["stderr"][-2000:])
            continue
        assert result["rc"] == 2, (argv, result["rc"], result["stderr"][-2000:])
        assert len(lines) == 1 and lines[0].endswith(f": {hint(extra)}"), (argv, lines)
        assert lines[0].startswith(f"{' '.join(result['argv'][:2])}: error: "), lines
    assert (run / "results.csv").is_file() and (run / "run.json").is_file()
    # refused before anything was written
    assert not (tmp_path / "certs").exists() and not (tmp_path / "out" / "parquet").exists()
    assert answer["loaded"] == []  # the finder was asked, nothing of an extra got in


#: what a build leaves in the tree (.gitignore): planted in the copy the sdist is built from
ARTEFACTS = ("cosim/_core.abi3.so", "cosim/_core.c", "cosim/_core_digest.py",
             "cosim/_rowformat.abi3.so", "cosim/_rowformat.c", "fmus/bldc_motor/bldc_motor.o",
             "fmus/_prebuilt/linux64/crane.so", "fmus/_prebuilt/linux64/DIGEST",
             "build/lib/cosim/__init__.py", "build/fmus/crane.fmu")  # fmt: skip


def test_sdist_holds_no_build_artefact(tmp_path):
    """The sdist of a copy of this tree in which a build left its artefacts: the sources only
    (MANIFEST.in)."""
    pytest.importorskip("setuptools", minversion="77")  # the [test] extra's
    src = tmp_path / "src"
    skip = {".git", ".venv", "out", "build", "__pycache__", ".hypothesis", ".pytest_cache",
            ".ruff_cache"}  # fmt: skip
    built = (".egg-info", ".so", ".o", ".fmu")
    shutil.copytree(
        ROOT, src, ignore=lambda _d, ns: [n for n in ns if n in skip or n.endswith(built)]
    )
    for rel in ARTEFACTS:
        (src / rel).parent.mkdir(parents=True, exist_ok=True)
        (src / rel).write_bytes(b"built\n")
    code = ("import sys; from setuptools import build_meta; "
            "print(build_meta.build_sdist(sys.argv[1]))")  # fmt: skip
    proc = subprocess.run([sys.executable, "-c", code, str(tmp_path)], cwd=src,
                          capture_output=True, text=True, timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    with tarfile.open(tmp_path / proc.stdout.split()[-1]) as tar:
        names = [n.partition("/")[2] for n in tar.getnames()]
    bad = [n for n in names if n in ARTEFACTS or n.endswith((".so", ".o", ".pyc", ".fmu"))
           or n.startswith(("build/", "fmus/_prebuilt/", "out/"))]  # fmt: skip
    assert bad == []
    # fmus/ holds C sources only (no import package), not the C test drivers nor test FMUs
    tests = ("fmus/tests/", "fmus/testmodels/", "cosim/csrc/tests/", "cosim/fmus/testmodels/")
    assert [n for n in names if n.startswith(tests)] == []
    assert [n for n in names if n.startswith("fmus/") and n.endswith(".py")] == []
    for needed in ("LICENSE", "setup.py", "pyproject.toml", "cosim/_core_build.py",
                   "fmus/bldc_motor/bldc_motor.c", "cosim/csrc/rowformat.c",
                   "cosim/fmus/build.py", "fmus/table/example.csv"):  # fmt: skip
        assert needed in names, needed
