"""Build the project's FMUs (pythonfmu, FMI 2.0 co-simulation) and keep them up to date.

``ensure_built(out_dir)`` rebuilds only the FMUs that are missing or stale and returns
``{kind: path}``; ``build_all(out_dir)`` always rebuilds. An FMU is stale when the hash of its
sources changed: every ``fmus/*.py`` adapter file, every ``cosim/**/*.py`` file, and the
pythonfmu and Python versions. The hash is stored next to the FMU as ``<kind>.fmu.sha256``.
Builds write to a temporary file and rename it, under a lock file in ``out_dir``, so several
processes (e.g. co-simulation nodes starting together) may call ``ensure_built`` at once.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import os
import sys
from pathlib import Path

#: FMU kind -> adapter script in this folder (unique module names: several FMUs share a process)
KINDS: dict[str, str] = {
    "trajectory": "cosim_fmu_trajectory.py",
    "bldc_motor": "cosim_fmu_bldc_motor.py",
    "multirotor_body": "cosim_fmu_multirotor_body.py",
    "controller": "cosim_fmu_controller.py",
    "crane": "cosim_fmu_crane.py",
}
#: kinds built only on request (``ensure_built(kinds=[...])``, ``cosim fmus build KIND``), not
#: by default: they need an optional package (jsbsim)
EXTRA_KINDS: dict[str, str] = {
    "jsbsim_body": "cosim_fmu_jsbsim_body.py",
}

DEFAULT_OUT_DIR = "build/fmus"
HERE = Path(__file__).resolve().parent


class FmuBuildError(RuntimeError):
    """Building one FMU failed; the message names the kind and the cause."""


def _cosim_dir() -> Path:
    import cosim

    return Path(cosim.__file__).resolve().parent


def source_files() -> list[Path]:
    """The files whose contents define the FMUs: adapters and the cosim package."""
    files = sorted(HERE.glob("*.py"))
    cosim_dir = _cosim_dir()
    files += sorted(p for p in cosim_dir.rglob("*.py") if "__pycache__" not in p.parts)
    return files


def source_hash() -> str:
    """SHA-256 over the FMU sources, the pythonfmu version and the Python version."""
    import pythonfmu

    h = hashlib.sha256()
    h.update(f"pythonfmu {pythonfmu.__version__}; python {sys.version_info[:2]}\n".encode())
    roots = (HERE.parent,)
    for path in source_files():
        rel = next((str(path.relative_to(r)) for r in roots if path.is_relative_to(r)), str(path))
        h.update(rel.encode() + b"\0")
        h.update(path.read_bytes())
        h.update(b"\0")
    return h.hexdigest()


def fmu_path(kind: str, out_dir=DEFAULT_OUT_DIR) -> Path:
    """Where the FMU of ``kind`` lives in ``out_dir``."""
    _check_kind(kind)
    return Path(out_dir) / f"{kind}.fmu"


def _stamp_path(fmu: Path) -> Path:
    return fmu.with_name(fmu.name + ".sha256")


def _check_kind(kind: str) -> None:
    if kind not in KINDS and kind not in EXTRA_KINDS:
        raise ValueError(
            f"FMU kind must be one of {', '.join([*KINDS, *EXTRA_KINDS])}, got {kind!r}"
        )


def is_stale(kind: str, out_dir=DEFAULT_OUT_DIR, digest: str | None = None) -> bool:
    """True when the FMU is missing or was built from other sources."""
    fmu = fmu_path(kind, out_dir)
    stamp = _stamp_path(fmu)
    if not (fmu.is_file() and stamp.is_file()):
        return True
    return stamp.read_text().strip() != (digest or source_hash())


@contextlib.contextmanager
def _locked(out_dir: Path):
    out_dir.mkdir(parents=True, exist_ok=True)
    with open(out_dir / ".build.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


def _build_one(kind: str, out_dir: Path, digest: str) -> Path:
    """Build one FMU in this process, leaving ``sys.path`` and ``sys.modules`` as they were."""
    from pythonfmu.builder import FmuBuilder

    script = HERE / (KINDS.get(kind) or EXTRA_KINDS[kind])
    final = fmu_path(kind, out_dir)
    tmp = out_dir / f".{kind}.{os.getpid()}.tmp.fmu"
    saved_path = list(sys.path)
    module = script.stem
    had_module = module in sys.modules
    try:
        FmuBuilder.build_FMU(script, dest=tmp)
        os.replace(tmp, final)
    except Exception as exc:
        raise FmuBuildError(f"building the {kind} FMU from {script.name} failed: {exc}") from exc
    finally:
        sys.path[:] = saved_path  # pythonfmu puts the script folder first on sys.path
        if not had_module:
            sys.modules.pop(module, None)  # the FMU must import its own copy from resources/
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
    _stamp_path(final).write_text(digest + "\n")
    return final


def _selected(kinds) -> list[str]:
    kinds = list(KINDS) if kinds is None else list(kinds)
    for kind in kinds:
        _check_kind(kind)
    return kinds


def ensure_built(out_dir=DEFAULT_OUT_DIR, kinds=None) -> dict[str, Path]:
    """Build the missing or stale FMUs of ``kinds`` (default: all) into ``out_dir``; return
    ``{kind: path}``. Raises :class:`FmuBuildError` naming the kind that failed."""
    out = Path(out_dir)
    kinds = _selected(kinds)
    digest = source_hash()
    with _locked(out):
        for kind in kinds:
            if is_stale(kind, out, digest):
                _build_one(kind, out, digest)
    return {kind: fmu_path(kind, out) for kind in kinds}


def build_all(out_dir=DEFAULT_OUT_DIR, kinds=None) -> dict[str, Path]:
    """Rebuild every FMU of ``kinds`` (default: all) into ``out_dir``; return ``{kind: path}``."""
    out = Path(out_dir)
    kinds = _selected(kinds)
    digest = source_hash()
    with _locked(out):
        return {kind: _build_one(kind, out, digest) for kind in kinds}


def main(argv: list[str] | None = None) -> int:
    """``python -m fmus.build [--out DIR] [--force] [KIND ...]``."""
    import argparse

    parser = argparse.ArgumentParser(
        prog="python -m fmus.build", description=__doc__.split("\n")[0]
    )
    parser.add_argument("kinds", nargs="*", metavar="KIND", help=f"any of {', '.join(KINDS)}")
    parser.add_argument("--out", default=DEFAULT_OUT_DIR, help="output folder")
    parser.add_argument("--force", action="store_true", help="rebuild even when up to date")
    args = parser.parse_args(argv)
    build = build_all if args.force else ensure_built
    try:
        paths = build(args.out, args.kinds or None)
    except (FmuBuildError, ValueError) as exc:
        print(f"fmus.build: error: {exc}", file=sys.stderr)
        return 1
    for kind, path in paths.items():
        print(f"{kind}: {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
