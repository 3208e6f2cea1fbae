"""Build hook for the C99 code: everything else is in pyproject.toml.

cffi compiles ``fmus/<model>/*.c`` into the extension ``cosim._core`` (API mode) during
``pip install`` (plain or ``-e``); see ``cosim/_core_build.py``; and ``cosim/csrc/rowformat.c``
into ``cosim._rowformat`` (the results' CSV rows; see ``cosim/_rowformat_build.py``);
``cosim/csrc/planfast.c`` into ``cosim._planfast`` (the planner's common case in one call; see
``cosim/_planfast_build.py``). The same
build then compiles the binaries of the native FMUs (the FMI 2.0 layer ``fmus/fmi2/`` over each
model, and its FMI 3.0 front end ``fmus/fmi3/``) with the same compiler and flags, plus
``-fvisibility=hidden``, into ``_prebuilt/<platform>/`` (FMI 3.0: ``.../fmi3/``) of the C
sources' folder, where ``cosim fmus build`` takes them from (``cosim/fmus/build.py``), and the
planner's public C library into ``_prebuilt/<platform>/capi/`` (``cosim/_capi_build.py``;
``python -m cosim.capi``).

The C sources' folder is ``fmus/`` of the checkout for an editable install; a wheel carries
no top-level ``fmus``: ``build_py`` copies the C sources a wheel needs
(``cosim._csources.wheel_files``) into its ``cosim/fmus/``, beside the Python modules of
``cosim.fmus``, and the binaries go to ``cosim/fmus/_prebuilt/`` there
(``cosim._csources.c_root`` finds either).

With ``COSIM_REUSE_PREBUILT=1`` a wheel build that finds ``fmus/_prebuilt/<platform>/`` of an
earlier in-place build (an editable install) made from the same C sources and build scripts
(its ``BUILD`` stamp: the digest of the C sources, ``cosim/_csources.py`` and
``cosim/_capi_build.py``) copies those binaries instead of compiling them again (the same
compiler is then assumed: tests/test_wheel.py, after the editable install of CI); without it,
or when the stamp differs, they are compiled.
"""

import hashlib
import importlib.util
import os
import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_ext import build_ext
from setuptools.command.build_py import build_py

ROOT = Path(__file__).resolve().parent
#: the C sources of the checkout (or of the unpacked sdist)
FMUS = ROOT / "fmus"


def _load(name: str, path: Path):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


_csources = _load("_csources", ROOT / "cosim" / "_csources.py")


def _build_stamp() -> str:
    """What the FMU binaries and the C library are made from: the C sources' digest and the
    scripts that compile them (flags, source lists)."""
    h = hashlib.sha256(_csources.digest(FMUS).encode())
    for script in ("_csources.py", "_capi_build.py"):
        h.update((ROOT / "cosim" / script).read_bytes())
    return h.hexdigest()


class BuildPyWithCSources(build_py):
    """``build_py`` that also puts the C sources a wheel needs into its ``cosim/fmus/``."""

    def run(self):
        super().run()
        if getattr(self, "editable_mode", False):
            return  # an editable install reads them in the checkout's fmus/
        dest = Path(self.build_lib) / "cosim" / "fmus"
        for path in _csources.wheel_files(FMUS):
            target = dest / path.relative_to(FMUS)
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(path, target)


class BuildExtAndFmuBinaries(build_ext):
    """``build_ext`` that also compiles the FMU binaries (or reuses those of an in-place build
    of the same sources)."""

    def run(self):
        super().run()
        inplace = self.inplace or getattr(self, "editable_mode", False)
        base = FMUS if inplace else Path(self.build_lib) / "cosim" / "fmus"
        dest = base / "_prebuilt" / _csources.fmi_platform()
        stamp = _build_stamp()
        done = FMUS / "_prebuilt" / _csources.fmi_platform()
        if (not inplace and os.environ.get("COSIM_REUSE_PREBUILT") == "1"
                and (done / "BUILD").is_file() and (done / "BUILD").read_text().strip() == stamp):
            shutil.copytree(done, dest, dirs_exist_ok=True)
            print(f"FMU binaries and C library: copied from {done} (built from the same sources)")
            return
        temp = Path(self.build_temp) / "fmu_binaries"
        for kind in _csources.FMU_SOURCES:
            out = dest / _csources.binary_name(kind)
            _csources.compile_fmu_binary(kind, out, temp, compiler=self.compiler, root=FMUS)
            out = dest / "fmi3" / _csources.binary_name(kind)
            _csources.compile_fmu_binary(kind, out, temp, compiler=self.compiler, root=FMUS,
                                         fmi_version=3)  # fmt: skip
        (dest / "DIGEST").write_text(_csources.digest(FMUS) + "\n")
        # the planner's public C library (cosim/_capi_build.py; found by cosim.capi)
        if not _csources.fmi_platform().startswith("win"):
            capi_build = _load("_capi", ROOT / "cosim" / "_capi_build.py")
            capi_build.build(dest / "capi", Path(self.build_temp), compiler=self.compiler)
        (dest / "BUILD").write_text(stamp + "\n")


_planfast_build = _load("_pfb", ROOT / "cosim" / "_planfast_build.py")

setup(
    cffi_modules=["cosim/_core_build.py:ffibuilder", "cosim/_rowformat_build.py:ffibuilder"],
    # the planner's one-call module (cosim/csrc/planfast.c; cosim/_planfast_build.py)
    ext_modules=[_planfast_build.extension()],
    cmdclass={"build_py": BuildPyWithCSources, "build_ext": BuildExtAndFmuBinaries},
)
