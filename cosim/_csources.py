"""The C sources of the physics core (``fmus/<model>/*.c``, ``*.h``), of the FMU binaries, and
their digest; the compilation of one FMU binary.

Plain standard library: loaded by the extension build (``cosim/_core_build.py``, which also
compiles the FMU binaries during ``pip install``), by :mod:`cosim._native` (which warns when
the sources changed after the build) and by :mod:`cosim.fmus.build` (which compiles a binary
with the system's C compiler when the installed one is missing or older than the sources).

Where the C sources are is decided in one place, :func:`c_root` (its answer is :data:`FMUS`):
the folder ``fmus/`` beside the ``cosim`` package in a source checkout (and so in an editable
install), ``cosim/fmus/`` in an installed wheel, where setup.py copies them beside the Python
modules of :mod:`cosim.fmus`.
"""

from __future__ import annotations

import hashlib
import struct
import sys
from pathlib import Path

#: a file every tree of the C sources holds (how :func:`c_root` recognises one)
MARKER = "common/cosim_model.h"


def c_root() -> Path:
    """The folder of the C sources (``<model>/*.c``, ``fmi2/``, ``_prebuilt/`` ...): in an
    installed wheel ``cosim/fmus/`` (setup.py puts them beside :mod:`cosim.fmus`'s modules,
    looked at first: an old top-level ``fmus`` may still lie beside an installed ``cosim``), else
    the checkout's ``fmus/`` beside the ``cosim`` package (which an editable install uses)."""
    package = Path(__file__).resolve().parent
    installed = package / "fmus"
    if (installed / MARKER).is_file():
        return installed
    return package.parent / "fmus"


#: the folder of the C core (:func:`c_root`)
FMUS = c_root()
#: the headers whose cdef blocks declare the binding, in dependency order
HEADERS = [
    "common/cosim_model.h",
    "common/rotation.h",
    "bldc_motor/bldc_motor.h",
    "multirotor_body/airframe.h",
    "multirotor_body/multirotor_body.h",
    "controller/controller.h",
    "crane/crane.h",
    "trajectory/trajectory.h",
    "trajectory/suppress.h",
    "gain/gain.h",
    "table/table.h",
    "common/geodetic.h",
    "sensors/prng.h",
    "sensors/sensors.h",
    "wind/wind.h",
    "px4_bridge/mavlink.h",
    "px4_bridge/link.h",
    "px4_bridge/px4_bridge.h",
    "fmi2/cosim_fmu.h",
    "master/master_loop.h",
    "master/me_rhs.h",
    "master/metrics.h",
]
#: the C sources of the core, relative to FMUS
SOURCES = [
    "common/cosim_model.c",
    "common/rotation.c",
    "bldc_motor/bldc_motor.c",
    "multirotor_body/airframe.c",
    "multirotor_body/multirotor_body.c",
    "controller/controller.c",
    "crane/crane.c",
    "trajectory/cascade.c",
    "trajectory/motion.c",
    "trajectory/windows.c",
    "trajectory/plan.c",
    "trajectory/suppress.c",
    "trajectory/from_state.c",
    "gain/gain.c",
    "table/table.c",
    "common/geodetic.c",
    "sensors/prng.c",
    "sensors/sensors.c",
    "px4_bridge/mavlink.c",
    "px4_bridge/link.c",
    "px4_bridge/px4_bridge.c",
    "fmi2/cosim_fmu.c",
    "bldc_motor/fmu.c",
    "multirotor_body/fmu.c",
    "controller/fmu.c",
    "crane/fmu.c",
    "trajectory/fmu.c",
    "gain/fmu.c",
    "table/fmu.c",
    "master/master_loop.c",
    "master/me_rhs.c",
    "master/metrics.c",
    "sensors/fmu.c",
    "px4_bridge/fmu.c",
    "wind/wind.c",
    "wind/fmu.c",
]
#: the project's C flags: C99, every warning an error, no FMA contraction, no fast-math (the
#: results are reproducible bit for bit)
CFLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-ffp-contract=off", "-O2"]
#: an FMU binary exports only the fmi2* functions (fmus/fmi2/fmi2.h marks them visible)
FMU_CFLAGS = [*CFLAGS, "-fvisibility=hidden", "-fPIC"]

