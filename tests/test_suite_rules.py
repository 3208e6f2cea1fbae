"""The rules the test suite keeps about itself (tests/conftest.py): a missing tool or an
unreachable package index skips the test saying why, but fails it under ``CI=true``; the
project's own modules are imported plainly, never through ``pytest.importorskip``."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from conftest import require, unavailable

TESTS = Path(__file__).resolve().parent


@pytest.mark.parametrize("ci", [None, "false", "true"])
def test_unavailable_skips_except_under_ci(monkeypatch, ci):
    if ci is None:
        monkeypatch.delenv("CI", raising=False)
    else:
        monkeypatch.setenv("CI", ci)
    expected = pytest.fail.Exception if ci == "true" else pytest.skip.Exception
    with pytest.raises(expected, match="no index reachable"):
        unavailable("no index reachable")
    with pytest.raises(expected, match="cosim-no-such-tool is not installed"):
        require("cosim-no-such-tool", "a tool nobody has")


def test_require_returns_the_path_of_a_tool_that_is_there(monkeypatch):
    monkeypatch.setenv("CI", "true")
    assert Path(require("sh", "the shell")).name == "sh"


def test_no_importorskip_of_the_projects_own_modules():
    own = re.compile(r"importorskip\(\s*[\"'](cosim|fmus|flightstack)\b")
    offenders = [f"{path.name}:{n}" for path in sorted(TESTS.glob("*.py"))
                 for n, line in enumerate(path.read_text().splitlines(), 1)
                 if own.search(line)]  # fmt: skip
    assert offenders == []
