"""The optional extras of cosim-smooth, and the one way the code imports their packages.

A core install (``pip install cosim-smooth``) holds the planner, the physics, the FMUs, the
master and zenoh. Whatever else a command needs is an extra (pyproject.toml's
``[project.optional-dependencies]``; the sizes in docs/install.md):

- ``sweep``: dask[distributed], pyarrow -- ``cosim sweep`` (its Parquet store; Dask for
  ``--workers`` > 1 or ``--scheduler``);
- ``parquet``: pyarrow -- ``cosim run --format parquet``, reading such a run, Result.to_arrow;
- ``px4``: mavsdk, pymavlink -- a flight of ``flightstack offboard``/``sitl``/``hil``
  (``flightstack offboard --check-only`` needs neither);
- ``jsbsim``: jsbsim -- the ``jsbsim_body`` FMU (scenario ``quad_cube_jsbsim``);
- ``tls``: cryptography -- ``cosim bus certs``;
- ``mcap``: foxglove-sdk, mcap, mcap-protobuf-support, rosbags -- ``--format mcap``,
  ``cosim export mcap``, ``cosim watch --foxglove`` (docs/mcap.md);
- ``all``: every one of them.

:func:`need` imports a module of an extra, or raises :class:`MissingExtra`: one line, ``<package>
is not installed: install cosim-smooth[<extra>] for this``. It is a ValueError, so the command
lines (``cosim``, ``flightstack``) print it as their one-line error with exit code 2 (invalid
input: nothing was run).
"""

from __future__ import annotations

import importlib
from types import ModuleType

#: extra -> the distributions it installs (the same lists as pyproject.toml: a test compares them)
EXTRAS: dict[str, tuple[str, ...]] = {
    "sweep": ("dask[distributed]", "pyarrow"),
    "parquet": ("pyarrow",),
    "px4": ("mavsdk", "pymavlink"),
    "jsbsim": ("jsbsim",),
    "tls": ("cryptography",),
    "mcap": ("foxglove-sdk", "mcap", "mcap-protobuf-support", "rosbags"),
}

#: top-level import name -> the distribution that provides it (where the names differ)
DISTRIBUTION = {"foxglove": "foxglove-sdk", "mcap_protobuf": "mcap-protobuf-support"}


class MissingExtra(ValueError):
    """A package of an optional extra is not installed (one line naming it and the extra)."""


def hint(extra: str) -> str:
    """``install cosim-smooth[<extra>] for this``."""
    if extra not in EXTRAS:
        raise KeyError(f"unknown extra {extra!r} (one of {', '.join(EXTRAS)})")
    return f"install cosim-smooth[{extra}] for this"


def need(module: str, extra: str, package: str | None = None) -> ModuleType:
    """``importlib.import_module(module)``, or :class:`MissingExtra` naming ``package`` (by
    default the distribution of ``module``'s top-level package) and ``extra``.

    Only a missing ``module`` (or a missing package of its own) is reported so: a package that
    is installed but fails to import for another reason raises its own error.
    """
    top = module.partition(".")[0]
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as exc:
        missing = (exc.name or "").partition(".")[0]
        if missing != top:
            raise
        name = package or DISTRIBUTION.get(top, top)
        raise MissingExtra(f"{name} is not installed: {hint(extra)}") from None
