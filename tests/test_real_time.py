"""``--real-time [FACTOR]``: communication points paced to the wall clock, results unchanged.

What can be asserted whatever the machine's load: a paced run never finishes sooner than its
simulated time / FACTOR, its rows are bitwise those of the unpaced run, and every step is
accounted for in ``stats.real_time``. How late steps are depends on the machine:
benchmarks/real_time.py measures it."""

from __future__ import annotations

import time

import numpy as np
import pytest

import cosim
from cosim.cli import main


@pytest.mark.parametrize("backend", ["python", "native"])
def test_paced_runs_keep_the_clock_and_their_results(backend):
    sc = cosim.scenario("paced", {"src": {"kind": "gain", "parameters": {"offset": 1.0}},
                                  "g": {"kind": "gain", "parameters": {"k": 0.5}}},
                        ["src.y -> g.u", "g.y ~> src.u"], step=0.002, stop_time=0.3)  # fmt: skip
    free = cosim.simulate(sc, backend=backend)
    t0 = time.perf_counter()
    paced = cosim.simulate(sc, backend=backend, real_time=2.0)
    wall = time.perf_counter() - t0
    assert wall >= 0.3 / 2.0
    np.testing.assert_array_equal(paced.record.rows, free.record.rows)
    stats = paced.record.stats["real_time"]
    assert stats["factor"] == 2.0 and stats["steps"] == 150
    assert 0 <= stats["late_steps"] <= 150 and stats["worst_lateness_s"] >= 0.0
    assert stats["p50_lateness_s"] <= stats["p99_lateness_s"] <= stats["worst_lateness_s"]
    assert "real_time" not in free.record.stats


def test_a_bad_factor_is_one_line(capsys, monkeypatch):
    import sys

    monkeypatch.setattr(sys, "_cosim_no_hard_exit", True, raising=False)
    assert main(["run", "crane_smooth", "--real-time", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--real-time must be a factor > 0" in err[0]
