"""Build of the public C library of the planner (``fmus/trajectory/include/cosim_trajectory.h``)
from the planner's own C sources: a shared library (``libcosim_trajectory.so.1``, the soname
carrying the ABI version), a static one (``libcosim_trajectory.a``), the header, a pkg-config
file and a CMake config package, laid out as an install prefix::

    <prefix>/include/cosim_trajectory.h
    <prefix>/lib/libcosim_trajectory.so.1, libcosim_trajectory.so, libcosim_trajectory.a
    <prefix>/lib/pkgconfig/cosim-trajectory.pc
    <prefix>/lib/cmake/CosimTrajectory/CosimTrajectoryConfig.cmake (+ ...ConfigVersion.cmake)

Both files are relocatable (paths relative to where they lie). ``pip install`` builds it into
``fmus/_prebuilt/<platform>/capi`` (setup.py; ``cosim/fmus/_prebuilt/...`` in a wheel), which
:mod:`cosim.capi` reports;
``python cosim/_capi_build.py [PREFIX]`` builds it by hand (default: that same folder of the
source tree). ELF platforms (Linux, the BSDs) with a gcc or clang compiler; macOS gets a
``.dylib`` with an ``@rpath`` install name; Windows is not built.

Plain standard library plus setuptools' compiler classes, as ``cosim/_csources.py``.
"""

from __future__ import annotations

import importlib.util
import re
import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
FMUS = ROOT / "fmus"
NAME = "cosim_trajectory"
#: the C sources of the library, relative to fmus/ (the planner's, and the interface's own)
SOURCES = [
    "common/cosim_model.c",
    "trajectory/cascade.c",
    "trajectory/motion.c",
    "trajectory/windows.c",
    "trajectory/plan.c",
    "trajectory/from_state.c",
    "trajectory/capi.c",
    "trajectory/capi_from.c",
]
HEADER = "trajectory/include/cosim_trajectory.h"


