"""Build of ``cosim._planfast`` (``cosim/csrc/planfast.c``): the planner's common case in one
C call from Python, over the same C sources as the cffi core (``fmus/trajectory/windows.c``,
``cascade.c``, ``fmus/common/cosim_model.c``), with the project's C flags.

``setup.py`` lists :func:`extension` among its extension modules (``pip install``, plain or
``-e``); ``python cosim/_core_build.py`` rebuilds it in place with the cffi core. The module
carries the digest of the files of ``fmus/`` it is compiled from (:func:`digest`); the planner
uses it only while those files are unchanged, so a stale build is never used
(cosim/trajectory/smooth.py).
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

#: relative to the project root (setup.py runs there)
SOURCES = [
    "cosim/csrc/planfast.c",
    "fmus/common/cosim_model.c",
    "fmus/trajectory/cascade.c",
    "fmus/trajectory/windows.c",
]
#: the files of fmus/ the module is compiled from (its digest)
FMUS_FILES = [
    "common/cosim_model.c",
    "common/cosim_model.h",
    "trajectory/cascade.c",
    "trajectory/windows.c",
    "trajectory/trajectory.h",
]


def digest(root: Path = ROOT / "fmus") -> str:
    """SHA-256 over the names and contents of :data:`FMUS_FILES` under ``root``."""
    h = hashlib.sha256()
    for name in FMUS_FILES:
        h.update(name.encode() + b"\0" + (root / name).read_bytes() + b"\0")
    return h.hexdigest()


def extension():
    """The setuptools ``Extension`` of ``cosim._planfast``."""
    from setuptools import Extension

    spec = importlib.util.spec_from_file_location("_csources", ROOT / "cosim" / "_csources.py")
    _csources = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(_csources)
    return Extension(
        "cosim._planfast",
        sources=SOURCES,
        include_dirs=["fmus"],
        define_macros=[("COSIM_PLANFAST_DIGEST", f'"{digest()}"')],
        extra_compile_args=_csources.CFLAGS,
        libraries=[] if os.name == "nt" else ["m"],
        py_limited_api=True,
        depends=[str(p.relative_to(ROOT)) for p in _csources.c_files(ROOT / "fmus")],
    )


def build_inplace() -> None:
    """Compile ``cosim/_planfast*.so`` in place (temporary objects under ``build/``)."""
    from setuptools import Distribution
    from setuptools.command.build_ext import build_ext

    cwd = os.getcwd()
    os.chdir(ROOT)
    try:
        dist = Distribution({"ext_modules": [extension()], "script_name": "setup.py"})
        cmd = build_ext(dist)
        cmd.inplace = True
        cmd.force = True
        cmd.ensure_finalized()
        cmd.run()
    finally:
        os.chdir(cwd)


if __name__ == "__main__":
    build_inplace()
