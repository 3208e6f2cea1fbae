"""Build the project's FMUs (FMI 2.0 co-simulation; crane, multirotor_body and controller also
model exchange, from the same binary) and keep them up to date.

The native kinds (:data:`KINDS`) are zipped from the model's C variable table and its binary:
``modelDescription.xml`` (:mod:`cosim.fmus.model_description`), ``binaries/<platform>/<kind>.<so>``
and ``sources/`` (the C files, as listed in the description's ``<SourceFiles>``, so another
platform can compile the FMU). The binary is the one ``pip install`` compiled into
``_prebuilt/<platform>/`` of the C sources' folder (``fmus/`` of a checkout, ``cosim/fmus/`` of
a wheel: :func:`cosim._csources.c_root`) with the extension's compiler and flags; when that one is
missing or older than the C sources (an edited checkout), it is compiled here with the
system's C compiler (cached in ``<out_dir>/.binaries/``). No Python runs in these FMUs.

``jsbsim_body`` (:data:`EXTRA_KINDS`) is a pythonfmu FMU: it wraps JSBSim's Python module, so
it runs in the Python that loads it, which needs this project and jsbsim installed.

The same binaries come as FMI 3.0 co-simulation FMUs too (``fmi_version=3``, ``python -m
cosim.fmus.build --fmi3``: ``<out_dir>/fmi3/<kind>.fmu``, the front end ``fmus/fmi3/`` over the same
layer, ``binaries/<arch>-<os>/`` and ``sources/buildDescription.xml``).

``ensure_built(out_dir)`` rebuilds only the FMUs that are missing or stale and returns
``{kind: path}``; ``build_all(out_dir)`` always rebuilds. An FMU is stale when the hash of its
sources changed (native: the C sources, this file and the description generator; pythonfmu:
its adapter files, every ``cosim/**/*.py``, the pythonfmu and Python versions). The hash is
stored next to the FMU as ``<kind>.fmu.sha256``. Builds write to a temporary file and rename
it, under a lock file in ``out_dir``, so several processes (e.g. co-simulation nodes starting
together) may call ``ensure_built`` at once.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import os
import shutil
import sys
import zipfile
from pathlib import Path

from cosim import _csources
from cosim._extras import MissingExtra

#: native FMU kind -> one-line summary (C99 model behind the FMI 2.0 layer fmus/fmi2/)
KINDS: dict[str, str] = {
    "trajectory": "smooth time-optimal trajectory of x, y, z, psi up to pop",
    "bldc_motor": "BLDC motor + propeller + ESC speed loop",
    "multirotor_body": "6-DOF multirotor rigid body, quad-X/hexa-X",
    "controller": "geometric SE(3) controller + mixer",
    "crane": "nonlinear 3D overhead crane",
    "gain": "gain y = k u + offset, one input and one output (the floor of an FMU step)",
    "table": "time table player: a CSV file's columns as outputs y1..y16, linear or held",
    "sensors": "IMU, magnetometer, barometer, GPS with seeded noise, in PX4's frames",
    "px4_bridge": "PX4 SITL's MAVLink simulator interface in lockstep (TCP)",
    "wind": "mean wind, 1-cos gust and Dryden turbulence (MIL-F-8785C) for the body",
}
#: kinds built only on request (``ensure_built(kinds=[...])``, ``cosim fmus build KIND``), not
#: by default: pythonfmu FMUs that need an optional package (jsbsim) -> adapter script
EXTRA_KINDS: dict[str, str] = {
    "jsbsim_body": "cosim_fmu_jsbsim_body.py",
}

DEFAULT_OUT_DIR = "build/fmus"
#: the time stamp of every file in a native FMU archive (the earliest a zip can hold)
ZIP_TIME = (1980, 1, 1, 0, 0, 0)
#: the folder of this module (the pythonfmu FMU scripts are beside it)
HERE = Path(__file__).resolve().parent
#: the folder of the C sources (``fmus/`` of a checkout, ``cosim/fmus/`` of a wheel)
CSRC = _csources.FMUS
#: where pip install puts the FMU binaries (setup.py)
PREBUILT = CSRC / "_prebuilt"


class FmuBuildError(RuntimeError):
    """Building one FMU failed; the message names the kind and the cause."""


def _cosim_dir() -> Path:
    import cosim

    return Path(cosim.__file__).resolve().parent


def _hash_files(h, files) -> None:
    # each file named relative to the first of the C sources' folder, this one's and the cosim
    # package's that holds it: the same names in a checkout and in a wheel
    roots = (CSRC, HERE, _cosim_dir())
    for path in files:
        rel = next((str(path.relative_to(r)) for r in roots if path.is_relative_to(r)), str(path))
        h.update(rel.encode() + b"\0")
        h.update(path.read_bytes())
        h.update(b"\0")


def source_files(kind: str = "jsbsim_body") -> list[Path]:
    """The files whose contents define the FMU of ``kind``."""
    if kind in KINDS:
        return [*_csources.c_files(CSRC), HERE / "build.py", HERE / "model_description.py",
                HERE / "units.py"]  # fmt: skip
    # its adapter files (beside this one) are among them
    cosim_dir = _cosim_dir()
    return sorted(p for p in cosim_dir.rglob("*.py") if "__pycache__" not in p.parts)


def source_hash(kind: str = "jsbsim_body", fmi_version: int = 2) -> str:
    """SHA-256 over the sources of ``kind`` (pythonfmu kinds: and the pythonfmu and Python
    versions)."""
    h = hashlib.sha256()
    if kind in KINDS:
        h.update(f"native {_csources.fmi_platform()} fmi{fmi_version}\n".encode())
    else:
        import pythonfmu

        h.update(f"pythonfmu {pythonfmu.__version__}; python {sys.version_info[:2]}\n".encode())
    _hash_files(h, source_files(kind))
    return h.hexdigest()


def fmu_path(kind: str, out_dir=DEFAULT_OUT_DIR, fmi_version: int = 2) -> Path:
    """Where the FMU of ``kind`` lives in ``out_dir`` (FMI 3.0: in ``out_dir/fmi3``)."""
    _check_kind(kind, fmi_version)
    return Path(out_dir) / ("fmi3" if fmi_version == 3 else "") / f"{kind}.fmu"


def _stamp_path(fmu: Path) -> Path:
    return fmu.with_name(fmu.name + ".sha256")


def _check_kind(kind: str, fmi_version: int = 2) -> None:
    if fmi_version not in (2, 3):
        raise ValueError(f"fmi_version must be 2 or 3, got {fmi_version!r}")
    if kind not in KINDS and kind not in EXTRA_KINDS:
        raise ValueError(
            f"FMU kind must be one of {', '.join([*KINDS, *EXTRA_KINDS])}, got {kind!r}"
        )
    if fmi_version == 3 and kind not in KINDS:
        raise ValueError(f"{kind} is a pythonfmu FMU: FMI 2.0 only (FMI 3.0: {', '.join(KINDS)})")


def is_stale(
    kind: str, out_dir=DEFAULT_OUT_DIR, digest: str | None = None, fmi_version: int = 2
) -> bool:
    """True when the FMU is missing or was built from other sources."""
    fmu = fmu_path(kind, out_dir, fmi_version)
    stamp = _stamp_path(fmu)
    if not (fmu.is_file() and stamp.is_file()):
        return True
    return stamp.read_text().strip() != (digest or source_hash(kind, fmi_version))


@contextlib.contextmanager
def _locked(out_dir: Path):
    out_dir.mkdir(parents=True, exist_ok=True)
    with open(out_dir / ".build.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


# ---------------------------------------------------------------------- native binaries


def prebuilt_binary(kind: str, fmi_version: int = 2) -> Path | None:
    """The binary ``pip install`` compiled for ``kind``, if it was compiled from the current
    C sources."""
    folder = PREBUILT / _csources.fmi_platform()
    binary = folder / ("fmi3" if fmi_version == 3 else "") / _csources.binary_name(kind)
    stamp = folder / "DIGEST"
    if binary.is_file() and stamp.is_file() and stamp.read_text().strip() == _csources.digest(CSRC):
        return binary
    return None


def native_binary(kind: str, out_dir: Path, fmi_version: int = 2) -> Path:
    """The binary of ``kind`` for this platform: the installed one, else compiled here."""
    binary = prebuilt_binary(kind, fmi_version)
    if binary is not None:
        return binary
    cache = out_dir / ".binaries" / f"{_csources.digest(CSRC)[:16]}-fmi{fmi_version}"
    binary = cache / _csources.binary_name(kind)
    if not binary.is_file():
        tmp = cache / f".{kind}.{os.getpid()}"
        try:
            built = _csources.compile_fmu_binary(kind, tmp / _csources.binary_name(kind),
                                                 tmp / "obj", root=CSRC,
                                                 fmi_version=fmi_version)  # fmt: skip
            os.replace(built, binary)
        except Exception as exc:  # a compiler error names the file and line
            raise FmuBuildError(
                f"compiling the {kind} FMU binary failed (the installed binary is missing or "
                f"older than fmus/*.c; a C compiler is needed): {exc}"
            ) from exc
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    return binary


def _zip_native(kind: str, target: Path, out_dir: Path, fmi_version: int = 2) -> None:
    from .model_description import build_description3, model_description, model_description3

    binary = native_binary(kind, out_dir, fmi_version)
    files = {*_csources.FMU_SOURCES[kind], *_csources.fmu_headers(kind, CSRC)}
    if fmi_version == 3:  # the FMI 3.0 front end, and the FMI 2.0 layer it includes
        files |= {*_csources.fmu3_sources(kind), "fmi3/fmi3.h"}
    platform = _csources.fmi3_platform() if fmi_version == 3 else _csources.fmi_platform()
    with zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as z:

        def put(name: str, data: str | bytes, mode: int = 0o644) -> None:
            # a fixed time stamp: unchanged sources give the same archive, byte for byte (so
            # the FMU extraction cache, keyed by the file's sha256, finds it again)
            info = zipfile.ZipInfo(name, date_time=ZIP_TIME)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = (0o100000 | mode) << 16
            z.writestr(info, data)

        put(
            "modelDescription.xml",
            model_description3(kind) if fmi_version == 3 else model_description(kind),
        )
        put(f"binaries/{platform}/{binary.name}", binary.read_bytes(), 0o755)
        for rel in sorted(files):
            put(f"sources/{rel}", (CSRC / rel).read_bytes())
        if fmi_version == 3:
            put("sources/buildDescription.xml", build_description3(kind))
        put("documentation/index.html", _documentation(kind))


def _documentation(kind: str) -> str:
    from .model_description import me_interface

    interfaces = "co-simulation and model-exchange" if me_interface(kind) else "co-simulation"
    return (
        f"<html><body><h1>{kind}</h1><p>{KINDS[kind]}: a native FMI 2.0 {interfaces} FMU of "
        "cosim-smooth (C99 model behind the shared FMI 2.0 layer fmus/fmi2/). Variables, units "
        "and the plan format: docs/fmus.md of the project. To build the binary for another "
        "platform, compile every file of modelDescription.xml's SourceFiles with sources/ on "
        "the include path (C99, -ffp-contract=off, no fast-math).</p></body></html>\n"
    )


# ---------------------------------------------------------------------- build


def _build_one(kind: str, out_dir: Path, digest: str, fmi_version: int = 2) -> Path:
    final = fmu_path(kind, out_dir, fmi_version)
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = final.parent / f".{kind}.{os.getpid()}.tmp.fmu"
    try:
        if kind in KINDS:
            _zip_native(kind, tmp, out_dir, fmi_version)
        else:
            _build_pythonfmu(kind, tmp)
        os.replace(tmp, final)
    except (FmuBuildError, MissingExtra):  # a missing extra: its own one line
        raise
    except Exception as exc:
        raise FmuBuildError(f"building the {kind} FMU failed: {exc}") from exc
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
    _stamp_path(final).write_text(digest + "\n")
    return final


def _build_pythonfmu(kind: str, tmp: Path) -> None:
    """Build a pythonfmu FMU in this process, leaving ``sys.path`` and ``sys.modules`` as
    they were."""
    from pythonfmu.builder import FmuBuilder

    script = HERE / EXTRA_KINDS[kind]
    saved_path = list(sys.path)
    module = script.stem
    had_module = module in sys.modules
    try:
        FmuBuilder.build_FMU(script, dest=tmp)
    finally:
        sys.path[:] = saved_path  # pythonfmu puts the script folder first on sys.path
        if not had_module:
            sys.modules.pop(module, None)  # the FMU must import its own copy from resources/


def _selected(kinds, fmi_version: int = 2) -> list[str]:
    kinds = list(KINDS) if kinds is None else list(kinds)
    for kind in kinds:
        _check_kind(kind, fmi_version)
    return kinds


def ensure_built(out_dir=DEFAULT_OUT_DIR, kinds=None, fmi_version: int = 2) -> dict[str, Path]:
    """Build the missing or stale FMUs of ``kinds`` (default: all native kinds) into
    ``out_dir`` (FMI 2.0, or 3.0 into ``out_dir/fmi3``); return ``{kind: path}``. Raises
    :class:`FmuBuildError` naming the kind that failed."""
    out = Path(out_dir)
    kinds = _selected(kinds, fmi_version)
    with _locked(out):
        for kind in kinds:
            digest = source_hash(kind, fmi_version)
            if is_stale(kind, out, digest, fmi_version):
                _build_one(kind, out, digest, fmi_version)
    return {kind: fmu_path(kind, out, fmi_version) for kind in kinds}


def build_all(out_dir=DEFAULT_OUT_DIR, kinds=None, fmi_version: int = 2) -> dict[str, Path]:
    """Rebuild every FMU of ``kinds`` (default: all native kinds) into ``out_dir``; return
    ``{kind: path}``."""
    out = Path(out_dir)
    kinds = _selected(kinds, fmi_version)
    with _locked(out):
        return {kind: _build_one(kind, out, source_hash(kind, fmi_version), fmi_version)
                for kind in kinds}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    """``python -m cosim.fmus.build [--out DIR] [--force] [KIND ...]``."""
    import argparse

    parser = argparse.ArgumentParser(
        prog="python -m cosim.fmus.build", description=__doc__.split("\n")[0]
    )
    parser.add_argument("kinds", nargs="*", metavar="KIND", help=f"any of {', '.join(KINDS)}")
    parser.add_argument("--out", default=DEFAULT_OUT_DIR, help="output folder")
    parser.add_argument("--force", action="store_true", help="rebuild even when up to date")
    parser.add_argument("--fmi3", action="store_true", help="FMI 3.0 FMUs (into OUT/fmi3)")
    args = parser.parse_args(argv)
    build = build_all if args.force else ensure_built
    try:
        paths = build(args.out, args.kinds or None, fmi_version=3 if args.fmi3 else 2)
    except (FmuBuildError, ValueError) as exc:
        print(f"cosim.fmus.build: error: {exc}", file=sys.stderr)
        return 1
    for kind, path in paths.items():
        print(f"{kind}: {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
