"""CI and the images name no package host: `.ci/docker-engine` takes the Debian source from the
machine's apt configuration only (one-line and deb822 sources), and stops in one line when it
names none; nothing in the repository hard-codes a public package host."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
ENGINE = ROOT / ".ci" / "docker-engine"

pytestmark = pytest.mark.skipif(shutil.which("bash") is None, reason="bash is not installed")


def _engine(function: str, apt: Path) -> subprocess.CompletedProcess:
    """Call one function of .ci/docker-engine (sourced: nothing else runs) on the apt folder."""
    script = f'. "$1"; {function} "$2"'
    return subprocess.run(["bash", "-c", script, "test", str(ENGINE), str(apt)],
                          capture_output=True, text=True, timeout=30)  # fmt: skip


def _apt(tmp_path: Path, files: dict[str, str]) -> Path:
    apt = tmp_path / "apt"
    (apt / "sources.list.d").mkdir(parents=True)
    for name, text in files.items():
        (apt / name).write_text(text)
    return apt


DEB822 = """\
Types: deb
# a comment line inside a stanza
URIs: http://mirror.invalid/disabled
Suites: bookworm
Components: main
Enabled: no

Types: deb-src deb
URIs: http://mirror.invalid/debian
  http://second.invalid/debian
Suites: bookworm bookworm-updates
Components: main

Types: deb
URIs: http://mirror.invalid/debian-security
Suites: bookworm-security
Components: main
"""


def test_deb822_sources_are_read(tmp_path):
    disabled = DEB822.replace("mirror", "x")  # not a *.sources file: apt ignores it
    apt = _apt(tmp_path, {"sources.list.d/debian.sources": DEB822,
                          "sources.list.d/other.sources.disabled": disabled})  # fmt: skip
    assert _engine("debian_mirror", apt).stdout.strip() == "http://mirror.invalid/debian"
    assert _engine("security_mirror", apt).stdout.strip() == "http://mirror.invalid/debian-security"


def test_one_line_sources_are_read(tmp_path):
    text = (
        "# deb http://commented.invalid/debian bookworm main\n"
        "deb-src http://src.invalid/debian bookworm main\n"
        "deb [arch=amd64 signed-by=/usr/share/keyrings/k.gpg] http://one.invalid/debian "
        "bookworm main  # trailing comment\n"
        "deb http://one.invalid/debian-security bookworm-security main\n"
    )
    apt = _apt(tmp_path, {"sources.list": "", "sources.list.d/main.list": text})
    assert _engine("debian_mirror", apt).stdout.strip() == "http://one.invalid/debian"
    assert _engine("security_mirror", apt).stdout.strip() == "http://one.invalid/debian-security"


def test_no_source_is_one_line_and_no_fallback(tmp_path):
    apt = _apt(tmp_path, {"sources.list": "deb http://other.invalid/ubuntu jammy main\n"})
    proc = _engine("debian_mirror", apt)
    assert proc.returncode == 1 and proc.stdout == ""
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "no 'deb' source for Debian bookworm" in lines[0], lines
    assert str(apt / "sources.list") in lines[0]
    proc = _engine("security_mirror", apt)  # none: the image gets none (make_base says so)
    assert proc.returncode == 0 and proc.stdout == ""


#: public package hosts (the registries and distribution mirrors people hard-code)
PACKAGE_HOSTS = re.compile(
    r"\b(deb|security|archive|ftp|snapshot|download)\.(debian|ubuntu)\.(org|com)\b"
    r"|\b(pypi|pythonhosted|anaconda|npmjs|rubygems|crates)\.(org|com|io)\b"
    r"|\bregistry\.(npmjs|yarnpkg)\.(org|com)\b|\bproxy\.golang\.org\b",
    re.IGNORECASE,
)


def _tracked() -> list[Path]:
    try:
        out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True,
                             timeout=30, check=True).stdout  # fmt: skip
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout: the tracked files are unknown")
    return [ROOT / n for n in out.decode().split("\0") if n]


def test_no_file_names_a_package_host():
    found = []
    for path in _tracked():
        try:
            text = path.read_text(encoding="utf-8")
        except (UnicodeDecodeError, OSError):
            continue  # binary (images) or gone
        for n, line in enumerate(text.splitlines(), 1):
            if PACKAGE_HOSTS.search(line):
                found.append(f"{path.relative_to(ROOT)}:{n}: {line.strip()}")
    assert found == []


def test_ci_and_docker_files_name_no_host():
    """What the images are built from comes from the machine (apt, pip) or the caller."""
    url = re.compile(r"\b(https?|ftp)://(?!127\.0\.0\.1|localhost)[A-Za-z0-9]", re.IGNORECASE)
    found = []
    for path in _tracked():
        rel = path.relative_to(ROOT)
        if rel.parts[0] not in (".ci", "docker") and not rel.name.startswith("docker-compose"):
            continue
        try:
            text = path.read_text(encoding="utf-8")
        except (UnicodeDecodeError, OSError):
            continue
        found += [f"{rel}:{n}: {ln.strip()}" for n, ln in enumerate(text.splitlines(), 1)
                  if url.search(ln)]  # fmt: skip
    assert found == []
