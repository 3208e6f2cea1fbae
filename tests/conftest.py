"""Shared pytest configuration: the `slow` marker is opt-in (--run-slow); the session runs
under a private temporary folder and fails, naming them, when entries are left in it (the test
suite leaves TMPDIR as it found it); helpers of several test files (waiting on observable
progress, checking that something has not happened yet without depending on the machine's
load, a private mount namespace for a tiny tmpfs, a missing tool or an unreachable package
index: a skip, or a failure under ``CI=true``); what several test modules build, built once
per test run whichever xdist worker asks first (the native FMUs, the test models, fresh
virtual environments); the xdist groups that keep tests on one machine-wide resource one at
a time."""

import contextlib
import fcntl
import os
import shutil
import tempfile
from pathlib import Path

import pytest


def unavailable(reason: str):
    """Skip the test with ``reason`` -- or, under ``CI=true`` (where every tool the suite uses is
    installed and the package index is reachable), fail it, so CI cannot pass by skipping."""
    if os.environ.get("CI") == "true":
        pytest.fail(f"CI=true: {reason}", pytrace=False)
    pytest.skip(reason)


def require(tool: str, purpose: str) -> str:
    """The path of the executable ``tool``, or :func:`unavailable` saying what it is for."""
    import shutil

    path = shutil.which(tool)
    if path is None:
        unavailable(f"{tool} is not installed ({purpose})")
    return path


