"""The session check of tests/conftest.py: a test session runs under a private TMPDIR and fails,
naming them, when entries are left in it; a session that leaves nothing passes, and the private
folder is gone afterwards either way."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent

PROBE = """
import os
import tempfile


def test_probe():
    assert os.environ["TMPDIR"] == tempfile.gettempdir()
    if os.environ.get("LEAK"):
        tempfile.mkdtemp(prefix="left-behind-")
"""


@pytest.mark.parametrize("leak", [False, True])
def test_a_session_that_leaves_entries_in_tmpdir_fails_naming_them(tmp_path, leak):
    suite = tmp_path / "suite"
    suite.mkdir()
    shutil.copy(HERE / "conftest.py", suite / "conftest.py")
    (suite / "test_probe.py").write_text(PROBE)
    outer = tmp_path / "outer-tmp"
    outer.mkdir()
    env = dict(os.environ, TMPDIR=str(outer), LEAK="1" if leak else "")
    env.pop("PYTEST_DEBUG_TEMPROOT", None)
    cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "--rootdir",
           str(suite), str(suite / "test_probe.py")]  # fmt: skip
    run = subprocess.run(cmd, cwd=suite, env=env, capture_output=True, text=True, timeout=300)
    if leak:
        assert run.returncode == 1, run.stdout + run.stderr
        assert "the tests left 1 entry in the temporary folder (TMPDIR): left-behind-" in run.stdout
    else:
        assert run.returncode == 0, run.stdout + run.stderr
        assert "left" not in run.stdout
    # the session's own folder went; what stays is pytest's own tmp_path root, as without it
    assert [p.name for p in outer.iterdir() if p.name.startswith("cosim-tests-")] == []
