"""Shared pytest configuration: the `slow` marker is opt-in (--run-slow)."""

import pytest


def pytest_addoption(parser):
    parser.addoption("--run-slow", action="store_true", default=False, help="run tests marked slow")


def pytest_collection_modifyitems(config, items):
    if config.getoption("--run-slow"):
        return
    skip_slow = pytest.mark.skip(reason="slow test: run with --run-slow")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip_slow)


def readline_within(stream, seconds: float) -> str:
    """The next line of a child's pipe, or fail the test after ``seconds`` (never hang)."""
    import threading

    box: list[str] = []
    reader = threading.Thread(target=lambda: box.append(stream.readline()), daemon=True)
    reader.start()
    reader.join(seconds)
    if not box:
        pytest.fail(f"no line from the child process within {seconds} s")
    return box[0]
