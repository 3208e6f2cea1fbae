"""The FMU extraction cache: one folder per distinct FMU file, shared by every run and process.

An FMU is a zip archive; a host loads its binary from an extracted copy. Every place that loads
an FMU (``cosim.fmi.host.FmuInstance``, hence the master, the nodes, the native backend, the
session, the paper, the tests and the benchmarks) asks this module for that copy::

    from cosim.fmi.cache import extracted
    folder = extracted("build/fmus/bldc_motor.fmu")   # -> Path of the extracted archive

The copy is keyed by the sha256 of the file's bytes (not its name or time), so a rebuilt FMU
gets a folder of its own and an unchanged one is extracted once, ever: a run then extracts
nothing. Nothing goes to the temporary folder, so no run leaves anything behind there, however
it ends (a killed process included).

Where: ``$COSIM_CACHE_DIR`` when set, else ``$XDG_CACHE_HOME/cosim``, else
``~/.cache/cosim``; the FMUs are in its ``fmus/`` folder, one ``<sha256>/`` folder each
(``cache_root()``, ``fmu_cache_dir()``); ``stored()`` keeps generated input files the same way
(JSBSim's model files, in ``jsbsim/``). Its size is bounded by the distinct FMU files used,
and at most ``MAX_ENTRIES`` are kept (the least recently used go first); ``cosim fmus cache``
lists the entries, ``cosim fmus cache --clear`` removes them (``entries()``, ``clear()``).

Concurrent processes (the nodes of a distributed run, parallel runs of a sweep): an entry is
extracted into a temporary folder inside the cache (``.partial-<sha>-<host>-<pid>-<random>``),
then renamed to its final name in one ``rename`` (atomic on one file system), so an entry that
exists is complete. Extraction is serialised by an advisory lock on ``fmus/.lock`` (``flock``;
without it, where a file system refuses locks, a process that loses the race to rename throws
its own copy away and uses the winner's). A folder left by a process killed while extracting is
removed by the next extraction (its process is gone) or by ``clear()``.

An entry is only read by the hosts (an FMU writes nothing into its own folder). Removing
entries while a run is loading an FMU from them makes that run fail to load it: clear the cache
between runs.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import secrets
import shutil
import socket
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from cosim.cachedir import ENV_VAR, cache_root

#: what an entry records of itself (its source, for ``cosim fmus cache``)
INFO_NAME = ".cosim-entry.json"
#: at most this many entries are kept: an extraction beyond it removes the least recently used
#: (an FMU rebuilt from unchanged sources is a new file, hence a new entry: the build stamps
#: its archive); about 0.3 MB each for the native FMUs
MAX_ENTRIES = 64
_PARTIAL = ".partial-"
_LOCK_NAME = ".lock"
_TRASH = ".trash-"


class CacheError(OSError):
    """The cache cannot be used: ``cannot use the FMU cache <folder>: <why> (set COSIM_CACHE_DIR
    to move it)``."""

    def __init__(self, path: Path, why: str):
        self.path, self.why = Path(path), why
        super().__init__(why)

    def __str__(self) -> str:
        return f"cannot use the FMU cache {str(self.path)!r}: {self.why} (set {ENV_VAR} to move it)"


def fmu_cache_dir() -> Path:
    """Where the extracted FMUs are: ``cache_root() / "fmus"``."""
    return cache_root() / "fmus"


# --------------------------------------------------------------------------- hashing
_DIGESTS: dict[tuple, str] = {}
_DIGEST_LOCK = threading.Lock()


def digest(path: str | Path) -> str:
    """The sha256 of the file's bytes (hex), remembered per process while the file's size,
    modification time and inode stay the same."""
    path = Path(path)
    st = path.stat()
    key = (str(path.resolve()), st.st_size, st.st_mtime_ns, st.st_ino, st.st_dev)
    with _DIGEST_LOCK:
        hit = _DIGESTS.get(key)
    if hit is not None:
        return hit
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    value = h.hexdigest()
    with _DIGEST_LOCK:
        _DIGESTS[key] = value
    return value


# --------------------------------------------------------------------------- the entries
def extracted(path: str | Path) -> Path:
    """The extracted copy of the FMU file ``path`` (a folder with ``modelDescription.xml``,
    ``binaries/``, ...), extracted into the cache on first use (see the module docstring).

    ``FileNotFoundError`` when ``path`` is not a file; ``CacheError`` when the cache folder
    cannot be created or written; ``ValueError`` (``cosim.archive.ArchiveError``: not a zip
    file, truncated, a member outside its folder or a link, too large) when the archive cannot
    be extracted."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"FMU file {str(path)!r} does not exist")
    sha = digest(path)
    info = {"sha256": sha, "source": str(path.resolve()), "size": path.stat().st_size}
    return _entry(fmu_cache_dir(), sha, lambda into: _extract(path, into), info)


