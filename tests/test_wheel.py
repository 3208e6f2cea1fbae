"""The wheel as a user gets it (issue 40.4; docs/install.md, "The wheel and the sdist").

A copy of this tree is built into a wheel (``pip wheel``; with ``COSIM_REUSE_PREBUILT=1`` the
FMU binaries of the editable install's in-place build are taken when built from the same
sources, see setup.py), repaired by ``auditwheel`` into a manylinux wheel, and installed with
its core dependencies, from the package index pip is configured with, into a clean virtual
environment. That environment has no C compiler: PATH is its own ``bin/`` only and
``CC=false``. From another folder, ``cosim run`` (the default scenario) and ``cosim plan``
must work; nothing but ``out/`` and the plot asked for may appear in that folder, the FMUs go
to the user cache, built from the wheel's prebuilt binaries (a compiled fallback would fail).
"""

from __future__ import annotations

import os
import platform
import re
import shutil
import subprocess
import sys
import time
import zipfile
from pathlib import Path
from types import SimpleNamespace

import pytest
from conftest import unavailable

from cosim import _csources

ROOT = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent
#: what a wheel build does not need of the checkout (top level), and never anywhere
TOP_SKIP = {".git", ".venv", "out", "build", "dist", "tests", "benchmarks", "docs", "examples",
            "docker", ".ci"}  # fmt: skip
SKIP = {"__pycache__", ".hypothesis", ".pytest_cache", ".ruff_cache"}
#: the README's plan and the default scenario's FMU kinds
PLAN = ["plan", "--distance", "10", "--velocity", "5", "--acceleration", "3", "--jerk", "10",
        "--settling-time", "0.05", "--plot", "plan.png"]  # fmt: skip
#: a requirement pip could not find: the package index is not there (not the wheel's fault)
NO_INDEX = re.compile(r"No matching distribution|Could not find a version|NewConnectionError")

pytestmark = [
    # the fixture's build and environment are shared by the tests of this file: one worker
    pytest.mark.xdist_group("wheel"),
    pytest.mark.skipif(
        not (sys.platform == "linux" and platform.machine() == "x86_64"),
        reason="the manylinux wheel is built and checked on Linux x86-64",
    ),
]


def _ignore(folder: str, names: list[str]) -> list[str]:
    """What the copy the wheel is built from leaves out: the checkout's build artefacts but
    the FMU binaries of its in-place build (``fmus/_prebuilt``, reused when current)."""
    here = Path(folder)
    skip = [n for n in names if n in SKIP or n.endswith((".egg-info", ".fmu"))]
    if here == ROOT:
        skip += [n for n in names if n in TOP_SKIP]
    if "_prebuilt" not in here.parts:
        skip += [n for n in names if n.endswith((".so", ".o"))]
    return skip


def _run(cmd, what: str, **kwargs) -> subprocess.CompletedProcess:
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600, **kwargs)
    assert proc.returncode == 0, f"{what}: rc {proc.returncode}\n{proc.stderr[-4000:]}"
    return proc


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """The repaired wheel and the clean environment it is installed in (removed afterwards:
    the environment is about 500 MB)."""
    auditwheel, patchelf = BIN / "auditwheel", BIN / "patchelf"
    for tool in (auditwheel, patchelf):
        if not tool.is_file():
            unavailable(f"{tool.name} is not installed (the [test] extra: the manylinux repair)")
    base = tmp_path_factory.mktemp("wheel")
    try:
        seconds = {}
        src = base / "src"
        t0 = time.monotonic()
        shutil.copytree(ROOT, src, ignore=_ignore)
        env = {**os.environ, "COSIM_REUSE_PREBUILT": "1"}
        pip = [sys.executable, "-m", "pip", "--no-cache-dir", "--disable-pip-version-check"]
        _run([*pip, "wheel", "-q", "--no-deps", "--no-build-isolation", "-w", str(base / "dist"),
              str(src)], "pip wheel", cwd=base, env=env)  # fmt: skip
        (built,) = (base / "dist").glob("*.whl")
        seconds["build"] = time.monotonic() - t0
        t0 = time.monotonic()
        # auditwheel runs patchelf from PATH
        repair_env = {**os.environ, "PATH": f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}"}
        repair = _run([str(auditwheel), "repair", "-w", str(base / "repaired"), str(built)],
                      "auditwheel repair", env=repair_env)  # fmt: skip
        (wheel,) = (base / "repaired").glob("*.whl")
        seconds["repair"] = time.monotonic() - t0
        t0 = time.monotonic()
        venv = base / "venv"
        _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], "python -m venv")
        python = venv / "bin" / "python"
        proc = subprocess.run([*pip, "--python", str(python), "install", "-q", "--no-compile",
                               str(wheel)], capture_output=True, text=True,
                              timeout=600)  # fmt: skip
        if proc.returncode != 0 and NO_INDEX.search(proc.stderr):
            unavailable(f"the wheel's dependencies are not on the package index pip is "
                        f"configured with: {proc.stderr.strip().splitlines()[-1]}")  # fmt: skip
        assert proc.returncode == 0, proc.stderr[-4000:]
        seconds["install"] = time.monotonic() - t0
        yield SimpleNamespace(
            base=base,
            src=src,
            built=built,
            wheel=wheel,
            venv=venv,
            repair_log=repair.stdout + repair.stderr,
            seconds=seconds,
        )
    finally:
        shutil.rmtree(base, ignore_errors=True)


