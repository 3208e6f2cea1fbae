"""Archives from elsewhere, opened safely: the one place the project reads or unpacks a zip
archive it did not write itself (an FMU, an SSP archive, the FMUs inside one).

Every archive is checked before a byte of it is unpacked, and refused in one line that names
the file (``ArchiveError``: ``<file>: <why>``) when

- it is not a zip archive, or is truncated (no end-of-archive record, a member cut short, a
  checksum that does not match, compressed data that does not decompress);
- a member's name leaves the archive's folder: an absolute name (``/etc/passwd``,
  ``C:\\x``, ``\\\\host\\share``), a ``..`` part (``../x``, ``a/../../x``), a NUL character;
  or two members have the same name;
- a member is a symbolic link (its Unix mode bits say so), or is encrypted;
- the archive holds more than ``MAX_MEMBERS`` members, or the sizes its members declare add
  up to more than the limit (a zip bomb: refused before extraction), or a member turns out to
  unpack to other than it declared or beyond the limit (refused while reading, before more
  than it declared is written).

The size limit is ``DEFAULT_MAX_BYTES`` (1 GiB of unpacked content per archive: the native
FMUs are about 0.3 MB, the exported container FMUs a few MB), and the environment variable
``COSIM_ARCHIVE_MAX_BYTES`` overrides it (bytes, or with a ``K``, ``M``, ``G`` suffix:
``COSIM_ARCHIVE_MAX_BYTES=8G``). See docs/security.md.

``extract(path, into)`` unpacks into a folder that must not exist yet (made here; removed
again when anything fails: nothing half-extracted is left); ``extract_atomic(path, target)``
unpacks into a temporary folder beside ``target`` and renames it to ``target`` in one step.
Nothing is ever written outside the folder given. ``check_xml(data, where)`` refuses an XML
document with a DOCTYPE declaration (entity definitions: "billion laughs", external
entities) before any parser of the project or of FMPy sees it; ``check_fmu(path)`` applies all
of it to an FMU file without unpacking it (the members and its ``modelDescription.xml``).
"""

from __future__ import annotations

import os
import re
import secrets
import shutil
import stat
import zipfile
import zlib
from pathlib import Path
from xml.parsers import expat

#: environment variable overriding the size limit (bytes, or a number with K, M or G)
ENV_MAX_BYTES = "COSIM_ARCHIVE_MAX_BYTES"
#: unpacked bytes accepted per archive when ``COSIM_ARCHIVE_MAX_BYTES`` is not set (1 GiB)
DEFAULT_MAX_BYTES = 1 << 30
#: members accepted per archive
MAX_MEMBERS = 65536
_CHUNK = 1 << 20
_UNITS = {"": 1, "K": 1 << 10, "M": 1 << 20, "G": 1 << 30, "T": 1 << 40}


class ArchiveError(ValueError):
    """An archive refused: ``<file>: <why>``."""

    def __init__(self, path: str | Path, why: str):
        self.path, self.why = str(path), why
        super().__init__(f"{self.path}: {why}")


def max_bytes() -> int:
    """The size limit: ``$COSIM_ARCHIVE_MAX_BYTES`` when set, else ``DEFAULT_MAX_BYTES``;
    a bad value is a ``ValueError`` naming the variable and what it accepts."""
    raw = os.environ.get(ENV_MAX_BYTES, "").strip()
    if not raw:
        return DEFAULT_MAX_BYTES
    m = re.fullmatch(r"(\d+)\s*([KMGT]?)i?B?", raw, re.IGNORECASE)
    value = int(m.group(1)) * _UNITS[m.group(2).upper()] if m else 0
    if value < 1:
        raise ValueError(f"{ENV_MAX_BYTES} must be a size >= 1 byte (a whole number, optionally "
                         f"with K, M, G or T), got {raw!r}")  # fmt: skip
    return value


def _size(n: int) -> str:
    for unit, factor in (("GiB", 1 << 30), ("MiB", 1 << 20), ("KiB", 1 << 10)):
        if n >= factor:
            return f"{n / factor:.3g} {unit}"
    return f"{n} bytes"


