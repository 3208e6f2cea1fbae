"""The FMU side: the one fmpy host, the variable checks, the catalogue of FMU kinds."""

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
    capture_stderr,
    cleanup_extracted,
    failed_call,
    read_description,
)
from cosim.fmi.variables import check_variables

__all__ = [
    "DEFAULT_FMU_DIR",
    "FmuError",
    "FmuInitError",
    "FmuInstance",
    "FmuLoadError",
    "FmuStepError",
    "capture_stderr",
    "check_kinds",
    "check_variables",
    "cleanup_extracted",
    "describe",
    "failed_call",
    "kinds",
    "read_description",
    "resolve_fmus",
    "source_key",
    "validate_with_fmus",
]