#: the folders of the cache root: ``fmus`` (extracted FMUs, ``extracted``) and those of
#: ``stored`` (``jsbsim``: the model files ``cosim.models.jsbsim_body`` hands to JSBSim)
NAMESPACES = ("fmus", "jsbsim")


def stored(namespace: str, files: dict[str, str | bytes]) -> Path:
    """A folder of the cache holding ``files`` (relative path -> content), keyed by the sha256
    of their names and contents and written once (the same safety as ``extracted``), for
    generated input files a library reads from a folder: ``cache_root() / namespace / <sha>``.
    The folder is shared: read it, never write into it."""
    if namespace not in NAMESPACES[1:]:
        raise ValueError(f"namespace must be one of {', '.join(NAMESPACES[1:])}, got {namespace!r}")
    blobs = {name: (c.encode() if isinstance(c, str) else bytes(c)) for name, c in files.items()}
    h = hashlib.sha256()
    for name in sorted(blobs):
        if Path(name).is_absolute() or ".." in Path(name).parts:
            raise ValueError(f"file names must be relative and inside the folder, got {name!r}")
        h.update(name.encode() + b"\0" + blobs[name] + b"\0")
    sha = h.hexdigest()

    def write(into: Path) -> None:
        into.mkdir(mode=0o755)
        for name, data in blobs.items():
            target = into / name
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(data)

    return _entry(cache_root() / namespace, sha, write, {"sha256": sha, "files": sorted(blobs)})


def _entry(root: Path, key: str, fill, info: dict) -> Path:
    """``root / key``, made by ``fill(partial folder)`` when missing: under the lock, into a
    partial folder renamed to its name (a lost race keeps the winner's)."""
    entry = root / key
    if entry.is_dir():
        _touch(entry)
        return entry
    _make_dir(root)
    with _locked(root):
        if entry.is_dir():  # another process made it while this one waited
            return entry
        _sweep_partials(root)
        owner = f"{socket.gethostname()}-{os.getpid()}-{secrets.token_hex(4)}"
        partial = root / f"{_PARTIAL}{key}-{owner}"
        try:
            fill(partial)
            made = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
            (partial / INFO_NAME).write_text(json.dumps({**info, "made": made}, indent=2) + "\n")
            try:
                os.rename(partial, entry)
            except OSError:
                if not entry.is_dir():  # not a lost race: a real failure
                    raise
            _evict(root, keep=entry)
        except FileNotFoundError as exc:
            if exc.filename is not None and not Path(exc.filename).is_relative_to(root):
                raise  # the source went away
            raise CacheError(root, _why(exc)) from None
        except OSError as exc:
            raise CacheError(root, _why(exc)) from None
        finally:
            shutil.rmtree(partial, ignore_errors=True)
    return entry


def _extract(path: Path, into: Path) -> None:
    """Unzip the archive into ``into`` (``cosim.archive.extract``: every member checked, the
    size limited; ``ArchiveError``, a ``ValueError``, naming the file otherwise)."""
    from cosim.archive import extract

    extract(path, into)


def _make_dir(root: Path) -> None:
    try:
        root.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CacheError(root, _why(exc)) from None
    if not os.access(root, os.W_OK | os.X_OK):
        raise CacheError(root, "not writable")


def _why(exc: OSError) -> str:
    return exc.strerror or str(exc) or type(exc).__name__


