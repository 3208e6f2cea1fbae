"""What every phase of a flight shares (:class:`Pilot`): the settings, the connection and its
MAVSDK plugins, the vehicle's state, the receivers (record, sink), and the helpers that turn a
MAVSDK call, a wait or a lost link into a :class:`~flightstack.offboard.errors.FlightError`
naming the phase.
"""

from __future__ import annotations

import asyncio
import math
import shutil
import tempfile
import time
from pathlib import Path

from flightstack.mission.missions import Mission
from flightstack.offboard.config import FlightConfig, run_plan
from flightstack.offboard.errors import (
    Aborted,
    FenceBreached,
    FlightError,
    LinkLost,
    YieldedToPX4,
    result_name,
)
from flightstack.offboard.outputs import Recorder, Sink
from flightstack.offboard.telemetry import VehicleState

#: s within which PX4 must report the mode it accepted (it reports its mode in its 1 Hz
#: HEARTBEAT); a mode not seen by then counts as PX4 having chosen another
MODE_CONFIRM = 3.0

#: the folders MAVSDK makes in the temporary folder for each system it hears (component
#: metadata) and does not remove when it is destroyed
MAVSDK_TMP_PREFIX = "mavsdk-component-metadata-"


def mavsdk_tmp_folders() -> set[Path]:
    """MAVSDK's component-metadata folders in the temporary folder now."""
    return set(Path(tempfile.gettempdir()).glob(MAVSDK_TMP_PREFIX + "*"))


