"""cffi (API mode) build of ``cosim._rowformat``: the CSV row formatter of the results files
(``cosim/csrc/rowformat.c``; used by :mod:`cosim.runfolder`).

Run by ``pip install`` through ``setup.py`` (``cffi_modules``); by hand:
``python cosim/_rowformat_build.py`` builds the extension in place. Why C: formatting the
quad mission's rows as ``%.17g`` takes 0.9 s in Python (a fifth of its stepping), and Python
code holds the interpreter lock, so a writer thread in Python slows the stepping thread by far
more than that (1.75x, measured by ``benchmarks/stream_overhead.py --formatter python``); a
cffi call releases the lock, and the C formatter (exact 128-bit integer digits, 0.2 s for the
mission, against 0.6 s for glibc's snprintf) runs on another core. The declarations are the
``cdef-begin`` ... ``cdef-end`` block of the header, written once; the project's C flags apply.
"""

from __future__ import annotations

import importlib.util
import os
import re
from pathlib import Path

from cffi import FFI

ROOT = Path(__file__).resolve().parent.parent
HEADER = ROOT / "cosim" / "csrc" / "rowformat.h"
_spec = importlib.util.spec_from_file_location("_csources", ROOT / "cosim" / "_csources.py")
_csources = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_csources)

ffibuilder = FFI()
ffibuilder.cdef(
    "\n".join(re.findall(r"/\* cdef-begin \*/(.*?)/\* cdef-end \*/", HEADER.read_text(), re.S))
)
ffibuilder.set_source(
    "cosim._rowformat",
    '#include "rowformat.h"\n',
    sources=["cosim/csrc/rowformat.c"],  # relative to the project root (setup.py)
    include_dirs=["cosim/csrc"],
    extra_compile_args=_csources.CFLAGS,
)

if __name__ == "__main__":
    os.chdir(ROOT)  # the paths above are relative to it; the module lands in cosim/
    ffibuilder.compile(tmpdir=".", verbose=False)
