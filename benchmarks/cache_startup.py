"""Start-up saved by the FMU extraction cache (cosim.fmi.cache): the whole `cosim run` command,
with a cold cache (an empty cache folder each run: every FMU extracted) against a warm one
(filled once before: no extraction), several runs each, taken in turn (cold, warm, cold, ...)
so that a drift of the machine's speed hits both alike.

    python benchmarks/cache_startup.py [--runs 7] [--stop-time 0.01] [--distributed]

A short stop time makes the figure the start-up and the end of the command (imports, FMU
resolution, extraction, instantiation, writing the folder); the plots are off. Printed: the
median, minimum and maximum wall time of each, the median of the pairwise ratios cold/warm,
and the extractions of each kind of run counted from the cache folder itself. The machine may
be shared: the load average is printed beside the figures.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def run_once(cmd: list[str], env: dict[str, str]) -> float:
    start = time.perf_counter()
    r = subprocess.run(cmd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - start
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({r.returncode}): {r.stderr.strip()[-500:]}")
    return wall


def entries(cache: Path) -> set[str]:
    folder = cache / "fmus"
    if not folder.is_dir():
        return set()
    return {p.name for p in folder.iterdir() if not p.name.startswith(".")}


def spread(xs: list[float]) -> str:
    return f"median {statistics.median(xs):.3f} s (min {min(xs):.3f}, max {max(xs):.3f})"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=7, help="runs of each kind (default 7)")
    ap.add_argument("--stop-time", type=float, default=0.01, help="simulated s (default 0.01)")
    ap.add_argument("--scenario", default="quad_cube")
    ap.add_argument("--distributed", action="store_true", help="one node process per component")
    args = ap.parse_args()
    if args.runs < 1:
        raise SystemExit(f"--runs must be >= 1, got {args.runs}")
    with tempfile.TemporaryDirectory(prefix="cosim-cache-bench-") as tmp:
        root = Path(tmp)
        out = root / "out"
        cmd = [sys.executable, "-m", "cosim.cli", "run", args.scenario, "--stop-time",
               repr(args.stop_time), "--no-progress", "--no-plots", "--publish-every", "0",
               "--out", str(out)]  # fmt: skip
        if args.distributed:
            cmd.append("--distributed")
        warm_cache, cold_cache = root / "warm", root / "cold"
        base = dict(os.environ, TMPDIR=str(root))
        run_once(cmd, dict(base, COSIM_CACHE_DIR=str(warm_cache)))  # fills it (and builds FMUs)
        filled = entries(warm_cache)
        cold, warm, made_cold, made_warm = [], [], [], []
        for _ in range(args.runs):
            shutil.rmtree(cold_cache, ignore_errors=True)
            cold.append(run_once(cmd, dict(base, COSIM_CACHE_DIR=str(cold_cache))))
            made_cold.append(len(entries(cold_cache)))
            before = {p: (warm_cache / "fmus" / p).stat().st_ino for p in entries(warm_cache)}
            warm.append(run_once(cmd, dict(base, COSIM_CACHE_DIR=str(warm_cache))))
            after = {p: (warm_cache / "fmus" / p).stat().st_ino for p in entries(warm_cache)}
            made_warm.append(len(set(after.items()) - set(before.items())))
        ratios = [c / w for c, w in zip(cold, warm, strict=True)]
    mode = "distributed" if args.distributed else "local"
    print(f"cosim run {args.scenario} --stop-time {args.stop_time:g} ({mode}), {args.runs} runs "
          f"each, in turn; load {os.getloadavg()[0]:.1f} at the end, {os.cpu_count()} cores")
    print(f"  cold cache (every FMU extracted, {statistics.median(made_cold):.0f} entries made): "
          f"{spread(cold)}")  # fmt: skip
    print(f"  warm cache ({len(filled)} entries, {max(made_warm)} made by a run): {spread(warm)}")
    print(f"  cold / warm: median of the pairwise ratios {statistics.median(ratios):.3f} "
          f"(min {min(ratios):.3f}, max {max(ratios):.3f}); saved by the cache: "
          f"{statistics.median(cold) - statistics.median(warm):+.3f} s a run (median)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
