"""The runner of a sweep on every Dask worker, as a worker plugin (imported only where Dask
runs): the scheduler keeps the plugin and installs it on every worker that joins — a worker
restarted after a crash, or one that joins an existing cluster late — so the runner (for a
scenario sweep: the scenario and the bytes of its FMUs) reaches each worker once, whatever
happens to the others.

A worker whose ``cosim`` is another version than the driver's (``cosim.__version__``) is
refused as it joins: its plugin logs one line on the Dask event topic
``cosim.sweep.engine.REFUSED_TOPIC`` (the driver prints it), gives back any task it is
given (``distributed.Reschedule``: the scheduler runs it elsewhere) and closes the worker
and its nanny, so a cluster of mixed installations never mixes their results in one table.
"""

from __future__ import annotations

from distributed import Reschedule, get_worker
from distributed.diagnostics.plugin import WorkerPlugin

from cosim.sweep.batch import run_batch


class RunnerPlugin(WorkerPlugin):
    """Holds ``runner`` on a worker under ``name``; ``version``: the driver's
    ``cosim.__version__``."""

    def __init__(self, name: str, runner, version: str | None = None):
        self.name = name
        self.runner = runner
        self.version = version
        self.refused = ""

    def setup(self, worker) -> None:
        import cosim
        from cosim.sweep.engine import REFUSED_TOPIC

        if self.version is None or cosim.__version__ == self.version:
            return
        self.refused = (f"worker {worker.address} refused: it runs cosim {cosim.__version__}, "
                        f"the driver {self.version} (install the driver's version there)")
        worker.log_event(REFUSED_TOPIC, {"worker": worker.address, "line": self.refused})
        worker.loop.add_callback(worker.close, nanny=True, reason="cosim-version-refused")

    def teardown(self, worker) -> None:
        close = getattr(self.runner, "close", None)  # what the runner keeps between cases
        if close is not None:
            close()


def dask_setup(worker) -> None:
    """Dask's preload hook (the local cluster names this module: ``cosim.sweep.engine``'s
    ``LEAN_CLUSTER``): the modules a case runs, imported as the worker starts rather than
    within the sweep, when the runner arrives (its FMUs' descriptions read through fmpy, the
    C core and its FMI 2.0 and 3.0 hosts)."""
    import fmpy.model_description  # noqa: F401
    import fmpy.validation  # noqa: F401
    import lxml.etree  # noqa: F401

    import cosim._native  # noqa: F401
    import cosim.archive  # noqa: F401
    import cosim.fmi.cs2  # noqa: F401
    import cosim.fmi.cs3  # noqa: F401
    import cosim.results  # noqa: F401
    import cosim.run.master  # noqa: F401
    import cosim.run.session  # noqa: F401
    import cosim.sweep.instances  # noqa: F401
    import cosim.sweep.runner  # noqa: F401


def run_named_batch(name: str, cases):
    """A task: the batch through the runner the plugin ``name`` holds on this worker."""
    plugin = get_worker().plugins[name]
    if plugin.refused:
        raise Reschedule()  # another worker runs it
    return run_batch(plugin.runner, cases)