@contextlib.contextmanager
def file_lock(path: Path):
    """Hold an exclusive lock on the file ``path`` (made if missing) for the ``with`` block:
    between the processes of the run (the xdist workers) and between threads alike (each
    holder opens the file itself)."""
    with open(path, "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


def shared_dir(tmp_path_factory, name: str) -> Path:
    """The folder ``name`` shared by every process of this test run: in the run's pytest base
    folder (an xdist worker's own base folder is one level below it: ``popen-gw<N>``), made on
    first use. pytest removes it with the base folder (it keeps the last three runs')."""
    base = tmp_path_factory.getbasetemp()
    root = base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base
    folder = root / name
    folder.mkdir(exist_ok=True)
    return folder


def session_fmu_dir() -> Path:
    """The session's folder of the native FMUs (``COSIM_FMU_DIR``, set in
    :func:`pytest_configure`): every ``cosim run`` of the tests builds into it and takes them
    from it, and so do the modules' FMU fixtures (:func:`session_fmus`)."""
    return Path(os.environ["COSIM_FMU_DIR"])


def session_fmus(kinds=None, fmi_version: int = 2) -> dict[str, Path]:
    """``{kind: path}`` of the native FMUs of ``kinds`` (default: every native kind), FMI 2.0
    or 3.0, in :func:`session_fmu_dir`: ``ensure_built`` there, under the builder's own lock
    file, so each is zipped (and, where the installed binaries are older than the C sources,
    compiled) once per run whichever module or worker asks first: the same builder and sources as
    a folder of each module's own (a rebuild of unchanged sources is the same archive byte for
    byte: tests/test_fmi_cache.py), not built again per module and per worker."""
    from cosim.fmus.build import ensure_built

    return ensure_built(session_fmu_dir(), kinds, fmi_version)


def shared_test_fmu(tmp_path_factory, model: str, fmi_version: int, *args, **kwargs) -> Path:
    """``build_test_fmu(model, fmi_version, <folder>, *args, **kwargs)`` (cosim/fmus/testmodels)
    into one folder of the run (:func:`shared_dir` ``testmodels``), under a lock per variant:
    the modules that use the same test model compile it once per run, not once per module and
    worker. tests/test_testmodels.py builds its own in a folder of its own (it tests the
    builder's cache on its folder)."""
    from cosim.fmus.testmodels.build import build_test_fmu

    folder = shared_dir(tmp_path_factory, "testmodels")
    key = "-".join(map(str, (model, fmi_version, *args, *sorted(kwargs.items()))))
    with file_lock(folder / f".{''.join(c if c.isalnum() else '_' for c in key)}.lock"):
        return build_test_fmu(model, fmi_version, folder, *args, **kwargs)


def pytest_addoption(parser):
    parser.addoption("--run-slow", action="store_true", default=False, help="run tests marked slow")


def pytest_configure(config):
    """A private TMPDIR for the session (this process and every child it starts), inside the
    one the session was started with; pytest's own ``tmp_path`` folders stay where they were
    (``PYTEST_DEBUG_TEMPROOT``); the FMU extraction cache in the session folder too, unless
    ``COSIM_CACHE_DIR`` says where it is; the built FMUs in the checkout's build/fmus unless
    ``COSIM_FMU_DIR`` says where."""
    found = tempfile.gettempdir()
    session = Path(tempfile.mkdtemp(prefix="cosim-tests-", dir=found))
    private = session / "tmp"
    private.mkdir()
    # as open as the folder it stands for: tests hand folders in it to other uids (setpriv)
    session.chmod(0o755)
    private.chmod(0o1777)
    os.environ.setdefault("PYTEST_DEBUG_TEMPROOT", found)
    os.environ["TMPDIR"] = str(private)
    tempfile.tempdir = str(private)
    os.environ.setdefault("COSIM_CACHE_DIR", str(session / "cache"))
    # the FMUs of the shipped kinds: built once into the checkout's build/fmus and shared by
    # every test and process of the session (the user's default, the cache, is tested apart:
    # tests/test_python_api.py)
    checkout = Path(__file__).resolve().parent.parent
    os.environ.setdefault("COSIM_FMU_DIR", str(checkout / "build" / "fmus"))
    config.stash[_PRIVATE_TMP] = (session, private, found)


_PRIVATE_TMP = pytest.StashKey[tuple]()


@pytest.hookimpl(trylast=True)
def pytest_sessionfinish(session, exitstatus):
    """After every fixture is torn down: fail the session when the private TMPDIR is not
    empty, naming what is left; then remove the session folder."""
    config = session.config
    if _PRIVATE_TMP not in config.stash:
        return
    folder, private, found = config.stash[_PRIVATE_TMP]
    left = sorted(p.name for p in private.iterdir()) if private.is_dir() else []
    tempfile.tempdir = found
    shutil.rmtree(folder, ignore_errors=True)
    if left:
        shown = ", ".join(left[:20]) + (f" and {len(left) - 20} more" if len(left) > 20 else "")
        reporter = config.pluginmanager.get_plugin("terminalreporter")
        line = (f"the tests left {len(left)} entr{'ies' if len(left) != 1 else 'y'} in the "
                f"temporary folder (TMPDIR): {shown}")  # fmt: skip
        if reporter is not None:
            reporter.write("\n")
            reporter.write_line(f"FAILED {line}", red=True, bold=True)
        if session.exitstatus == pytest.ExitCode.OK:
            session.exitstatus = pytest.ExitCode.TESTS_FAILED


# Tests on a machine-wide resource (the network namespaces as hosts: veth pairs on one bridge,
# marker ``netns``; the Docker engine: marker ``docker``, the compose file's other tests with
# them): with pytest-xdist (``-n 2 --dist loadgroup``, the README's test command) they run one
# after the other on one worker (one xdist group), while the other worker takes the rest of
# the suite. The two kinds share no resource, but each is heavy (the compose check runs ten
# containers, the namespace suites a lockstep across hosts through delaying relays): side by
# side on the machine's two cores they would leave nothing to the rest of the suite and
# stretch each other's timeouts, for a gain the worker time does not promise (the group is
# under half of the suite's worker time, so one worker carries it while the other takes the
# rest either way).
_ONE_AT_A_TIME = {"netns", "docker"}
_ONE_AT_A_TIME_FILES = {"test_multihost.py", "test_faults_netns.py", "test_sweep_hosts.py",
                        "test_sweep_netns.py", "test_compose.py"}  # fmt: skip


def pytest_collection_modifyitems(config, items):
    one_at_a_time = pytest.mark.xdist_group("hosts")
    for item in items:
        if _ONE_AT_A_TIME & set(item.keywords) or item.path.name in _ONE_AT_A_TIME_FILES:
            item.add_marker(one_at_a_time)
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


def wait_for(predicate, timeout=30.0, what="condition"):
    """Poll an observable condition (never a fixed sleep deciding the outcome)."""
    import time

    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            pytest.fail(f"{what} not reached within {timeout:g} s")
        time.sleep(0.01)


def quiet_until(predicate, t0: float, until: float) -> int:
    """Check ``predicate`` (nothing happened yet) again and again while the clock is before
    ``t0 + until``; the number of checks made then. A check counts only when the clock read
    *after* it is still before the limit, so a busy machine never makes it fail: it makes
    fewer checks. ``t0`` is a ``time.monotonic()`` read before whatever starts the rule's clock
    (the lower side of an interval rule: nothing on disk before half the interval)."""
    import time

    checks = 0
    while True:
        ok = predicate()
        if time.monotonic() >= t0 + until:
            return checks
        assert ok, f"happened {time.monotonic() - t0:.3f} s after the start, before {until} s"
        checks += 1
        time.sleep(0.01)


def data_lines(path) -> int:
    """Lines after the header of a file being written (0 while it does not exist)."""
    try:
        return max(path.read_bytes().count(b"\n") - 1, 0)
    except FileNotFoundError:
        return 0


def mount_namespace() -> str | None:
    """``unshare`` when this process may mount a tmpfs in a private mount namespace (root and
    an unshare binary), else None (the test then skips, saying so)."""
    import shutil
    import subprocess

    unshare = shutil.which("unshare")
    if unshare is None:
        return None
    probe = subprocess.run(
        [unshare, "-m", "sh", "-c", "mount -t tmpfs -o size=64k cosim-probe /mnt"],
        capture_output=True,
    )
    return unshare if probe.returncode == 0 else None


@pytest.fixture
def stand_in_px4(tmp_path):
    """A PX4 build folder of a shell script that exits at once (bin/px4, etc/init.d-posix/rcS):
    enough for ``flightstack hil``'s checks before anything starts."""
    build = tmp_path / "build"
    (build / "bin").mkdir(parents=True)
    (build / "etc" / "init.d-posix").mkdir(parents=True)
    (build / "etc" / "init.d-posix" / "rcS").write_text("# stand-in\n")
    px4 = build / "bin" / "px4"
    px4.write_text("#!/bin/sh\nexit 0\n")
    px4.chmod(0o755)
    return px4
