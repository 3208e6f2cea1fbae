"""Start and stop PX4 SITL: the SIH quadrotor (headless, no external simulator), or an airframe
given by its environment (:mod:`flightstack.px4.hil`: the MAVLink-simulator quad-X).

The PX4 build is found from an explicit path or ``PX4_SITL_BIN``: either the ``px4`` binary
(``<build>/bin/px4``) or the build folder holding ``bin/px4`` and ``etc``. Each start uses a
fresh working folder (parameters, dataman), so runs do not inherit each other's parameters;
the working folder is deleted afterwards, but PX4's console output and its flight logs (the
``.ulg`` files, the only record of the simulator's truth) are kept in ``keep``: PX4 writes its
console to ``keep/px4.log`` and its logs into ``keep/log/<date>/`` directly (the working
folder's ``log`` is a link there), so they survive even if this process is killed.

PX4 binds its MAVLink UDP ports on all interfaces, and takes its instance lock and command
socket at fixed paths in /tmp (``/tmp/px4_lock-0``, ``/tmp/px4-sock-0``: a second PX4 on the
machine refuses to start, even in another network namespace). ``flightstack sitl --isolate``
(:func:`isolated_command`) runs PX4 and the flight in new network and mount namespaces: only
loopback, and a private /tmp (:func:`private_tmp`) into which the paths under /tmp the flight
needs (its run folder, a mission file, ...) are bound from the real one. Otherwise make sure
nothing else uses ports 14540/14550/14580/18570 or runs PX4.
"""

from __future__ import annotations

import contextlib
import ctypes
import fcntl
import os
import pathlib
import shutil
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import time

#: environment of the SIH quadrotor airframe (PX4 1.15: airframe 10040 sihsim_quadx)
SIH_ENV = {"PX4_SYS_AUTOSTART": "10040", "PX4_SIMULATOR": "sihsim", "PX4_SIM_MODEL": "sihsim_quadx"}
#: PX4 variables that select the simulator: removed from the environment PX4 inherits, so
#: only the airframe's own (``env``) count
SIM_VARIABLES = ("PX4_SYS_AUTOSTART", "PX4_SIMULATOR", "PX4_SIM_MODEL", "PX4_SIM_HOST_ADDR",
                 "PX4_SIM_HOSTNAME", "PX4_GZ_WORLD")  # fmt: skip
READY_LINE = "Ready for takeoff"
STARTED_LINE = "Startup script returned successfully"


def find_px4(path: str | os.PathLike | None = None) -> pathlib.Path:
    """The px4 binary from ``path`` or ``PX4_SITL_BIN``; ``ValueError`` saying what is missing."""
    given = path if path is not None else os.environ.get("PX4_SITL_BIN")
    if not given:
        raise ValueError(
            "no PX4 SITL build given: set PX4_SITL_BIN or pass --px4 PATH "
            "(the px4 binary of a px4_sitl_default build)"
        )
    p = pathlib.Path(given).expanduser()
    if p.is_dir():
        p = p / "bin" / "px4"
    if not p.is_file() or not os.access(p, os.X_OK):
        raise ValueError(f"PX4 SITL binary not found or not executable: {p}")
    if not (p.parent.parent / "etc" / "init.d-posix" / "rcS").is_file():
        raise ValueError(
            f"{p} is not inside a PX4 SITL build (no etc/init.d-posix/rcS beside bin/)"
        )
    return p


def stop_group(
    proc: subprocess.Popen,
    first=signal.SIGINT,
    wait: float = 10.0,
    grace: float = 5.0,
    sweep: bool = False,
) -> int | None:
    """Stop ``proc``, the leader of its own process group: ``first`` to the group and up to
    ``wait`` s for it to exit, then SIGTERM and SIGKILL with ``grace`` s each; with ``sweep`` a
    last SIGKILL to the group for anything it left there. The exit code."""
    for sig, limit in ((first, wait), (signal.SIGTERM, grace), (signal.SIGKILL, grace)):
        if proc.poll() is not None:
            break
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            break
        try:
            proc.wait(limit)
        except subprocess.TimeoutExpired:
            continue
    if sweep:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
    return proc.returncode


def bring_up_loopback() -> None:
    """Set ``lo`` up in the current network namespace (SIOCSIFFLAGS, needs CAP_NET_ADMIN)."""
    siocgifflags, siocsifflags, iff_up = 0x8913, 0x8914, 0x1
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        req = struct.pack("16sH14s", b"lo", 0, b"\0" * 14)
        flags = struct.unpack("16sH14s", fcntl.ioctl(s.fileno(), siocgifflags, req))[1]
        fcntl.ioctl(
            s.fileno(), siocsifflags, struct.pack("16sH14s", b"lo", flags | iff_up, b"\0" * 14)
        )