def _too_big(total: int, limit: int, how: str) -> str:
    return (f"its members {how} {_size(total)} unpacked, more than the limit of {_size(limit)} "
            f"(set {ENV_MAX_BYTES} to raise it)")  # fmt: skip


def member_parts(name: str) -> list[str] | None:
    """The parts of a member's name inside the archive's folder, or None when the name leaves
    it (absolute, a drive, a ``..`` part, a NUL)."""
    if "\0" in name or name.startswith(("/", "\\")) or re.match(r"^[A-Za-z]:", name):
        return None
    parts = [p for p in re.split(r"[/\\]", name) if p not in ("", ".")]
    if ".." in parts:
        return None
    return parts


def _check_members(z: zipfile.ZipFile, path: Path, limit: int) -> list[zipfile.ZipInfo]:
    infos = z.infolist()
    if len(infos) > MAX_MEMBERS:
        raise ArchiveError(path, f"{len(infos)} members, more than {MAX_MEMBERS}")
    seen: set[tuple[str, ...]] = set()
    files: set[tuple[str, ...]] = set()
    folders: set[tuple[str, ...]] = set()
    total = 0
    for info in infos:
        parts = member_parts(info.filename)
        if parts is None:
            raise ArchiveError(path, f"member {info.filename!r} is outside the archive's folder "
                               "(an absolute name or a '..' part)")  # fmt: skip
        mode = info.external_attr >> 16
        if stat.S_ISLNK(mode):
            raise ArchiveError(path, f"member {info.filename!r} is a symbolic link (not accepted)")
        if info.flag_bits & 0x1:
            raise ArchiveError(path, f"member {info.filename!r} is encrypted (not accepted)")
        key = tuple(parts)
        if key in seen and not info.is_dir():
            raise ArchiveError(path, f"member {info.filename!r} is in the archive twice")
        seen.add(key)
        (folders if info.is_dir() else files).add(key)
        folders.update(key[:i] for i in range(1, len(key)))
        total += info.file_size
        if total > limit:
            raise ArchiveError(path, _too_big(total, limit, "declare at least"))
    both = files & folders
    if both:
        raise ArchiveError(path, f"member {'/'.join(min(both))!r} is both a file and a folder")
    return infos


def _bad(path: Path, exc: BaseException) -> ArchiveError:
    reason = " ".join(str(exc).split()) or type(exc).__name__
    return ArchiveError(path, f"not a zip archive, or truncated or damaged ({reason})")


def open_zip(path: str | Path, limit: int | None = None) -> zipfile.ZipFile:
    """The zip archive ``path``, open, every member checked (names, kinds, declared sizes);
    ``ArchiveError`` otherwise. Close it (it is a context manager)."""
    path = Path(path)
    limit = max_bytes() if limit is None else limit
    try:
        z = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, zlib.error, EOFError, ValueError, NotImplementedError) as exc:
        raise _bad(path, exc) from None
    try:
        _check_members(z, path, limit)
    except BaseException:
        z.close()
        raise
    return z


def _stream(z: zipfile.ZipFile, info: zipfile.ZipInfo, path: Path, budget: list[int], sink):
    """Copy the member ``info`` to ``sink(chunk)``, counting what it really unpacks to against
    its declared size and the archive's remaining ``budget[0]``."""
    got = 0
    try:
        with z.open(info) as f:
            while chunk := f.read(_CHUNK):
                got += len(chunk)
                if got > info.file_size:
                    raise ArchiveError(path, f"member {info.filename!r} unpacks to more than the "
                                       f"{info.file_size} bytes it declares")  # fmt: skip
                if got > budget[0]:
                    raise ArchiveError(path, _too_big(got, budget[0], "unpack to at least"))
                sink(chunk)
    except (zipfile.BadZipFile, zlib.error, EOFError, NotImplementedError, RuntimeError) as exc:
        raise _bad(path, exc) from None
    if got != info.file_size:
        raise ArchiveError(path, f"member {info.filename!r} unpacks to {got} bytes, not the "
                           f"{info.file_size} it declares (damaged)")  # fmt: skip
    budget[0] -= got


