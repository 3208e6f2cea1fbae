"""The Dask worker plugin of the sweep layer (imported only where Dask runs)."""

from __future__ import annotations

from distributed.diagnostics.plugin import WorkerPlugin


class CleanupPlugin(WorkerPlugin):
    """When the worker closes, the FMU folders its process extracted go
    (``cosim.fmi.cleanup_extracted``); the FMU files themselves live in the worker's local
    directory, which Dask removes."""

    name = "cosim-cleanup"

    def teardown(self, worker) -> None:
        from cosim.fmi import cleanup_extracted

        cleanup_extracted()