@contextlib.contextmanager
def _locked(root: Path) -> Iterator[None]:
    """The cache's advisory lock (``flock`` on ``.lock``), held while extracting or clearing;
    where the file system (or the system: no ``fcntl``) refuses it, no lock (the rename decides
    a race)."""
    try:
        import fcntl
    except ImportError:
        fcntl = None
    try:
        fd = os.open(root / _LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as exc:
        raise CacheError(root, _why(exc)) from None
    try:
        try:
            if fcntl is not None:
                fcntl.flock(fd, fcntl.LOCK_EX)
        except OSError:
            pass
        yield
    finally:
        os.close(fd)  # releases the lock


def _touch(entry: Path) -> None:
    """Mark the entry used now (its modification time: ``cosim fmus cache`` shows it)."""
    try:
        os.utime(entry)
    except OSError:
        pass  # a read-only cache is still a cache


def _partial_owner_gone(name: str) -> bool:
    """Whether the process that was extracting into ``.partial-<sha>-<host>-<pid>-<rand>`` is
    gone (a process on another host is never judged gone)."""
    try:
        rest = name[len(_PARTIAL) :]
        _sha, rest = rest.split("-", 1)
        host, pid, _rand = rest.rsplit("-", 2)
        pid_value = int(pid)
    except ValueError:
        return False
    if host != socket.gethostname():
        return False
    if pid_value == os.getpid():
        return False
    try:
        os.kill(pid_value, 0)
    except ProcessLookupError:
        return True
    except OSError:
        return False
    return False


def _sweep_partials(root: Path) -> None:
    """Remove what extractions of ended processes left (called holding the lock)."""
    for p in root.iterdir():
        name = p.name
        if name.startswith(_TRASH) or (name.startswith(_PARTIAL) and _partial_owner_gone(name)):
            shutil.rmtree(p, ignore_errors=True)


def _evict(root: Path, keep: Path) -> None:
    """Beyond ``MAX_ENTRIES``, remove the least recently used entries (holding the lock)."""
    found = []
    for p in root.iterdir():
        if p.name.startswith(".") or p == keep:
            continue
        try:
            found.append((p.stat().st_mtime, p))
        except OSError:
            continue
    found.sort(reverse=True)
    for _, p in found[MAX_ENTRIES - 1 :]:
        _discard(root, p)


def _discard(root: Path, p: Path) -> bool:
    """Rename ``p`` away (it disappears at once, never half), then delete it."""
    trash = root / f"{_TRASH}{secrets.token_hex(8)}"
    try:
        os.rename(p, trash)
    except OSError:
        return False
    shutil.rmtree(trash, ignore_errors=True)
    return True


# --------------------------------------------------------------------------- listing, clearing
@dataclass(frozen=True)
class Entry:
    """One extracted FMU of the cache."""

    sha256: str
    path: Path
    size: int  # bytes on disk (the sum of the file sizes)
    model: str  # the model name in modelDescription.xml ('' when unreadable)
    source: str  # the FMU file it was first extracted from
    used: float  # when it was last used (epoch s)


def _model_name(folder: Path) -> str:
    import re

    try:
        head = (folder / "modelDescription.xml").read_text(errors="replace")[:4096]
    except OSError:
        return ""
    m = re.search(r"\bmodelName\s*=\s*\"([^\"]*)\"", head)
    return m.group(1) if m else ""


def _tree_size(folder: Path) -> int:
    total = 0
    for dirpath, _dirs, files in os.walk(folder):
        for f in files:
            try:
                total += os.lstat(os.path.join(dirpath, f)).st_size
            except OSError:
                pass
    return total


def entries() -> list[Entry]:
    """The cache's entries, most recently used first (none when there is no cache)."""
    root = fmu_cache_dir()
    if not root.is_dir():
        return []
    out = []
    for p in root.iterdir():
        if p.name.startswith(".") or not p.is_dir():
            continue
        try:
            info = json.loads((p / INFO_NAME).read_text())
        except (OSError, ValueError):
            info = {}
        try:
            used = p.stat().st_mtime
        except OSError:
            continue
        out.append(Entry(p.name, p, _tree_size(p), _model_name(p), str(info.get("source", "")),
                         used))  # fmt: skip
    return sorted(out, key=lambda e: -e.used)


def clear() -> int:
    """Remove every entry of every namespace (and any partial folder left by a killed
    process); returns how many extracted FMUs were removed. Each entry is first renamed away
    (so it disappears at once, never half), then deleted."""
    removed = 0
    for namespace in NAMESPACES:
        root = cache_root() / namespace
        if not root.is_dir():
            continue
        with _locked(root):
            for p in list(root.iterdir()):
                if p.name == _LOCK_NAME:
                    continue
                if p.name.startswith(_PARTIAL) and not _partial_owner_gone(p.name):
                    continue  # another process is making it right now (under no lock)
                is_entry = not p.name.startswith(".") and p.is_dir()
                if _discard(root, p) and namespace == "fmus":
                    removed += is_entry
    return removed