def _dies_with(parent: int):
    """A ``preexec_fn`` that ties the child to this process: should this process end without
    stopping it (killed, or aborted inside a library), the kernel sends the child SIGKILL
    (Linux's PR_SET_PDEATHSIG; kept across exec, so through ``nice`` too). None where there is
    no ``prctl``."""
    try:
        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None
    pr_set_pdeathsig = 1

    def tie() -> None:  # in the child, between fork and exec: nothing but two system calls
        prctl(pr_set_pdeathsig, int(signal.SIGKILL))
        if os.getppid() != parent:  # the parent ended before the tie was made
            os._exit(1)

    return tie


class Px4Sitl:
    """A PX4 SITL process; ``start()``, ``wait_ready()``, ``stop()`` (or use ``with``).
    ``env``: the variables selecting the airframe and simulator (default: SIH); ``nice``: the
    niceness PX4 runs at (0: this process's)."""

    def __init__(
        self,
        binary: pathlib.Path,
        workdir: str | os.PathLike | None = None,
        log_path: str | os.PathLike | None = None,
        keep: str | os.PathLike | None = None,
        env: dict[str, str] | None = None,
        nice: int = 0,
    ):
        self.binary = pathlib.Path(binary)
        self.env = dict(SIH_ENV if env is None else env)
        self.nice = int(nice)
        self.etc = self.binary.parent.parent / "etc"
        self._tmp = None  # a working folder of its own, removed by cleanup()
        if workdir is None:
            # beside the kept files when there are some, so that even a killed run leaves
            # nothing in the temporary folder
            if keep is not None:
                self._tmp = str(pathlib.Path(keep) / "rootfs")
            else:
                self._tmp = tempfile.mkdtemp(prefix="px4-sitl-")
            workdir = self._tmp
        self.workdir = pathlib.Path(workdir)
        self.keep = pathlib.Path(keep) if keep is not None else None
        if log_path:
            self.log_path = pathlib.Path(log_path)
        elif self.keep is not None:
            self.log_path = self.keep / "px4.log"
        else:
            self.log_path = self.workdir / "px4.log"
        self.proc: subprocess.Popen | None = None
        self._copy_logs_from: tuple[pathlib.Path, set] | None = None

    def start(self) -> Px4Sitl:
        self.workdir.mkdir(parents=True, exist_ok=True)
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        if self.keep is not None:
            kept = self.keep / "log"
            kept.mkdir(parents=True, exist_ok=True)
            link = self.workdir / "log"
            if not link.exists() and not link.is_symlink():
                link.symlink_to(kept.resolve(), target_is_directory=True)
            elif link.resolve() != kept.resolve():  # a given working folder with its own logs
                self._copy_logs_from = (link, set(link.rglob("*.ulg")))
        env = {k: v for k, v in os.environ.items() if k not in SIM_VARIABLES}
        env.update(self.env)
        self._log = open(self.log_path, "wb")  # noqa: SIM115 - closed in stop()
        cmd = [str(self.binary), "-d", "-w", str(self.workdir), str(self.etc)]
        nice = shutil.which("nice")
        if self.nice and nice is not None:  # nice execs PX4: the same process
            cmd = [nice, "-n", str(self.nice), *cmd]
        self.proc = subprocess.Popen(
            cmd,
            cwd=self.workdir,
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=self._log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            preexec_fn=_dies_with(os.getpid()),
        )
        return self

    def output(self) -> str:
        try:
            return self.log_path.read_text(errors="replace")
        except FileNotFoundError:
            return ""

    def wait_ready(self, timeout: float = 90.0, line: str = READY_LINE) -> float:
        """Seconds until ``line`` appears in the output; ``RuntimeError`` on exit or timeout."""
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout:
            if line in self.output():
                return time.monotonic() - t0
            if self.proc is None or self.proc.poll() is not None:
                code = None if self.proc is None else self.proc.returncode
                tail = "\n".join(self.output().splitlines()[-10:])
                raise RuntimeError(f"PX4 SITL exited (code {code}) before '{line}':\n{tail}")
            time.sleep(0.2)
        raise RuntimeError(
            f"PX4 SITL did not print '{line}' within {timeout:g} s (log: {self.log_path})"
        )

    def stop(self, timeout: float = 10.0) -> int | None:
        """SIGINT, then SIGTERM, then SIGKILL to PX4's own process group; its exit code."""
        proc = self.proc
        if proc is None:
            return None
        stop_group(proc, signal.SIGINT, timeout)
        self._log.close()
        self.proc = None
        self._collect_logs()
        return proc.returncode

    def flight_logs(self) -> list[pathlib.Path]:
        """The .ulg files kept (sorted)."""
        if self.keep is None:
            return sorted((self.workdir / "log").rglob("*.ulg"))
        return sorted((self.keep / "log").rglob("*.ulg"))

    def _collect_logs(self) -> None:
        """Copy the .ulg files this run added to a given working folder's own log folder."""
        if self._copy_logs_from is None or self.keep is None:
            return
        source, before = self._copy_logs_from
        for ulg in sorted(set(source.rglob("*.ulg")) - before):
            target = self.keep / "log" / ulg.relative_to(source)
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ulg, target)

    def cleanup(self) -> None:
        if self._tmp is not None:
            shutil.rmtree(self._tmp, ignore_errors=True)

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()


