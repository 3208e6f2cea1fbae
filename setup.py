"""Build hook for the C99 code: everything else is in pyproject.toml.

cffi compiles ``fmus/<model>/*.c`` into the extension ``cosim._core`` (API mode) during
``pip install`` (plain or ``-e``); see ``cosim/_core_build.py``; and ``cosim/csrc/rowformat.c``
into ``cosim._rowformat`` (the results' CSV rows; see ``cosim/_rowformat_build.py``);
``cosim/csrc/planfast.c`` into ``cosim._planfast`` (the planner's common case in one call; see
``cosim/_planfast_build.py``). The same
build then compiles the binaries of the native FMUs (the FMI 2.0 layer ``fmus/fmi2/`` over each
model, and its FMI 3.0 front end ``fmus/fmi3/``) with the same compiler and flags, plus
``-fvisibility=hidden``, into ``fmus/_prebuilt/<platform>/`` (FMI 3.0: ``.../fmi3/``), where
``cosim fmus build`` takes them from (``fmus/build.py``), and the planner's public C library
into ``fmus/_prebuilt/<platform>/capi/`` (``cosim/_capi_build.py``; ``python -m cosim.capi``).
"""

import importlib.util
from pathlib import Path

from setuptools import setup
from setuptools.command.build_ext import build_ext

ROOT = Path(__file__).resolve().parent


class BuildExtAndFmuBinaries(build_ext):
    """``build_ext`` that also compiles the FMU binaries."""

    def run(self):
        super().run()
        spec = importlib.util.spec_from_file_location("_csources", ROOT / "cosim" / "_csources.py")
        sources = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(sources)
        inplace = self.inplace or getattr(self, "editable_mode", False)
        base = ROOT if inplace else Path(self.build_lib)
        dest = base / "fmus" / "_prebuilt" / sources.fmi_platform()
        temp = Path(self.build_temp) / "fmu_binaries"
        for kind in sources.FMU_SOURCES:
            out = dest / sources.binary_name(kind)
            sources.compile_fmu_binary(kind, out, temp, compiler=self.compiler)
            out = dest / "fmi3" / sources.binary_name(kind)
            sources.compile_fmu_binary(kind, out, temp, compiler=self.compiler, fmi_version=3)
        (dest / "DIGEST").write_text(sources.digest(ROOT / "fmus") + "\n")
        # the planner's public C library (cosim/_capi_build.py; found by cosim.capi)
        if not sources.fmi_platform().startswith("win"):
            path = ROOT / "cosim" / "_capi_build.py"
            capi = importlib.util.spec_from_file_location("_capi", path)
            capi_build = importlib.util.module_from_spec(capi)
            capi.loader.exec_module(capi_build)
            capi_build.build(dest / "capi", Path(self.build_temp), compiler=self.compiler)


_planfast = importlib.util.spec_from_file_location("_pfb", ROOT / "cosim" / "_planfast_build.py")
_planfast_build = importlib.util.module_from_spec(_planfast)
_planfast.loader.exec_module(_planfast_build)

setup(
    cffi_modules=["cosim/_core_build.py:ffibuilder", "cosim/_rowformat_build.py:ffibuilder"],
    # the planner's one-call module (cosim/csrc/planfast.c; cosim/_planfast_build.py)
    ext_modules=[_planfast_build.extension()],
    cmdclass={"build_ext": BuildExtAndFmuBinaries},
)
