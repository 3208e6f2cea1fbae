"""The FMU extraction cache (cosim.fmi.cache): keyed by the file's content, extracted once for
every run and process, concurrent processes agree on one entry, a lost race is harmless, what a
killed extraction left is swept, bounded, listed and cleared by `cosim fmus cache`."""

from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from cosim.cli import main as cosim_main
from cosim.fmi import FmuInstance, FmuLoadError, cache
from cosim.fmi.catalogue import DEFAULT_FMU_DIR, build_fmus


@pytest.fixture(scope="module")
def fmus() -> dict[str, Path]:
    return build_fmus(DEFAULT_FMU_DIR, ["bldc_motor", "controller", "trajectory"])


@pytest.fixture
def cache_dir(tmp_path, monkeypatch) -> Path:
    root = tmp_path / "cache"
    monkeypatch.setenv("COSIM_CACHE_DIR", str(root))
    return root / "fmus"


@pytest.fixture
def extractions(monkeypatch) -> list[Path]:
    """The archives the cache extracts from now on (the real extraction, counted)."""
    done: list[Path] = []
    real = cache._extract

    def counted(path, into):
        done.append(Path(path))
        real(path, into)

    monkeypatch.setattr(cache, "_extract", counted)
    return done


def _entry_dirs(root: Path) -> list[str]:
    return sorted(p.name for p in root.iterdir() if not p.name.startswith("."))