def test_the_wheel_is_manylinux_abi3_without_a_generic_package(installed):
    name = installed.wheel.name
    assert re.fullmatch(r"cosim_smooth-[\d.]+-cp311-abi3-manylinux_2_\d+_x86_64\.whl", name), name
    with zipfile.ZipFile(installed.wheel) as z:
        names = z.namelist()
    tops = {n.split("/")[0] for n in names}
    dist_info = {t for t in tops if t.endswith(".dist-info")}
    # two import packages with the project's names: no top-level fmus, nothing grafted in
    # (cosim_smooth.libs/: its binaries need only libc and libm)
    assert tops - dist_info == {"cosim", "flightstack"}, tops
    assert not [n for n in names if n.startswith("cosim/fmus/testmodels/") or "/tests/" in n]
    csrc = installed.src / "fmus"
    shipped = {str(p.relative_to(csrc)) for p in _csources.wheel_files(csrc)}
    carried = {n.removeprefix("cosim/fmus/") for n in names
               if n.startswith("cosim/fmus/") and n.endswith((".c", ".h", ".csv"))
               and not n.startswith("cosim/fmus/_prebuilt/")}  # fmt: skip
    assert carried == shipped
    prebuilt = f"cosim/fmus/_prebuilt/{_csources.fmi_platform()}/"
    for kind in _csources.FMU_SOURCES:
        for folder in ("", "fmi3/"):
            assert f"{prebuilt}{folder}{_csources.binary_name(kind)}" in names, (kind, folder)
    with zipfile.ZipFile(installed.wheel) as z:
        assert z.read(f"{prebuilt}DIGEST").decode().strip() == _csources.digest(csrc)
    for ext in ("_core", "_rowformat", "_planfast"):
        assert f"cosim/{ext}.abi3.so" in names, ext


def test_the_installed_wheel_runs_from_another_folder_without_a_compiler(installed):
    base, venv = installed.base, installed.venv
    path = str(venv / "bin")
    assert shutil.which("cc", path=path) is None and shutil.which("gcc", path=path) is None
    (base / "home").mkdir()
    here = base / "elsewhere"
    here.mkdir()
    env = {"PATH": path, "HOME": str(base / "home"), "CC": "false", "CXX": "false",
           "LANG": "C.UTF-8", "TMPDIR": os.environ.get("TMPDIR", "/tmp"),
           "COSIM_CACHE_DIR": str(base / "cache")}  # fmt: skip

    def run(*argv: str) -> subprocess.CompletedProcess:
        return _run(list(argv), " ".join(argv[:2]), cwd=here, env=env)

    where = run("python", "-c", "import importlib.util, cosim._csources as c; "
                "print(importlib.util.find_spec('fmus')); print(c.FMUS)")  # fmt: skip
    lines = where.stdout.splitlines()
    assert lines[0] == "None"  # no top-level fmus
    site = venv / "lib" / f"python{sys.version_info[0]}.{sys.version_info[1]}" / "site-packages"
    assert Path(lines[1]) == site / "cosim" / "fmus"
    t0 = time.monotonic()
    run("cosim", "run")  # the README's first command: the default scenario
    installed.seconds["run"] = time.monotonic() - t0
    (folder,) = (here / "out").iterdir()
    for produced in ("results.csv", "run.json", "summary.md"):
        assert (folder / produced).is_file(), produced
    plan = run("cosim", *PLAN)
    assert "plan.png" in plan.stdout
    assert (here / "plan.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in here.iterdir()) == ["out", "plan.png"]
    # the FMUs in the user cache, zipped from the wheel's binaries (none compiled: no .binaries)
    built = [p for p in (base / "cache" / "built").iterdir() if p.is_dir()]
    assert len(built) == 1 and list(built[0].glob("*.fmu"))
    assert not (built[0] / ".binaries").exists()
    print("seconds:", {k: round(v, 1) for k, v in installed.seconds.items()})