def isolated_command(argv: list[str]) -> list[str]:
    """``argv`` of this program run again in new network (loopback only) and mount namespaces
    (mounts there are private: ``unshare`` makes them so)."""
    unshare = shutil.which("unshare")
    if unshare is None:
        raise ValueError("--isolate needs the 'unshare' program (util-linux)")
    return [unshare, "-n", "-m", "--", sys.executable, "-m", "flightstack.cli", *argv]


@contextlib.contextmanager
def _temporary_folder_in(tmp: pathlib.Path):
    """While the private /tmp is mounted: a TMPDIR that lay under the real /tmp (now hidden by
    the tmpfs) becomes the private /tmp itself, so that what PX4, MAVSDK and this process put in
    the temporary folder goes with the tmpfs (MAVSDK aborts on a TMPDIR that does not exist)."""
    before = os.environ.get("TMPDIR")
    hidden = bool(before) and tmp in pathlib.Path(os.path.abspath(before)).parents
    if hidden:
        os.environ["TMPDIR"] = str(tmp)
        tempfile.tempdir = None
    try:
        yield
    finally:
        if hidden:
            os.environ["TMPDIR"] = before
            tempfile.tempdir = None


def private_tmp(keep) -> contextlib.AbstractContextManager:
    """A fresh tmpfs on /tmp (in this process's own mount namespace), with the paths of ``keep``
    that lie under the real /tmp bound into it at the same paths (missing folders are created in
    the real /tmp first; files must exist), and so are this interpreter's prefix and import
    paths. A context manager; needs CAP_SYS_ADMIN and ``mount``.

    The real /tmp stays reachable through a bind mount on an empty folder in /run, made for the
    purpose and removed on exit. A TMPDIR under the real /tmp is the private /tmp while it is
    mounted (:func:`_temporary_folder_in`).
    """
    mount, umount = shutil.which("mount"), shutil.which("umount")
    if mount is None or umount is None:
        raise RuntimeError("--isolate needs the 'mount' and 'umount' programs (util-linux)")
    real = pathlib.Path("/tmp").resolve()
    # this interpreter and what it imports lazily, should they live under /tmp themselves
    own = [sys.prefix, os.path.dirname(sys.executable), *(p for p in sys.path if p)]
    wanted: list[pathlib.Path] = []
    for p in [*keep, *own]:
        p = pathlib.Path(os.path.abspath(p))
        if p == real or real not in p.parents:
            continue
        if not p.exists():
            if str(p) in map(str, own):
                continue
            p.mkdir(parents=True, exist_ok=True)  # a run folder that does not exist yet
        wanted.append(p)
    # a path inside another one is bound with it
    wanted = [p for p in set(wanted) if not any(q in p.parents for q in wanted)]

    def run(*cmd):
        try:
            subprocess.run(cmd, check=True, capture_output=True)
        except subprocess.CalledProcessError as exc:
            why = (exc.stderr or b"").decode(errors="replace").strip()
            raise RuntimeError(f"--isolate: cannot make a private /tmp: {why}") from None

    @contextlib.contextmanager
    def mounted():
        alias = pathlib.Path(tempfile.mkdtemp(prefix="flightstack-real-tmp-", dir="/run"))
        try:
            run(mount, "--bind", str(real), str(alias))
            try:
                run(mount, "-t", "tmpfs", "-o", "mode=1777", "flightstack-tmp", str(real))
                for p in sorted(wanted, key=lambda x: len(x.parts)):
                    source = alias / p.relative_to(real)
                    if source.is_dir():
                        p.mkdir(parents=True, exist_ok=True)
                    else:
                        p.parent.mkdir(parents=True, exist_ok=True)
                        p.touch()
                    run(mount, "--bind", str(source), str(p))
                with _temporary_folder_in(real):
                    yield
            finally:
                subprocess.run([umount, "-l", str(alias)], capture_output=True)
        finally:
            alias.rmdir()

    return mounted()
