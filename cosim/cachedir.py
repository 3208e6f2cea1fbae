"""The project's cache folder (one place for every layer: the FMU extraction cache of
``cosim/fmi/cache.py``, the FMUs read out of SSP archives by ``cosim/spec/ssp.py``, the FMUs
of the shipped kinds built for the scenarios: ``fmu_build_dir``)."""

from __future__ import annotations

import os
from pathlib import Path

#: environment variable that moves the cache (its root: the FMUs go to ``<root>/fmus``)
ENV_VAR = "COSIM_CACHE_DIR"


def cache_root() -> Path:
    """The cache folder of this project: ``$COSIM_CACHE_DIR``, else ``$XDG_CACHE_HOME/cosim``,
    else ``~/.cache/cosim`` (a relative ``XDG_CACHE_HOME`` is ignored, as the XDG base
    directory specification says)."""
    own = os.environ.get(ENV_VAR, "").strip()
    if own:
        return Path(own).expanduser().absolute()
    xdg = os.environ.get("XDG_CACHE_HOME", "").strip()
    if xdg and os.path.isabs(xdg):
        return Path(xdg) / "cosim"
    return Path.home() / ".cache" / "cosim"


#: environment variable naming the folder the FMUs of the shipped kinds are built into
FMU_DIR_VAR = "COSIM_FMU_DIR"


def fmu_build_dir() -> Path:
    """Where the FMUs of the shipped kinds are built when nothing says otherwise:
    ``$COSIM_FMU_DIR``, else ``<cache_root()>/built/<version>-<sources>``, keyed by the package
    version and the first 12 hex digits of the C sources' SHA-256 (``cosim._csources.digest``):
    never the current folder (``--fmu-dir`` and ``cosim fmus build --out`` choose another)."""
    own = os.environ.get(FMU_DIR_VAR, "").strip()
    if own:
        return Path(own).expanduser().absolute()
    from cosim import __version__, _csources

    return cache_root() / "built" / f"{__version__}-{_csources.digest()[:12]}"
