"""The project's cache folder (one place for every layer: the FMU extraction cache of
``cosim/fmi/cache.py``, the FMUs read out of SSP archives by ``cosim/spec/ssp.py``)."""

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
