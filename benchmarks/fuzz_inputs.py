"""The long fuzz of the input files: tens of thousands of seeded mutations of each kind
(scenario TOML, SSD, sweep TOML, plan files, zenoh JSON5 configs), the same engine as the
suite's tests/test_fuzz_inputs.py (tests/fuzz_helpers.py)::

    python benchmarks/fuzz_inputs.py                       # 20000 of each kind, seed 1
    python benchmarks/fuzz_inputs.py --mutations 50000 --seed 7 --kinds ssd json5
    python benchmarks/fuzz_inputs.py --keep findings/      # each finding's text, to replay

Prints, per kind, how many mutations loaded, were refused (in one line naming file:line) and
how many are findings (a traceback, a refusal without file:line or over several lines), with
the first few; exits 1 when there is any finding. Its files go to a temporary folder (removed
at the end), the FMU extraction cache to one inside it, the shipped kinds' FMUs to build/fmus
(as the suite's; ``COSIM_FMU_DIR`` moves them).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

import fuzz_helpers as fh  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    kinds = list(fh.targets())
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--mutations", type=int, default=20000, help="per kind (default 20000)")
    p.add_argument("--seed", type=int, default=1, help="the random seed (default 1)")
    p.add_argument("--kinds", nargs="+", choices=kinds, default=kinds, metavar="KIND",
                   help=f"of {', '.join(kinds)} (default: all)")  # fmt: skip
    p.add_argument("--keep", type=Path, help="write each finding's mutated text into this folder")
    args = p.parse_args(argv)
    if args.mutations < 1:
        p.error(f"--mutations must be >= 1, got {args.mutations}")
    total = 0
    with tempfile.TemporaryDirectory(prefix="cosim-fuzz-") as tmp:
        os.environ["COSIM_CACHE_DIR"] = str(Path(tmp) / "cache")
        # the shipped kinds' FMUs (the SSD's): where the suite builds them, built once
        os.environ.setdefault("COSIM_FMU_DIR", str(ROOT / "build" / "fmus"))
        for name in args.kinds:
            target = fh.targets()[name]
            t0 = time.perf_counter()
            r = fh.fuzz(target, Path(tmp) / name, args.mutations, args.seed)
            dt = time.perf_counter() - t0
            print(f"{name:12s} {r.runs:7d} mutations in {dt:6.1f} s: {r.loaded} loaded, "
                  f"{r.refused} refused in one line with file:line, {len(r.findings)} "
                  "findings", flush=True)  # fmt: skip
            for f in r.findings[:3]:
                print(f"  mutation {f.index}: {f.problem.splitlines()[-1][:300]}")
            if args.keep and r.findings:
                args.keep.mkdir(parents=True, exist_ok=True)
                for f in r.findings:
                    (args.keep / f"{name}-{args.seed}-{f.index}{target.suffix}").write_text(
                        f.text, encoding="utf-8", errors="surrogatepass")  # fmt: skip
            total += len(r.findings)
    return 1 if total else 0


if __name__ == "__main__":
    sys.exit(main())
