"""The latest vehicle state, kept up to date by MAVSDK telemetry streams.

Each stream runs as an asyncio task writing into :class:`VehicleState`; the setpoint loop
reads a consistent snapshot at every tick. ``position_time`` (monotonic seconds) is the
arrival time of the latest local position: the link watchdog compares it with the clock.
"""

from __future__ import annotations

import asyncio
import collections
import math
import time
from dataclasses import dataclass, field


@dataclass
class VehicleState:
    north: float = math.nan
    east: float = math.nan
    down: float = math.nan
    v_north: float = math.nan
    v_east: float = math.nan
    v_down: float = math.nan
    roll: float = math.nan  # rad
    pitch: float = math.nan  # rad
    yaw: float = math.nan  # rad, NED heading
    armed: bool = False
    flight_mode: str = "UNKNOWN"
    landed_state: str = "UNKNOWN"
    connected: bool = True
    local_position_ok: bool = False
    armable: bool = False
    position_time: float = -math.inf
    position_count: int = 0
    attitude_time: float = -math.inf
    status_texts: collections.deque = field(default_factory=lambda: collections.deque(maxlen=8))
    changed: asyncio.Event | None = None

    def has_position(self) -> bool:
        return all(math.isfinite(v) for v in (self.north, self.east, self.down))

    def position_age(self, now: float | None = None) -> float:
        return (time.monotonic() if now is None else now) - self.position_time

    def notify(self) -> None:
        if self.changed is not None:
            self.changed.set()

    def recent_messages(self) -> str:
        return " | ".join(self.status_texts)


async def _follow(stream, update) -> None:
    async for item in stream:
        update(item)


def start_streams(telemetry, system, state: VehicleState) -> list[asyncio.Task]:
    """Tasks copying MAVSDK's telemetry streams into ``state``."""
    state.changed = asyncio.Event()

    def on_position(pv):
        state.north, state.east, state.down = (
            pv.position.north_m,
            pv.position.east_m,
            pv.position.down_m,
        )
        state.v_north, state.v_east, state.v_down = (
            pv.velocity.north_m_s,
            pv.velocity.east_m_s,
            pv.velocity.down_m_s,
        )
        state.position_time = time.monotonic()
        state.position_count += 1
        state.notify()

    def on_attitude(e):
        state.roll, state.pitch, state.yaw = (
            math.radians(e.roll_deg),
            math.radians(e.pitch_deg),
            math.radians(e.yaw_deg),
        )
        state.attitude_time = time.monotonic()

    def on_armed(armed):
        state.armed = bool(armed)
        state.notify()

    def on_mode(mode):
        state.flight_mode = getattr(mode, "name", str(mode))
        state.notify()

    def on_landed(landed):
        state.landed_state = getattr(landed, "name", str(landed))
        state.notify()

    def on_health(h):
        state.local_position_ok = bool(h.is_local_position_ok)
        state.armable = bool(h.is_armable)
        state.notify()

    def on_text(s):
        kind = getattr(getattr(s, "type", None), "name", "")
        state.status_texts.append(f"{kind} {s.text}".strip())

    def on_connected(c):
        state.connected = bool(c)
        state.notify()

    pairs = [
        (telemetry.subscribe_position_velocity_ned(), on_position),
        (telemetry.subscribe_attitude_euler(), on_attitude),
        (telemetry.subscribe_armed(), on_armed),
        (telemetry.subscribe_flight_mode(), on_mode),
        (telemetry.subscribe_landed_state(), on_landed),
        (telemetry.subscribe_health(), on_health),
        (telemetry.subscribe_status_text(), on_text),
        (system.is_connected_state(), on_connected),
    ]
    return [asyncio.create_task(_follow(stream, fn)) for stream, fn in pairs]