class Pilot:
    """One connection to one vehicle flying one mission (see :func:`flightstack.offboard.fly`)."""

    def __init__(
        self,
        missions: dict[str, Mission],
        config: FlightConfig,
        sink: Sink | None,
        abort,
        recorder: Recorder | None = None,
        follower=None,
    ):
        self.missions = dict(missions)  # {reference: Mission}
        #: --follow's targets (flightstack.offboard.follow.Follower), else None
        self.follower = follower
        self.mission = self.missions[config.references[0]]
        self.config = config
        self.sink = sink or Sink()
        self.recorder = recorder or Recorder()
        self.plan = run_plan(config)
        self.labels = [label for label, _, _ in self.plan]
        self.run_index = 0
        self.abort = abort or asyncio.Event()
        self.state = VehicleState()
        self.mav = None
        self.mavsdk_tmp_before: set[Path] = set()  # MAVSDK's folders there before connecting
        self.system = None
        self.telemetry = self.action = self.offboard = self.direct = None  # MAVSDK plugins
        self.tasks: list[asyncio.Task] = []
        self.offboard_active = False
        self.transport: str | None = None  # "offboard" (plugin) or "direct" (raw MAVLink)
        self.in_air = False
        self.target_system = 1
        self.hover_thrust: float | None = None  # PX4's MPC_THR_HOVER, for rates runs
        self.param = None  # MAVSDK's param plugin
        self.vehicle: dict[str, float | None] = {}  # PX4's parameters as read
        self.fence_restore: dict[str, float] = {}  # PX4's fence parameters before the upload
        self.home: tuple[float, float, float] | None = None  # NED where the vehicle armed
        self.armed_at = math.nan
        self.armed_seen = False
        self.landing = False  # the disarm is expected
        self.frame = None  # the flight's one mission frame (LocalFrame), set at the anchor
        self.anchor_ned: tuple[float, float, float] | None = None  # where it settled
        # what PX4's mode may be now (None: not watched), since when, and the mode it must
        # report within MODE_CONFIRM s
        self.allowed_modes: frozenset[str] | None = None
        self.watch_since = -math.inf
        self.confirm_mode: str | None = None
        self.run_label: str | None = None
        self.run_t0 = math.nan
        # the setpoints sent while PX4 is in offboard: the last send and the longest gap
        self.last_send = math.nan
        self.longest_gap = 0.0
        self.longest_gap_where = ""
        self.gap_where = ""
        self.hold_stream = None  # the hold streamed between runs (phases.HoldStream)
        self.plugin_holds = 0  # holds left to MAVSDK's offboard plugin's own re-sending

    def fail(self, stage: str, message: str, cls=FlightError) -> FlightError:
        """The error of ``stage``, with the vehicle's latest status texts."""
        recent = self.state.recent_messages()
        return cls(stage, message + (f" (vehicle says: {recent})" if recent else ""))

    async def call(self, stage: str, coro, timeout: float | None = None):
        """Await a MAVSDK call; errors and timeouts become FlightError naming ``stage``."""
        timeout = self.config.action_timeout if timeout is None else timeout
        try:
            return await asyncio.wait_for(coro, timeout)
        except TimeoutError:
            raise self.fail(stage, f"no answer within {timeout:g} s") from None
        except FlightError:
            raise
        except asyncio.CancelledError:
            raise
        except Exception as exc:  # MAVSDK errors carry .result (an IntEnum)
            raise self.fail(stage, f"{result_name(exc)}: {exc}") from exc

    async def until(
        self, stage: str, predicate, timeout: float, describe=None, watchdog: bool = False
    ):
        """Wait until ``predicate()`` holds, re-checked on every telemetry change."""
        deadline = time.monotonic() + timeout
        while not predicate():
            if self.abort.is_set():
                raise Aborted(stage, "interrupted")
            if watchdog:
                self.watch(stage)
            left = deadline - time.monotonic()
            if left <= 0:
                what = describe() if describe else "condition not met"
                raise self.fail(stage, f"timed out after {timeout:g} s: {what}")
            self.state.changed.clear()
            try:
                await asyncio.wait_for(self.state.changed.wait(), min(left, 0.2))
            except TimeoutError:
                pass

    def check_link(self, stage: str) -> None:
        """LinkLost when MAVSDK reports the system gone or no position came for too long."""
        age = self.state.position_age()
        if not self.state.connected or age > self.config.link_timeout:
            why = (
                "MAVSDK reports the system disconnected"
                if not self.state.connected
                else (f"no local position for {age:.2f} s (limit {self.config.link_timeout:g} s)")
            )
            raise self.fail(stage, f"link lost: {why}; setpoint stream stopped", LinkLost)

    # -- watching PX4 ----------------------------------------------------------------------------
    def expect(self, modes, confirm: str | None = None) -> None:
        """From now on PX4's mode may only change to one of ``modes`` (None: not watched);
        ``confirm``: the mode PX4 must report within :data:`MODE_CONFIRM` s."""
        self.allowed_modes = None if modes is None else frozenset(modes)
        self.watch_since = time.monotonic()
        self.confirm_mode = confirm
        if confirm is not None and self.state.flight_mode == confirm:
            self.confirm_mode = None

    def when(self, t: float) -> str:
        """``at t = … s of run …`` (on the run's clock), or the time since arming."""
        if self.run_label is not None and math.isfinite(self.run_t0):
            return f"at t = {t - self.run_t0:.2f} s of run {self.run_label}"
        if math.isfinite(self.armed_at):
            return f"{t - self.armed_at:.2f} s after arming"
        return "before arming"

    def yielded(self, stage: str, mode: str, t: float, note: str = "") -> YieldedToPX4:
        recent = self.state.recent_messages()
        text = f"interrupted by PX4 ({mode} {self.when(t)})"
        if note:
            text += f": {note}"
        text += "; setpoint stream stopped, nothing commanded over PX4's choice"
        if recent:
            text += f" (vehicle says: {recent})"
        return YieldedToPX4(stage, text, mode, t - self.run_t0 if self.run_label else None)

    def watch(self, stage: str) -> None:
        """Every check a tick in the air makes: the link (:meth:`check_link`), PX4's arming
        and mode (PX4 disarmed, or left the modes :meth:`expect` allows: YieldedToPX4), and
        the fence around home (FenceBreached)."""
        self.check_link(stage)
        s = self.state
        if self.in_air and self.armed_seen and not s.armed and not self.landing:
            t = next((c[0] for c in reversed(s.mode_changes) if not c[2]), time.monotonic())
            raise self.yielded(stage, "disarmed", t)
        if self.allowed_modes is not None:
            if s.mode_time > self.watch_since and s.flight_mode not in self.allowed_modes:
                raise self.yielded(stage, s.flight_mode, s.mode_time)
            if self.confirm_mode is not None:
                if s.flight_mode == self.confirm_mode:
                    self.confirm_mode = None
                elif time.monotonic() - self.watch_since > MODE_CONFIRM:
                    raise self.yielded(
                        stage,
                        s.flight_mode,
                        time.monotonic(),
                        f"PX4 accepted {self.confirm_mode} but still reports {s.flight_mode} "
                        f"{MODE_CONFIRM:g} s later",
                    )
        fence = self.config.fence
        if fence is not None and self.home is not None and self.in_air and s.has_position():
            hn, he, hd = self.home
            why = fence.breach(s.north - hn, s.east - he, hd - s.down)
            if why is not None:
                raise self.fail(
                    stage, f"fence breached {self.when(time.monotonic())}: {why}", FenceBreached
                )

    def note_send(self) -> None:
        """A setpoint went out: the longest gap between two while PX4 is in offboard."""
        now = time.monotonic()
        if self.offboard_active and math.isfinite(self.last_send):
            gap = now - self.last_send
            if gap > self.longest_gap:
                self.longest_gap, self.longest_gap_where = gap, self.gap_where
        self.last_send = now if self.offboard_active else math.nan

    def check_record(self, stage: str) -> None:
        """FlightError when the record could not be written (the flight then lands)."""
        if self.recorder.failure is not None:
            raise self.fail("record", f"{self.recorder.failure}; landing")

    def end_record(self, last_k: int | None, status: str) -> None:
        try:
            self.recorder.end_run(last_k, status)
        except OSError as exc:
            if self.recorder.failure is None:  # else that failure is what gets reported
                self.recorder.failure = f"cannot finish the run's files: {exc.strerror or exc}"
        if status == "done":
            self.check_record("end of run")

    async def close(self) -> None:
        """End the telemetry tasks and the connection."""
        for task in self.tasks:
            task.cancel()
        for task in self.tasks:
            try:
                await task
            except BaseException:  # noqa: BLE001 - the streams end with the connection
                pass
        if self.mav is not None:
            if self.direct is not None:
                self.direct.destroy()
                self.direct = None
            self.mav.destroy()
            self.mav = None
            # what MAVSDK left in the temporary folder while this connection was open
            for folder in mavsdk_tmp_folders() - self.mavsdk_tmp_before:
                shutil.rmtree(folder, ignore_errors=True)
