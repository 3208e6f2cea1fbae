"""Where the installed package keeps the planner's public C library (the header, the shared
and static libraries, the pkg-config file and the CMake config package; built by
``cosim/_capi_build.py`` during ``pip install``).

    python -m cosim.capi              the install prefix
    python -m cosim.capi --pkgconfig  the folder for PKG_CONFIG_PATH (cosim-trajectory.pc)
    python -m cosim.capi --cmake      the folder for CosimTrajectory_DIR
    python -m cosim.capi --cflags     compiler flags; --libs: linker flags

docs/planner.md, "From C and C++", shows it used from C and C++.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cosim._csources import FMUS, fmi_platform


def prefix() -> Path:
    """The install prefix of the C library (``_prebuilt/<platform>/capi`` of the C sources'
    folder, :func:`cosim._csources.c_root`: ``fmus/`` of a checkout, ``cosim/fmus/`` of a
    wheel)."""
    return FMUS / "_prebuilt" / fmi_platform() / "capi"


def paths(root: Path | None = None) -> dict[str, Path]:
    """The prefix, include and lib folders, the pkg-config and CMake folders."""
    p = prefix() if root is None else Path(root)
    return {
        "prefix": p,
        "include": p / "include",
        "libdir": p / "lib",
        "pkgconfig": p / "lib" / "pkgconfig",
        "cmake": p / "lib" / "cmake" / "CosimTrajectory",
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m cosim.capi", description=__doc__.splitlines()[0])
    group = ap.add_mutually_exclusive_group()
    for name in ("prefix", "include", "libdir", "pkgconfig", "cmake", "cflags", "libs"):
        group.add_argument(f"--{name}", action="store_const", const=name, dest="what")
    what = ap.parse_args(argv).what or "prefix"
    p = paths()
    if not (p["include"] / "cosim_trajectory.h").is_file():
        print(
            f"cosim.capi: the C library is not built at {p['prefix']} (pip install the package, "
            "or run python cosim/_capi_build.py in a source tree)",
            file=sys.stderr,
        )
        return 1
    if what == "cflags":
        print(f"-I{p['include']}")
    elif what == "libs":
        print(f"-L{p['libdir']} -Wl,-rpath,{p['libdir']} -lcosim_trajectory -lm")
    else:
        print(p[what])
    return 0


if __name__ == "__main__":
    sys.exit(main())