def read_member(z: zipfile.ZipFile, name: str | zipfile.ZipInfo, path: str | Path | None = None,
                limit: int | None = None) -> bytes:  # fmt: skip
    """The bytes of one member of an archive from ``open_zip`` (``KeyError`` when there is no
    such member), read within the size limit; ``ArchiveError`` naming ``path``."""
    path = Path(path if path is not None else (z.filename or "<archive>"))
    info = name if isinstance(name, zipfile.ZipInfo) else z.getinfo(name)
    out: list[bytes] = []
    _stream(z, info, path, [max_bytes() if limit is None else limit], out.append)
    return b"".join(out)


def extract(path: str | Path, into: str | Path, limit: int | None = None) -> None:
    """Unpack the archive ``path`` into the folder ``into``, which must not exist (it is made,
    mode 0755; on any failure it is removed again). Files keep the owner-execute bit of their
    mode (FMU binaries); nothing else of a member's mode, and no link, is taken over."""
    path, into = Path(path), Path(into)
    limit = max_bytes() if limit is None else limit
    with open_zip(path, limit) as z:
        into.mkdir(mode=0o755)
        try:
            budget = [limit]
            for info in z.infolist():
                parts = member_parts(info.filename)
                assert parts is not None  # checked by open_zip
                target = into.joinpath(*parts) if parts else into
                if info.is_dir():
                    target.mkdir(mode=0o755, parents=True, exist_ok=True)
                    continue
                target.parent.mkdir(mode=0o755, parents=True, exist_ok=True)
                mode = 0o755 if (info.external_attr >> 16) & stat.S_IXUSR else 0o644
                fd = os.open(target, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, mode)
                with os.fdopen(fd, "wb") as out:
                    _stream(z, info, path, budget, out.write)
        except BaseException:
            shutil.rmtree(into, ignore_errors=True)
            raise


def extract_atomic(path: str | Path, target: str | Path, limit: int | None = None) -> Path:
    """Unpack ``path`` into a temporary folder beside ``target`` and rename it to ``target``
    (one ``rename``: the folder is complete or absent). When ``target`` already exists (another
    process made it first), the new copy is thrown away and ``target`` is returned."""
    target = Path(target)
    partial = target.with_name(f".partial-{target.name}-{os.getpid()}-{secrets.token_hex(4)}")
    extract(path, partial, limit)
    try:
        os.rename(partial, target)
    except OSError:
        if not target.is_dir():
            raise
    finally:
        shutil.rmtree(partial, ignore_errors=True)
    return target


def check_xml(data: bytes, where: str) -> None:
    """Refuse an XML document with a DOCTYPE declaration (where entities are defined: entity
    expansion, external entities) or a syntax error: ``ArchiveError`` ``<where>:<line>: ...``."""
    parser = expat.ParserCreate()

    class _Doctype(Exception):
        pass

    def doctype(*_args) -> None:
        raise _Doctype

    parser.StartDoctypeDeclHandler = doctype
    parser.EntityDeclHandler = doctype
    try:
        parser.Parse(data, True)
    except _Doctype:
        raise ArchiveError(f"{where}:{parser.CurrentLineNumber}", "a DOCTYPE declaration "
                           "(entity definitions) is not accepted") from None  # fmt: skip
    except LookupError as exc:  # the XML declaration names an encoding Python does not know
        line = parser.CurrentLineNumber or 1
        raise ArchiveError(f"{where}:{line}", f"XML declaration: {exc}") from None
    except expat.ExpatError as exc:
        raise ArchiveError(
            f"{where}:{exc.lineno}", f"XML syntax: {expat.errors.messages[exc.code]}"
        ) from None


def check_fmu(path: str | Path) -> None:
    """Check the FMU file ``path`` without unpacking it: its members (``open_zip``) and its
    ``modelDescription.xml`` (present, within the limit, no DOCTYPE: ``check_xml``)."""
    path = Path(path)
    with open_zip(path) as z:
        try:
            data = read_member(z, "modelDescription.xml", path)
        except KeyError:
            raise ArchiveError(path, "no modelDescription.xml in the archive") from None
    check_xml(data, f"{path}/modelDescription.xml")
