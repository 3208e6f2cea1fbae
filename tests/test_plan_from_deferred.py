"""plan_from searched, built later: ``traj_plan_from_deferred`` gives the duration and the
summary of the plan ``traj_plan_from`` builds, bit for bit, and ``traj_from_complete`` builds
exactly that plan (fmus/trajectory/from_state.c; docs/planner.md, "Planning from any state")."""

from __future__ import annotations

import math
import shutil
import threading

import numpy as np
import pytest
from conftest import require, unavailable
from test_plan_from import run_under_valgrind

from cosim._native import ffi, lib
from cosim.trajectory import Limits, State, plan, plan_from

BASE = (2.0, 3.0, 4.0, 20.0, 50.0, 1000.0)  # velocity .. pop: a multirotor axis
PERIOD = 0.2
#: the bytes of a plan before the deferred search's own fields
BUILT = ffi.offsetof("traj_from_plan", "pending")


def requests(n: int, seed: int):
    """(start[7], target[2], bounds[6]): starts on family motions (never refused) and starts
    drawn within the limits (often refused), random targets and limit scales."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        scale = 10 ** rng.uniform(-0.5, 0.5)
        bounds = [b * scale for b in BASE]
        if i % 2:
            motion = plan(rng.uniform(-10, 10), Limits(*bounds), period=PERIOD)
            start = [float(x) for x in motion.derivatives(rng.uniform(0, motion.duration))]
        else:
            start = [0.0] + [rng.uniform(-1, 1) * b for b in bounds[:5]] + [0.0]
        target = [rng.uniform(-10, 10), rng.uniform(-1, 1) * bounds[0]]
        out.append((start, target, bounds))
    return out


def built(start, target, bounds, duration=0.0):
    p, msg = ffi.new("traj_from_plan *"), ffi.new("char[256]")
    rc = lib.traj_plan_from(start, target, bounds, PERIOD, duration, p, msg, 256)
    return rc, p, ffi.string(msg).decode()


def deferred(start, target, bounds, duration=0.0):
    p, msg = ffi.new("traj_from_plan *"), ffi.new("char[256]")
    rc = lib.traj_plan_from_deferred(start, target, bounds, PERIOD, duration, p, msg, 256)
    return rc, p, ffi.string(msg).decode()


def test_deferred_is_the_built_plan_bit_for_bit():
    planned = refused = 0
    for start, target, bounds in requests(300, 7):
        rc, full, why = built(start, target, bounds)
        rc_d, pending, why_d = deferred(start, target, bounds)
        # every number as an argument, no message: the same answer
        quick = ffi.new("traj_from_plan *")
        rc_v = lib.traj_plan_from_deferred_values(
            *start, *target, *bounds, PERIOD, 0.0, quick, ffi.NULL, 0
        )
        assert (rc != 0) == (rc_d != 0) == (rc_v != 0)
        if rc:
            assert why_d == why  # the same one-line refusal
            refused += 1
            continue
        planned += 1
        for name in ("duration", "brake_duration", "cruise_velocity", "n_pieces", "rest"):
            assert getattr(pending, name) == getattr(full, name), name
            assert getattr(quick, name) == getattr(full, name), name
        assert list(pending.end) == list(full.end) and pending.pending == 1
        out = ffi.new("traj_from_plan *")
        assert lib.traj_from_complete(pending, out, ffi.NULL, 0) == 0
        assert bytes(ffi.buffer(out)[:BUILT]) == bytes(ffi.buffer(full)[:BUILT])
        # exact durations: the same, through the deferred search
        for factor in (1.07, 2.3):
            want = factor * full.duration
            rc, full_t, why = built(start, target, bounds, want)
            rc_d, pending_t, why_d = deferred(start, target, bounds, want)
            assert rc == rc_d and why == why_d
            if rc == 0:
                assert pending_t.duration == full_t.duration
                assert lib.traj_from_complete(pending_t, pending_t, ffi.NULL, 0) == 0
                assert bytes(ffi.buffer(pending_t)[:BUILT]) == bytes(ffi.buffer(full_t)[:BUILT])
    assert planned > 100 and refused > 20  # both kinds were exercised


def test_complete_refuses_a_plan_it_would_build_differently():
    start, target, bounds = [0.0, 0.5, 0.3, 0.0, 0.0, 0.0, 0.0], [4.0, 0.2], list(BASE)
    rc, pending, _ = deferred(start, target, bounds)
    assert rc == 0 and pending.pending == 1
    pending.duration = math.nextafter(pending.duration, math.inf)
    msg = ffi.new("char[256]")
    assert lib.traj_from_complete(pending, ffi.new("traj_from_plan *"), msg, 256) == -1
    assert "(internal)" in ffi.string(msg).decode()


def test_profile_builds_once_at_first_use_from_any_thread():
    limits = Limits(*BASE)
    start, target = State(0.0, 1.2, -0.8, 1.5, 3.0), State(-3.0, 0.4)
    t = np.linspace(0.0, 12.0, 301)
    rc, full, _ = built(list(start.as_tuple()), [target.position, target.velocity],
                        list(BASE))  # fmt: skip
    assert rc == 0
    expect = np.empty((7, t.size))
    lib.traj_from_eval_many(full, ffi.from_buffer("double[]", t), t.size,
                            ffi.from_buffer("double[]", expect), t.size)  # fmt: skip
    pf = plan_from(start, target, limits, period=PERIOD)
    assert pf._built is None  # searched, not built
    assert pf.duration == full.duration and pf.pieces == full.n_pieces
    results = [None] * 4

    def work(i):
        results[i] = pf.derivatives(t)

    threads = [threading.Thread(target=work, args=(i,)) for i in range(4)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    for got in results:
        assert np.array_equal(got, expect)
    assert pf._built is not None and pf._built.pending == 0
    assert len(pf.junctions()) == full.n_pieces - 1


@pytest.mark.parametrize("distance", [6.0, -0.25])
def test_rest_to_rest_deferred_is_plan(distance):
    limits = Limits(*BASE)
    pf = plan_from(State(0.0), State(distance), limits, period=PERIOD)
    ref = plan(distance, limits, period=PERIOD)
    assert pf._built is None and pf.rest_to_rest
    assert pf.duration == ref.duration
    t = np.linspace(0.0, ref.duration, 97)
    assert np.array_equal(pf.derivatives(t), ref.derivatives(t))


DRIVER = r"""
#include "trajectory/trajectory.h"
#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>
int main(void)
{
    static traj_from_plan p, q, r;
    double b[6] = {2, 3, 4, 20, 50, 1000}, out[7], *x;
    double st[6][7] = {{0, 0.5, 0.3, 0, 0, 0, 0},       {0, 1.9, -1.0, 2.0, 10, 20, 300},
                       {0, -1.2, 2.5, -3, 15, -30, 0},  {0, 0, 0, 0, 0, 0, 0},
                       {1, 0.2, 0.1, 0.5, 1, 2, 50},    {0, 1.5, 2.9, 3.9, 19, 49, 900}};
    double tg[4][2] = {{4, 0.2}, {-3, 0}, {0.5, -1.5}, {10, 1.0}};
    char msg[256];
    int i, k, ok = 0, ref = 0, bad = 0, r1, r2, r3;
    for (i = 0; i < 6; i++) {
        for (k = 0; k < 4; k++) {
            x = st[i];
            r1 = traj_plan_from(x, tg[k], b, 0.2, 0.0, &p, msg, sizeof msg);
            r2 = traj_plan_from_deferred(x, tg[k], b, 0.2, 0.0, &q, msg, sizeof msg);
            r3 = traj_plan_from_deferred_values(x[0], x[1], x[2], x[3], x[4], x[5], x[6],
                                                tg[k][0], tg[k][1], b[0], b[1], b[2], b[3],
                                                b[4], b[5], 0.2, 0.0, &r, NULL, 0);
            bad += (r1 != 0) != (r2 != 0) || (r2 != 0) != (r3 != 0);
            if (r1) {
                ref++;
                continue;
            }
            bad += traj_from_complete(&q, &r, msg, sizeof msg) || r.duration != p.duration;
            bad += traj_from_complete(&q, &q, msg, sizeof msg) ||
                   memcmp(&q, &p, offsetof(traj_from_plan, pending));
            traj_from_eval(&r, 0.5 * r.duration, out);
            bad += !isfinite(out[0]);
            if (traj_plan_from_deferred(x, tg[k], b, 0.2, 1.5 * p.duration, &q, msg,
                                        sizeof msg) == 0) {
                bad += traj_from_complete(&q, &q, msg, sizeof msg) != 0;
            }
            ok++;
        }
    }
    printf("%d planned, %d refused, %d bad\n", ok, ref, bad);
    return bad != 0;
}
"""


def test_deferred_c_core_is_clean_under_valgrind(tmp_path):
    """The deferred search, its build in place and into another plan, the exact-duration
    path and the no-message call, under valgrind's memory check (no read of memory left
    undefined, no leak)."""
    require("gcc", "builds the deferred plan_from C driver")
    if shutil.which("valgrind") is None:
        unavailable("valgrind is not installed (the memory check of the C core)")
    src = tmp_path / "driver.c"
    src.write_text(DRIVER)
    run = run_under_valgrind(src)
    planned, _, refused, _, bad, _ = run.stdout.split()
    assert bad == "0" and int(planned) >= 6 and int(refused) >= 1, run.stdout
    assert run.stderr.strip() == "", run.stderr
