"""Hostile archives and XML (cosim/archive.py): FMU and SSP archives with a member outside
their folder, an absolute member, a symbolic link, a zip bomb (by its declared and by its
actual size), a truncated archive; a modelDescription.xml or .ssd with entity definitions.
Each is refused in one line naming the file; nothing is written outside the cache and nothing
half extracted is left in it."""

from __future__ import annotations

import stat
import struct
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from cosim import archive
from cosim.fmi import FmuInstance, FmuLoadError, cache
from cosim.fmi.catalogue import DEFAULT_FMU_DIR, build_fmus
from cosim.spec import ScenarioError, load_scenario

BILLION_LAUGHS = (
    b'<?xml version="1.0"?>\n<!DOCTYPE lolz [\n <!ENTITY lol "lol">\n'
    b' <!ENTITY lol2 "&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;">\n'
    b' <!ENTITY lol3 "&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;">\n]>\n'
    b'<fmiModelDescription fmiVersion="2.0" modelName="&lol3;"/>\n'
)


@pytest.fixture(scope="module")
def motor() -> Path:
    return build_fmus(DEFAULT_FMU_DIR, ["bldc_motor"])["bldc_motor"]


@pytest.fixture
def cache_root(tmp_path, monkeypatch) -> Path:
    root = tmp_path / "cache"
    monkeypatch.setenv("COSIM_CACHE_DIR", str(root))
    monkeypatch.delenv(archive.ENV_MAX_BYTES, raising=False)
    return root


def _copy(src: Path, dst: Path, extra=(), replace: dict[str, bytes] | None = None) -> Path:
    """A copy of the archive ``src`` with the members ``extra`` (ZipInfo or name, data) added
    and those of ``replace`` rewritten."""
    replace = replace or {}
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            zout.writestr(item, replace.get(item.filename, zin.read(item.filename)))
        for info, data in extra:
            zout.writestr(info, data)
    return dst


def _symlink(name: str, to: str) -> tuple[zipfile.ZipInfo, bytes]:
    info = zipfile.ZipInfo(name)
    info.create_system = 3
    info.external_attr = (stat.S_IFLNK | 0o777) << 16
    return info, to.encode()


def _declare(path: Path, member: str, size: int) -> Path:
    """Rewrite the uncompressed size ``member`` declares (local header and central directory)
    to ``size`` bytes: a zip bomb's header, without its gigabytes."""
    data = bytearray(path.read_bytes())
    name = member.encode()
    # (signature, offset of the uncompressed size, of the name's length, of the name)
    for sig, offset, length, name_at in ((b"PK\x03\x04", 22, 26, 30), (b"PK\x01\x02", 24, 28, 46)):
        at = data.find(sig)
        while at >= 0:
            n = struct.unpack_from("<H", data, at + length)[0]
            if data[at + name_at : at + name_at + n] == name:
                struct.pack_into("<I", data, at + offset, size)
            at = data.find(sig, at + 4)
    path.write_bytes(bytes(data))
    return path