def _csources():
    spec = importlib.util.spec_from_file_location("_csources", ROOT / "cosim" / "_csources.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def versions(root: Path = FMUS) -> tuple[int, str]:
    """The ABI version and the version text of the header (CTRAJ_ABI_VERSION, CTRAJ_VERSION)."""
    text = (root / HEADER).read_text()
    abi = int(re.search(r"#define CTRAJ_ABI_VERSION (\d+)", text).group(1))
    version = re.search(r'#define CTRAJ_VERSION "([^"]+)"', text).group(1)
    return abi, version


def shared_names(abi: int) -> tuple[str, str]:
    """The file of the shared library (its soname) and the development name linked with -l."""
    if sys.platform == "darwin":
        return f"lib{NAME}.{abi}.dylib", f"lib{NAME}.dylib"
    return f"lib{NAME}.so.{abi}", f"lib{NAME}.so"


PC = """prefix=${{pcfiledir}}/../..
includedir=${{prefix}}/include
libdir=${{prefix}}/lib

Name: cosim-trajectory
Description: The smooth trajectory planner (sinusoidal pop) and its closed-form evaluator
Version: {version}
Cflags: -I${{includedir}}
Libs: -L${{libdir}} -Wl,-rpath,${{libdir}} -l{name}
Libs.private: -lm
"""

CONFIG = """# CMake config package of the cosim trajectory planner's C library (relocatable).
#   find_package(CosimTrajectory {abi} REQUIRED)
#   target_link_libraries(app PRIVATE CosimTrajectory::cosim_trajectory)   # or ..._static
get_filename_component(_ctraj_prefix "${{CMAKE_CURRENT_LIST_DIR}}/../../.." ABSOLUTE)
if(NOT TARGET CosimTrajectory::cosim_trajectory)
  add_library(CosimTrajectory::cosim_trajectory SHARED IMPORTED)
  set_target_properties(CosimTrajectory::cosim_trajectory PROPERTIES
    IMPORTED_LOCATION "${{_ctraj_prefix}}/lib/{shared}"
    IMPORTED_SONAME "{shared}"
    INTERFACE_INCLUDE_DIRECTORIES "${{_ctraj_prefix}}/include")
  add_library(CosimTrajectory::cosim_trajectory_static STATIC IMPORTED)
  set_target_properties(CosimTrajectory::cosim_trajectory_static PROPERTIES
    IMPORTED_LOCATION "${{_ctraj_prefix}}/lib/lib{name}.a"
    INTERFACE_INCLUDE_DIRECTORIES "${{_ctraj_prefix}}/include"
    INTERFACE_LINK_LIBRARIES "m")
endif()
set(CosimTrajectory_INCLUDE_DIRS "${{_ctraj_prefix}}/include")
set(CosimTrajectory_ABI_VERSION {abi})
unset(_ctraj_prefix)
"""

CONFIG_VERSION = """set(PACKAGE_VERSION "{version}")
if(PACKAGE_FIND_VERSION_MAJOR AND NOT PACKAGE_FIND_VERSION_MAJOR EQUAL {abi})
  set(PACKAGE_VERSION_COMPATIBLE FALSE)
elseif(PACKAGE_FIND_VERSION VERSION_GREATER PACKAGE_VERSION)
  set(PACKAGE_VERSION_COMPATIBLE FALSE)
else()
  set(PACKAGE_VERSION_COMPATIBLE TRUE)
  if(PACKAGE_FIND_VERSION STREQUAL PACKAGE_VERSION)
    set(PACKAGE_VERSION_EXACT TRUE)
  endif()
endif()
"""


def build(prefix: Path, temp: Path, compiler=None, root: Path = FMUS) -> Path:
    """Compile the library from ``root``'s sources into the install prefix ``prefix``
    (objects in ``temp``) with a distutils compiler (default: the one Python was built
    with); returns the prefix."""
    if sys.platform.startswith("win"):
        raise RuntimeError("the C library is built for ELF platforms and macOS, not Windows")
    if compiler is None:
        from distutils.ccompiler import new_compiler
        from distutils.sysconfig import customize_compiler

        import setuptools  # noqa: F401  (provides distutils)

        compiler = new_compiler()
        customize_compiler(compiler)
    flags = [*_csources().CFLAGS, "-fPIC", "-fvisibility=hidden"]
    abi, version = versions(root)
    shared, devel = shared_names(abi)
    prefix, temp = Path(prefix), Path(temp)
    lib, include = prefix / "lib", prefix / "include"
    for folder in (lib / "pkgconfig", lib / "cmake" / "CosimTrajectory", include):
        folder.mkdir(parents=True, exist_ok=True)
    objects = compiler.compile(
        [str(root / s) for s in SOURCES],
        output_dir=str(temp / "capi"),
        include_dirs=[str(root)],
        extra_postargs=flags,
    )
    soname = (
        [f"-Wl,-install_name,@rpath/{shared}"]
        if sys.platform == "darwin"
        else [f"-Wl,-soname,{shared}"]
    )
    compiler.link_shared_object(
        objects, str(lib / shared), libraries=["m"], extra_postargs=[*soname, "-fvisibility=hidden"]
    )
    shutil.copyfile(lib / shared, lib / devel)  # a copy, not a link: wheels keep no links
    static = lib / f"lib{NAME}.a"
    static.unlink(missing_ok=True)
    compiler.create_static_lib(objects, NAME, output_dir=str(lib))
    shutil.copyfile(root / HEADER, include / "cosim_trajectory.h")
    (lib / "pkgconfig" / "cosim-trajectory.pc").write_text(PC.format(version=version, name=NAME))
    cmake = lib / "cmake" / "CosimTrajectory"
    (cmake / "CosimTrajectoryConfig.cmake").write_text(
        CONFIG.format(abi=abi, shared=shared, name=NAME)
    )
    (cmake / "CosimTrajectoryConfigVersion.cmake").write_text(
        CONFIG_VERSION.format(abi=abi, version=version)
    )
    return prefix


def default_prefix(root: Path = FMUS) -> Path:
    """``_prebuilt/<platform>/capi`` in ``root``, the C sources' folder (where pip puts it)."""
    return root / "_prebuilt" / _csources().fmi_platform() / "capi"


if __name__ == "__main__":
    import tempfile

    target = Path(sys.argv[1]) if len(sys.argv) > 1 else default_prefix()
    with tempfile.TemporaryDirectory() as tmp:
        print(build(target, Path(tmp)))