_LAYER = ["common/cosim_model.c", "fmi2/cosim_fmu.c", "fmi2/fmi2_functions.c"]
#: the C sources of each native FMU binary (relative to FMUS): the shared FMI 2.0 layer, the
#: model, its FMU description (fmu.c) and the file naming it the model of the binary
FMU_SOURCES: dict[str, list[str]] = {
    "trajectory": [*_LAYER, "trajectory/cascade.c", "trajectory/motion.c",
                   "trajectory/windows.c", "trajectory/plan.c", "trajectory/from_state.c",
                   "trajectory/fmu.c", "trajectory/fmi2_trajectory.c"],
    "bldc_motor": [*_LAYER, "bldc_motor/bldc_motor.c", "bldc_motor/fmu.c",
                   "bldc_motor/fmi2_bldc_motor.c"],
    "multirotor_body": [*_LAYER, "common/rotation.c", "multirotor_body/airframe.c",
                        "multirotor_body/multirotor_body.c", "multirotor_body/fmu.c",
                        "multirotor_body/fmi2_multirotor_body.c"],
    "controller": [*_LAYER, "common/rotation.c", "multirotor_body/airframe.c",
                   "controller/controller.c", "controller/fmu.c",
                   "controller/fmi2_controller.c"],
    "crane": [*_LAYER, "crane/crane.c", "crane/fmu.c", "crane/fmi2_crane.c"],
    "gain": [*_LAYER, "gain/gain.c", "gain/fmu.c", "gain/fmi2_gain.c"],
    "table": [*_LAYER, "table/table.c", "table/fmu.c", "table/fmi2_table.c"],
    "sensors": [*_LAYER, "common/rotation.c", "common/geodetic.c", "sensors/prng.c",
                "sensors/sensors.c", "sensors/fmu.c", "sensors/fmi2_sensors.c"],
    "px4_bridge": [*_LAYER, "px4_bridge/mavlink.c", "px4_bridge/link.c",
                   "px4_bridge/px4_bridge.c", "px4_bridge/fmu.c",
                   "px4_bridge/fmi2_px4_bridge.c"],
    "wind": [*_LAYER, "sensors/prng.c", "wind/wind.c", "wind/fmu.c", "wind/fmi2_wind.c"],
}  # fmt: skip


def fmu3_sources(kind: str) -> list[str]:
    """The C sources of the FMI 3.0 binary of ``kind``: the FMI 3.0 front end over the same
    FMI 2.0 layer (included by fmi3/fmi2_core.c, not exported)."""
    layer = ["fmi3/fmi2_core.c", "fmi3/fmi3_functions.c"]
    return [s for s in FMU_SOURCES[kind] if s != "fmi2/fmi2_functions.c"] + layer


def fmu_headers(kind: str, root: Path = FMUS) -> list[str]:
    """The headers of the folders an FMU's sources live in (relative to ``root``)."""
    folders = sorted({src.split("/")[0] for src in FMU_SOURCES[kind]})
    return [str(p.relative_to(root)) for f in folders for p in sorted((root / f).glob("*.h"))]


def fmi3_platform() -> str:
    """The FMI 3.0 platform tuple of this interpreter: x86_64-linux, aarch64-darwin, ..."""
    import platform

    machine = platform.machine().lower()
    arch = {"amd64": "x86_64", "arm64": "aarch64"}.get(machine, machine)
    system = {"win32": "windows", "darwin": "darwin"}.get(sys.platform, "linux")
    return f"{arch}-{system}"


def fmi_platform() -> str:
    """The FMI 2.0 platform folder of this interpreter: linux64, darwin64, win64, ..."""
    bits = 8 * struct.calcsize("P")
    name = "win" if sys.platform.startswith("win") else "darwin" if sys.platform == "darwin" \
        else "linux"  # fmt: skip
    return f"{name}{bits}"


def binary_name(kind: str) -> str:
    """The file name of an FMU binary (the model identifier is the kind)."""
    return kind + {"win": ".dll", "darwin": ".dylib"}.get(fmi_platform()[:-2], ".so")


def compile_fmu_binary(
    kind: str, out: Path, temp: Path, compiler=None, root: Path = FMUS, fmi_version: int = 2
):
    """Compile the FMU binary of ``kind`` (FMI 2.0 or 3.0) into ``out`` (objects in ``temp``)
    with a distutils compiler (default: the one Python was built with, as for the
    extension)."""
    if compiler is None:
        from distutils.ccompiler import new_compiler
        from distutils.sysconfig import customize_compiler

        import setuptools  # noqa: F401  (provides distutils)

        compiler = new_compiler()
        customize_compiler(compiler)
    files = FMU_SOURCES[kind] if fmi_version == 2 else fmu3_sources(kind)
    sources = [str(root / src) for src in files]
    objects = compiler.compile(
        sources,
        output_dir=str(temp / f"{kind}_fmi{fmi_version}"),
        include_dirs=[str(root)],
        extra_postargs=FMU_CFLAGS,
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    libraries = [] if fmi_platform().startswith("win") else ["m"]
    extra = [] if fmi_platform().startswith("win") else ["-fvisibility=hidden", "-pthread"]
    compiler.link_shared_object(objects, str(out), libraries=libraries, extra_postargs=extra)
    return out


def c_files(root: Path = FMUS) -> list[Path]:
    """Every C source and header of the core (not the C test driver, not the test FMUs of
    ``fmus/testmodels``, not what a build put in ``fmus/_prebuilt``: the C library's installed
    header)."""
    skip = {"tests", "testmodels", "_prebuilt"}
    files = root.rglob("*")
    return sorted(p for p in files
                  if p.suffix in (".c", ".h") and not skip & set(p.relative_to(root).parts))


def wheel_files(root: Path = FMUS) -> list[Path]:
    """What a wheel carries of the C sources (setup.py copies them into its ``cosim/fmus/``):
    :func:`c_files` (what the FMUs' ``sources/``, the digest, ``cosim export-fmu`` and the C
    library's header need) and the example data beside them (``table/example.csv``); not the
    C test drivers (``tests/``) nor the test FMUs (``testmodels/``), which only the test suite
    of a checkout builds."""
    return sorted([*c_files(root), *root.glob("*/*.csv")])


def digest(root: Path = FMUS) -> str:
    """SHA-256 over the relative names and contents of :func:`c_files`."""
    h = hashlib.sha256()
    for path in c_files(root):
        h.update(str(path.relative_to(root)).encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()
