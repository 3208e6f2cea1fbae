"""What every phase of a flight shares (:class:`Pilot`): the settings, the connection and its
MAVSDK plugins, the vehicle's state, the receivers (record, sink), and the helpers that turn a
MAVSDK call, a wait or a lost link into a :class:`~flightstack.offboard.errors.FlightError`
naming the phase.
"""

from __future__ import annotations

import asyncio
import shutil
import tempfile
import time
from pathlib import Path

from flightstack.mission.missions import Mission
from flightstack.offboard.config import FlightConfig, run_plan
from flightstack.offboard.errors import Aborted, FlightError, LinkLost, result_name
from flightstack.offboard.outputs import Recorder, Sink
from flightstack.offboard.telemetry import VehicleState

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
    ):
        self.missions = dict(missions)  # {reference: Mission}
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
                self.check_link(stage)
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
