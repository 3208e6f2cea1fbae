"""The FMU side: the one fmpy host (FMI 2.0 and 3.0, co-simulation and model exchange), the
extraction cache, the variable checks, the catalogue of FMU kinds."""

from cosim.fmi.cache import CacheError, extracted
from cosim.fmi.catalogue import (
    DEFAULT_FMU_DIR,
    check_kinds,
    describe,
    kinds,
    resolve_fmus,
    source_key,
    validate_with_fmus,
)
from cosim.fmi.host import (
    FmuError,
    FmuInitError,
    FmuInstance,
    FmuLoadError,
    FmuStepError,
    FmuTerminated,
    capture_stderr,
    failed_call,
    read_description,
)
from cosim.fmi.variables import check_variables

__all__ = [
    "CacheError",
    "DEFAULT_FMU_DIR",
    "FmuError",
    "FmuInitError",
    "FmuInstance",
    "FmuLoadError",
    "FmuStepError",
    "FmuTerminated",
    "capture_stderr",
    "check_kinds",
    "check_variables",
    "describe",
    "extracted",
    "failed_call",
    "kinds",
    "read_description",
    "resolve_fmus",
    "source_key",
    "validate_with_fmus",
]
