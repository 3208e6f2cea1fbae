"""What a flight hands out: the record of each run (:class:`RunRecord`), the flight's result,
and the two receivers the flight tells as it goes — a :class:`Recorder` (the run folder,
:class:`flightstack.record.FolderRecorder`) and a :class:`Sink` (zenoh,
:class:`flightstack.publish.ZenohSink`). The base classes here keep nothing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flightstack.mission.frames import LocalFrame
from flightstack.mission.missions import Mission
from flightstack.mission.safety import MissionPeaks
from flightstack.mission.setpoints import SetpointTable
from flightstack.mission.tracking import STALE_AFTER, derived
from flightstack.offboard.config import FlightConfig


@dataclass
class RunRecord:
    """One mission run: what was sent and what the vehicle estimated, tick by tick."""

    mode: str
    frame: LocalFrame
    table: SetpointTable
    estimate: np.ndarray  # (ticks, len(ESTIMATE_COLUMNS)), NaN where not reached
    send_times: np.ndarray  # monotonic s of each send, relative to the first tick
    missed_ticks: int
    ticks_sent: int

    def tracking(self, stale_after: float = STALE_AFTER) -> dict[str, np.ndarray]:
        """Per tick: estimate and truth in the mission frame and the errors (tracking.derived)."""
        t = self.table
        return derived(
            self.frame, t.reference, self.estimate, stale_after,
            send_time=self.send_times, table_t=t.t, table_reference=t.reference,
        )  # fmt: skip


@dataclass
class FlightResult:
    mission: Mission
    config: FlightConfig
    peaks: MissionPeaks
    runs: list[RunRecord]
    ground_down: float
    messages: list[str]


class Sink:
    """Receives every run's frame and every tick (for publishing); the default does nothing."""

    def start_run(self, mode: str, frame: LocalFrame) -> None:
        pass

    def tick(self, mode: str, t: float, reference, ned, estimate) -> None:  # noqa: D401
        pass


class Recorder:
    """What the flight tells its record; this one keeps nothing (see :class:`FolderRecorder`)."""

    failure: str | None = None

    def begin(self, meta: dict) -> None:
        pass

    def begin_run(self, label: str, mode: str, frame: LocalFrame, table, stale_after: float):
        pass

    def annotate(self, **fields) -> None:
        """Facts about the flight for flight.json (written with its next update)."""

    def annotate_run(self, **fields) -> None:
        """Facts about the current run for flight.json (written with the run's next update)."""

    def tick(self, k: int, send_time: float, snapshot: tuple) -> None:
        pass

    def end_run(self, last_k: int | None = None, status: str = "done") -> None:
        pass

    def finish(self, status: str, **extra) -> None:
        pass
