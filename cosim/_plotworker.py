"""The plot worker's process (``cosim.plots.PlotWorkers``), started without numpy or
matplotlib in this process: ``cosim run`` (``cosim.cli``) starts it first thing with
``prestart``, before it imports anything else, so that the worker has matplotlib loaded by the
end of a short run; ``take`` hands it to ``PlotWorkers.started``. A process that never takes
it ends, and the worker with it (end of file on its standard input)."""

from __future__ import annotations

import os
import subprocess
import sys

#: the worker's program: without garbage collection from its first line (it imports numpy and
#: matplotlib, whose collections walked every object made so far: 0.6 % of the start-up's
#: instructions; see ``cosim.plots.serve``), and it ends at once when it has answered
#: (os._exit: the interpreter's clean-up of matplotlib took 0.1-0.3 s, which the run waited
#: for); its files are closed then
CODE = "import gc, os; gc.disable(); from cosim.plots import serve; os._exit(serve())"

#: the worker ``prestart`` started (None: none could be started), for ``take``
_STARTED: list[subprocess.Popen | None] = []


def spawn() -> subprocess.Popen | None:
    """A new worker process (stdin: its job, stdout: its answer); None when the system has no
    process to spare (the figures are then drawn in the calling process)."""
    env = dict(os.environ, MPLBACKEND="Agg", OPENBLAS_NUM_THREADS="1")
    try:
        return subprocess.Popen(
            [sys.executable, "-c", CODE], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL, env=env, start_new_session=True,
        )  # fmt: skip
    except OSError:
        return None


def prestart() -> None:
    """Start the worker now, once (``take`` returns it)."""
    if not _STARTED:
        _STARTED.append(spawn())


def take() -> subprocess.Popen | None:
    """The worker ``prestart`` started, else a new one."""
    return _STARTED.pop() if _STARTED else spawn()