def _hostile(kind: str, src: Path, tmp: Path) -> tuple[Path, str]:
    """A hostile copy of the archive ``src`` and what its refusal says."""
    out = tmp / f"{kind}{src.suffix}"
    if kind == "dotdot":
        return _copy(src, out, [("resources/../../escaped.txt", b"x")]), "outside the archive"
    if kind == "absolute":
        return _copy(src, out, [(str(tmp / "absolute.txt"), b"x")]), "outside the archive"
    if kind == "symlink":
        return _copy(src, out, [_symlink("resources/link", "/etc/passwd")]), "symbolic link"
    if kind == "bomb_declared":  # 3.5 GiB declared by one member (beyond the 1 GiB default)
        _copy(src, out, [("resources/bomb.bin", b"\0" * 1000)])
        return _declare(out, "resources/bomb.bin", 3_500_000_000), "more than the limit of 1 GiB"
    if kind == "size_lie":  # declares 10 bytes, unpacks to 1 MB
        _copy(src, out, [("resources/bomb.bin", b"\0" * (1 << 20))])
        return _declare(out, "resources/bomb.bin", 10), "truncated or damaged"
    if kind == "truncated":
        data = src.read_bytes()
        out.write_bytes(data[: len(data) * 2 // 3])
        return out, "not a zip archive, or truncated or damaged"
    raise AssertionError(kind)


KINDS = ["dotdot", "absolute", "symlink", "bomb_declared", "size_lie", "truncated"]


def _nothing_left(tmp: Path, cache_root: Path) -> None:
    assert not (tmp / "escaped.txt").exists() and not (tmp.parent / "escaped.txt").exists()
    assert not (tmp / "absolute.txt").exists()
    for ns in ("fmus", "ssp"):
        root = cache_root / ns
        left = [p.name for p in root.iterdir()] if root.is_dir() else []
        assert [n for n in left if n != ".lock"] == [], left  # no entry, no partial folder


@pytest.mark.parametrize("kind", KINDS)
def test_hostile_fmu_is_refused_in_one_line_and_leaves_nothing(motor, cache_root, tmp_path, kind):
    bad, says = _hostile(kind, motor, tmp_path)
    with pytest.raises(archive.ArchiveError) as info:
        cache.extracted(bad)
    assert str(info.value).startswith(f"{bad}: ") and says in str(info.value)
    assert "\n" not in str(info.value)
    with pytest.raises(FmuLoadError) as load:
        FmuInstance(bad, "motor")
    assert str(bad) in str(load.value) and says in str(load.value)
    assert "\n" not in str(load.value)
    _nothing_left(tmp_path, cache_root)


@pytest.mark.parametrize("kind", ["dotdot", "symlink", "bomb_declared", "truncated"])
def test_hostile_ssp_is_refused_in_one_line_and_leaves_nothing(motor, cache_root, tmp_path, kind):
    ssp = tmp_path / "src.ssp"
    with zipfile.ZipFile(ssp, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", "<x/>")
        z.write(motor, "resources/bldc_motor.fmu")
    bad, says = _hostile(kind, ssp, tmp_path)
    with pytest.raises(ScenarioError) as info:
        load_scenario(bad)
    assert str(info.value).startswith(f"{bad}: ") and says in str(info.value)
    assert "\n" not in str(info.value)
    _nothing_left(tmp_path, cache_root)


def test_cosim_run_of_a_hostile_ssp_is_one_error_line(cache_root, tmp_path):
    ssp = tmp_path / "src.ssp"
    with zipfile.ZipFile(ssp, "w") as z:
        z.writestr("SystemStructure.ssd", "<x/>")
    bad, _ = _hostile("dotdot", ssp, tmp_path)
    proc = subprocess.run([sys.executable, "-m", "cosim.cli", "run", str(bad), "--no-progress"],
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert proc.returncode == 2
    err = proc.stderr.strip().splitlines()
    assert len(err) == 1 and str(bad) in err[0] and "outside the archive" in err[0], err
    _nothing_left(tmp_path, cache_root)


def test_entity_expansion_in_a_model_description_is_refused(motor, cache_root, tmp_path):
    bad = _copy(motor, tmp_path / "laughs.fmu", replace={"modelDescription.xml": BILLION_LAUGHS})
    with pytest.raises(FmuLoadError) as info:
        FmuInstance(bad, "motor")
    assert f"{bad}/modelDescription.xml:2: a DOCTYPE declaration" in str(info.value)
    _nothing_left(tmp_path, cache_root)


def test_entity_expansion_in_an_ssd_is_refused_with_its_line(tmp_path, cache_root):
    ssd = tmp_path / "laughs.ssd"
    ssd.write_bytes(
        BILLION_LAUGHS.replace(b"fmiModelDescription", b"ssd:SystemStructureDescription")
    )
    with pytest.raises(ScenarioError, match=rf"^{ssd}:2: a DOCTYPE declaration"):
        load_scenario(ssd)
    ssp = tmp_path / "laughs.ssp"
    with zipfile.ZipFile(ssp, "w") as z:
        z.writestr("SystemStructure.ssd", ssd.read_bytes())
    with pytest.raises(ScenarioError, match=rf"^{ssp}/SystemStructure.ssd:2: a DOCTYPE"):
        load_scenario(ssp)


def test_the_size_limit_is_stated_and_can_be_changed(motor, cache_root, tmp_path, monkeypatch):
    size = sum(i.file_size for i in zipfile.ZipFile(motor).infolist())
    monkeypatch.setenv(archive.ENV_MAX_BYTES, str(size - 1))
    with pytest.raises(archive.ArchiveError, match=f"set {archive.ENV_MAX_BYTES} to raise it"):
        cache.extracted(motor)
    _nothing_left(tmp_path, cache_root)
    monkeypatch.setenv(archive.ENV_MAX_BYTES, f"{size}")
    assert (cache.extracted(motor) / "modelDescription.xml").is_file()
    # beyond the default: a declared 3.5 GiB passes with a 4G override (until it is unpacked,
    # where the member's real size is checked: 1000 bytes, not what it declared)
    bomb, _ = _hostile("bomb_declared", motor, tmp_path)
    monkeypatch.setenv(archive.ENV_MAX_BYTES, "4G")
    with archive.open_zip(bomb):
        pass
    with pytest.raises(archive.ArchiveError, match="unpacks to 1000 bytes, not the 3500000000"):
        cache.extracted(bomb)
    for bad in ("0", "-1", "lots", "1.5G"):
        monkeypatch.setenv(archive.ENV_MAX_BYTES, bad)
        with pytest.raises(ValueError, match=rf"^{archive.ENV_MAX_BYTES} must be a size >= 1 "):
            archive.max_bytes()


def test_extract_atomic_leaves_the_whole_folder_or_nothing(motor, tmp_path):
    target = tmp_path / "out" / "motor"
    target.parent.mkdir()
    bad, _ = _hostile("symlink", motor, tmp_path)
    with pytest.raises(archive.ArchiveError):
        archive.extract_atomic(bad, target)
    assert list(target.parent.iterdir()) == []
    assert archive.extract_atomic(motor, target) == target
    assert archive.extract_atomic(motor, target) == target  # there already: kept
    assert [p.name for p in target.parent.iterdir()] == ["motor"]
    names = {str(p.relative_to(target)) for p in target.rglob("*") if p.is_file()}
    assert names == {i.filename for i in zipfile.ZipFile(motor).infolist() if not i.is_dir()}


@pytest.mark.parametrize(
    "name",
    ["../x", "a/../../x", "/abs", "\\\\host\\share\\x", "C:/x", "c:x", "a\\..\\..\\x", "a\0b"],
)
def test_member_names_outside_the_folder(name):
    assert archive.member_parts(name) is None


def test_member_names_inside_the_folder():
    assert archive.member_parts("binaries/linux64/m.so") == ["binaries", "linux64", "m.so"]
    assert archive.member_parts("./a//b/") == ["a", "b"]
    assert archive.member_parts("a/..b") == ["a", "..b"]


def test_a_member_both_file_and_folder_is_refused(tmp_path):
    path = tmp_path / "both.zip"
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("a", b"file")
        z.writestr("a/b", b"inside")
    with pytest.raises(archive.ArchiveError, match="'a' is both a file and a folder"):
        archive.extract(path, tmp_path / "into")
    assert not (tmp_path / "into").exists()
