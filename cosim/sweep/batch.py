"""One task of a sweep: a batch of cases through a runner, timed case by case (in this process
or on a Dask worker: :mod:`cosim.sweep.engine` and :mod:`cosim.sweep.plugin` both run it)."""

from __future__ import annotations

import os
import time
from collections.abc import Sequence


def run_batch(runner, cases: Sequence) -> list[tuple[object, float, str]]:
    """One task: every case of the batch through ``runner`` -> (result, seconds, worker)."""
    worker = _worker_name()
    out = []
    for case in cases:
        start = time.perf_counter()
        result = runner(case)
        out.append((result, time.perf_counter() - start, worker))
    return out


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return f"in-process:{os.getpid()}"
