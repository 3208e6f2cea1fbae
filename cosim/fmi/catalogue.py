"""The catalogue of FMU kinds, and a scenario's components resolved to FMU files.

The kinds are those the FMU builder ``cosim.fmus.build`` provides (``KINDS`` built by default,
``EXTRA_KINDS`` on request); this module is the only one that imports it. A scenario's ``kind``
is checked here, with the ``file:line`` of the ``kind`` key.
"""

from __future__ import annotations

from pathlib import Path

from cosim.cachedir import fmu_build_dir
from cosim.fmi.host import FmuError, FmuLoadError, read_description
from cosim.fmi.variables import check_variables
from cosim.spec import Scenario

#: where the FMUs of ``kind`` components are built by default: the user's cache, keyed by the
#: version and the C sources (``cosim.cachedir.fmu_build_dir``; ``$COSIM_FMU_DIR`` moves it)
DEFAULT_FMU_DIR = str(fmu_build_dir())


class FmuBuildFailed(RuntimeError):
    """Building an FMU failed; the message names the kind and the cause."""


def default_kinds() -> tuple[str, ...]:
    """The FMU kinds built by default."""
    from cosim.fmus import build

    return tuple(build.KINDS)


def optional_kinds() -> tuple[str, ...]:
    """The FMU kinds built only on request (they need an optional package)."""
    from cosim.fmus import build

    return tuple(build.EXTRA_KINDS)


def kinds() -> tuple[str, ...]:
    """Every FMU kind the builder provides (default ones first, then the optional ones)."""
    return (*default_kinds(), *optional_kinds())


def build_fmus(
    out_dir: str | Path = DEFAULT_FMU_DIR, kinds=None, force: bool = False, fmi_version: int = 2
) -> dict[str, Path]:
    """Build the FMUs of ``kinds`` (default: the default kinds) into ``out_dir`` when missing
    or stale (``force``: always), as FMI 2.0 or (``fmi_version=3``) FMI 3.0 co-simulation FMUs
    (those into ``out_dir/fmi3``); ``{kind: path}``. ``ValueError`` for an unknown kind,
    ``FmuBuildFailed`` naming the kind that failed."""
    from cosim.fmus.build import FmuBuildError, build_all, ensure_built

    try:
        paths = (build_all if force else ensure_built)(str(out_dir), kinds, fmi_version)
    except FmuBuildError as exc:
        raise FmuBuildFailed(str(exc)) from None
    return {k: Path(p) for k, p in paths.items()}


def check_kinds(sc: Scenario) -> None:
    """Every component without an ``fmu`` file names a kind of the catalogue."""
    known = kinds()
    for c in sc.components:
        if c.fmu is None and c.kind not in known:
            raise sc.error(
                ("components", c.name, "kind"),
                f"components.{c.name}.kind must be one of {', '.join(known)}, got {c.kind!r}",
            )


def resolve_fmus(sc: Scenario, fmu_dir: str | Path = DEFAULT_FMU_DIR) -> dict[str, Path]:
    """Component name -> FMU file: explicit ``fmu`` paths, else the kind's FMU, built into
    ``fmu_dir`` when missing or stale."""
    check_kinds(sc)
    wanted = sorted({c.kind for c in sc.components if c.fmu is None})
    built: dict[str, Path] = {}
    if wanted:
        try:
            built = build_fmus(fmu_dir, wanted)
        except FmuBuildFailed as exc:
            users = [c.name for c in sc.components if c.fmu is None and c.kind in str(exc)]
            name = users[0] if users else ",".join(c.name for c in sc.components)
            raise FmuLoadError(name, str(exc), where=sc.where(("components", name))) from None
    paths: dict[str, Path] = {}
    for c in sc.components:
        if c.fmu is not None:
            if not c.fmu.is_file():
                raise sc.error(("components", c.name, "fmu"), f"FMU file {str(c.fmu)!r} not found")
            paths[c.name] = c.fmu
        else:
            paths[c.name] = built[c.kind]
    return paths


def describe(sc: Scenario, fmu_paths: dict[str, Path]) -> dict:
    """Component -> model description (each file read once); errors name the component and
    the ``fmu``/``kind`` line of the scenario."""
    cache: dict[Path, object] = {}
    out = {}
    for name, p in fmu_paths.items():
        if p not in cache:
            try:
                cache[p] = read_description(p, name)
            except FmuError as exc:
                exc.where = exc.where or sc.where(source_key(sc, name))
                raise
        out[name] = cache[p]
    return out


def source_key(sc: Scenario, component: str) -> tuple:
    """The scenario key that chose a component's FMU (``fmu`` or ``kind``)."""
    spec = sc.component(component)
    return ("components", component, "fmu" if spec.fmu is not None else "kind")


def validate_with_fmus(sc: Scenario, fmu_paths: dict[str, Path]) -> dict:
    """Check the scenario against the FMUs; returns component -> model description."""
    descriptions = describe(sc, fmu_paths)
    check_variables(sc, descriptions)
    return descriptions
