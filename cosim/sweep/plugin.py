"""The runner of a sweep on every Dask worker, as a worker plugin (imported only where Dask
runs): the scheduler keeps the plugin and installs it on every worker that joins — a worker
restarted after a crash, or one that joins an existing cluster late — so the runner (for a
scenario sweep: the scenario and the bytes of its FMUs) reaches each worker once, whatever
happens to the others."""

from __future__ import annotations

from distributed import get_worker
from distributed.diagnostics.plugin import WorkerPlugin

from cosim.sweep.batch import run_batch


class RunnerPlugin(WorkerPlugin):
    """Holds ``runner`` on a worker under ``name``."""

    def __init__(self, name: str, runner):
        self.name = name
        self.runner = runner

    def setup(self, worker) -> None:
        pass


def run_named_batch(name: str, cases):
    """A task: the batch through the runner the plugin ``name`` holds on this worker."""
    return run_batch(get_worker().plugins[name].runner, cases)