def _rezip(src: Path, dst: Path, extra: dict[str, bytes]) -> Path:
    """A copy of the FMU archive ``src`` with ``extra`` members added."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            zout.writestr(item, zin.read(item.filename))
        for name, data in extra.items():
            zout.writestr(name, data)
    return dst


def test_one_extraction_per_content_whatever_the_file_name(fmus, cache_dir, extractions, tmp_path):
    src = fmus["bldc_motor"]
    folder = cache.extracted(src)
    assert folder == cache_dir / cache.digest(src)
    assert (folder / "modelDescription.xml").is_file()
    assert (folder / "binaries" / "linux64" / "bldc_motor.so").is_file()
    assert cache.extracted(src) == folder
    copy = tmp_path / "renamed.fmu"
    shutil.copy2(src, copy)
    assert cache.extracted(copy) == folder  # the same bytes: the same entry
    assert extractions == [src]
    changed = _rezip(src, tmp_path / "changed.fmu", {"documentation/extra.txt": b"x"})
    other = cache.extracted(changed)
    assert other != folder and (other / "documentation" / "extra.txt").read_bytes() == b"x"
    assert extractions == [src, changed]
    assert _entry_dirs(cache_dir) == sorted([folder.name, other.name])
    info = json.loads((folder / cache.INFO_NAME).read_text())
    assert info["sha256"] == folder.name and info["source"] == str(src.resolve())


def test_the_hosts_load_from_the_cache(fmus, cache_dir, extractions):
    with FmuInstance(fmus["bldc_motor"], "m1") as a, FmuInstance(fmus["bldc_motor"], "m2") as b:
        assert a.fmu.unzipDirectory == b.fmu.unzipDirectory == str(cache_dir / cache.digest(
            fmus["bldc_motor"]))  # fmt: skip
    assert extractions == [fmus["bldc_motor"]]


def test_where_the_cache_is(monkeypatch, tmp_path):
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    monkeypatch.delenv("COSIM_CACHE_DIR", raising=False)
    monkeypatch.delenv("XDG_CACHE_HOME", raising=False)
    assert cache.fmu_cache_dir() == tmp_path / "home" / ".cache" / "cosim" / "fmus"
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/ignored")  # the XDG specification says so
    assert cache.cache_root() == tmp_path / "home" / ".cache" / "cosim"
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache.cache_root() == tmp_path / "xdg" / "cosim"
    monkeypatch.setenv("COSIM_CACHE_DIR", str(tmp_path / "own"))
    assert cache.fmu_cache_dir() == tmp_path / "own" / "fmus"


def test_concurrent_processes_agree_on_one_entry(fmus, cache_dir):
    src = fmus["trajectory"]
    code = "import sys; from cosim.fmi.cache import extracted; print(extracted(sys.argv[1]))"
    procs = [subprocess.Popen([sys.executable, "-c", code, str(src)], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for _ in range(4)]  # fmt: skip
    results = [p.communicate(timeout=120) for p in procs]
    assert [p.returncode for p in procs] == [0] * 4, [err for _, err in results]
    assert {out.strip() for out, _ in results} == {str(cache_dir / cache.digest(src))}
    assert sorted(p.name for p in cache_dir.iterdir()) == [".lock", cache.digest(src)]


def test_a_lost_race_uses_the_winners_entry(fmus, cache_dir, monkeypatch):
    """Where no lock can be taken, a process whose rename loses keeps the winner's entry and
    throws its own copy away."""
    import fcntl

    def refuse(fd, op):
        raise OSError(37, "No locks available")

    monkeypatch.setattr(fcntl, "flock", refuse)
    src = fmus["controller"]
    entry = cache_dir / cache.digest(src)
    real = cache._extract

    def racing(path, into):
        real(path, into)
        shutil.copytree(into, entry)  # another process renamed its copy first
        (entry / "winner").write_text("w")

    monkeypatch.setattr(cache, "_extract", racing)
    assert cache.extracted(src) == entry
    assert (entry / "winner").is_file()
    assert sorted(p.name for p in cache_dir.iterdir()) == [".lock", entry.name]


def test_what_a_killed_extraction_left_is_swept(fmus, cache_dir):
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    host = socket.gethostname()
    cache_dir.mkdir(parents=True)
    dead = cache_dir / f".partial-{'0' * 64}-{host}-{gone.pid}-abcd"
    alive = cache_dir / f".partial-{'1' * 64}-{host}-1-abcd"  # pid 1 runs
    elsewhere = cache_dir / f".partial-{'2' * 64}-another-host-{gone.pid}-abcd"
    for p in (dead, alive, elsewhere):
        (p / "binaries").mkdir(parents=True)
    cache.extracted(fmus["bldc_motor"])
    assert not dead.exists()
    assert alive.is_dir() and elsewhere.is_dir()  # maybe still extracting: left alone


def test_entries_are_bounded_least_recently_used_first(fmus, cache_dir, monkeypatch):
    monkeypatch.setattr(cache, "MAX_ENTRIES", 2)
    a, b, c = (cache.extracted(fmus[k]) for k in ("bldc_motor", "controller", "trajectory"))
    assert _entry_dirs(cache_dir) == sorted([b.name, c.name])
    os.utime(b, (1, 1))  # b used long ago: the next extraction drops it, not c
    assert cache.extracted(fmus["bldc_motor"]) == a
    assert _entry_dirs(cache_dir) == sorted([a.name, c.name])


def test_an_archive_that_cannot_be_extracted_is_one_load_error(fmus, cache_dir, tmp_path):
    bad = _rezip(fmus["bldc_motor"], tmp_path / "bad.fmu", {"/etc/cosim-evil": b"x"})
    with pytest.raises(ValueError, match="outside the archive's folder"):
        cache.extracted(bad)
    with pytest.raises(FmuLoadError, match=r"cannot read FMU file .*bad\.fmu.*outside the arch"):
        FmuInstance(bad, "motor")
    assert _entry_dirs(cache_dir) == [] and [p.name for p in cache_dir.iterdir()] == [".lock"]


def test_an_unusable_cache_folder_names_itself_and_the_variable(fmus, tmp_path, monkeypatch):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    monkeypatch.setenv("COSIM_CACHE_DIR", str(blocker / "cache"))
    with pytest.raises(cache.CacheError) as info:
        cache.extracted(fmus["bldc_motor"])
    assert str(blocker / "cache" / "fmus") in str(info.value)
    assert "COSIM_CACHE_DIR" in str(info.value)
    with pytest.raises(FmuLoadError, match="COSIM_CACHE_DIR"):
        FmuInstance(fmus["bldc_motor"], "motor")


def test_missing_file_is_named(cache_dir, tmp_path):
    with pytest.raises(FileNotFoundError, match="nothing.fmu"):
        cache.extracted(tmp_path / "nothing.fmu")


def test_cosim_fmus_cache_lists_and_clears(fmus, cache_dir, capsys):
    assert cosim_main(["fmus", "cache"]) == 0
    assert capsys.readouterr().out.startswith(f"{cache_dir}: 0 entries, 0 B")
    for kind in ("bldc_motor", "controller"):
        cache.extracted(fmus[kind])
    assert cosim_main(["fmus", "cache"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith(f"{cache_dir}: 2 entries, ")
    assert len(out) == 3
    for kind in ("bldc_motor", "controller"):
        line = next(ln for ln in out[1:] if ln.split()[0] == cache.digest(fmus[kind])[:12])
        assert kind in line and str(fmus[kind].resolve()) in line
    listed = {e.sha256: e for e in cache.entries()}
    assert all(e.size > 0 for e in listed.values())
    assert listed[cache.digest(fmus["controller"])].model == "controller"
    assert cosim_main(["fmus", "cache", "--clear"]) == 0
    assert capsys.readouterr().out.startswith("removed 2 cached FMU extractions")
    assert cache.entries() == [] and _entry_dirs(cache_dir) == []
    assert (cache.extracted(fmus["bldc_motor"]) / "modelDescription.xml").is_file()


def test_stored_files_are_written_once_per_content(cache_dir):
    files = {"planet.xml": "<planet/>", "aircraft/a/a.xml": b"<fdm_config/>"}
    folder = cache.stored("jsbsim", files)
    assert folder.parent == cache.cache_root() / "jsbsim"
    assert (folder / "aircraft" / "a" / "a.xml").read_bytes() == b"<fdm_config/>"
    inode = (folder / "planet.xml").stat().st_ino
    assert cache.stored("jsbsim", dict(reversed(files.items()))) == folder  # order is no key
    assert (folder / "planet.xml").stat().st_ino == inode  # not written again
    other = cache.stored("jsbsim", {**files, "planet.xml": "<planet radius='1'/>"})
    assert other != folder and other.parent == folder.parent
    for bad in ("/etc/passwd", "../outside.xml"):
        with pytest.raises(ValueError, match="relative and inside the folder"):
            cache.stored("jsbsim", {bad: "x"})
    with pytest.raises(ValueError, match="namespace must be one of jsbsim"):
        cache.stored("fmus", files)
    cache.clear()
    assert not folder.exists() and not other.exists()


def test_an_unchanged_rebuild_is_the_same_file_and_extracts_nothing(
    cache_dir, extractions, tmp_path
):
    """Every member of a native FMU carries the fixed time stamp, so building unchanged sources
    again gives the same bytes: the cache finds the entry and extracts nothing."""
    from cosim.fmus.build import ZIP_TIME, build_all

    first = build_all(str(tmp_path / "a"), kinds=["gain"])["gain"]
    with zipfile.ZipFile(first) as z:
        assert {info.date_time for info in z.infolist()} == {ZIP_TIME}
    cache.extracted(first)
    again = build_all(str(tmp_path / "b"), kinds=["gain"])["gain"]
    assert again.read_bytes() == first.read_bytes()
    assert cache.extracted(again) == cache.extracted(first)
    assert extractions == [first]
