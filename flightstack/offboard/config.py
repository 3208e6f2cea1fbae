"""How to fly: the settings of one flight (:class:`FlightConfig`) and the runs they make
(:func:`run_plan`).

Plain data: nothing here talks to a vehicle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from flightstack.mission.safety import LIMIT_MARGIN, Fence, SafetyLimits, check_margin, check_rate
from flightstack.mission.setpoints import CLOSED_LOOP_MODES, check_mode
from flightstack.mission.tracking import STALE_AFTER

DEFAULT_CONNECTION = "udpin://0.0.0.0:14540"
#: Hz of PX4's rate loop in lockstep with the co-simulated x500 (``flightstack hil``): one
#: HIL_SENSOR/HIL_ACTUATOR_CONTROLS exchange per 4 ms (measured, issue "The rates mode's own
#: roughness", PX4 v1.15.2 SITL 2026-12-24)
HIL_LOOP_RATE = 250.0
#: Hz of PX4 1.15's SIH loop (its 4 ms default loop period), which paces PX4's rate loop in
#: ``flightstack sitl``; not re-measured here
SIH_LOOP_RATE = 250.0


def beat_reason(rate: float, loop_rate: float | None) -> str | None:
    """Why ticks at ``rate`` Hz beat with PX4's loop at ``loop_rate`` Hz (None: they do not,
    or the loop is unknown): a tick must last a whole number of PX4's cycles, else PX4 holds
    the ticks for ⌊n⌋ and ⌈n⌉ cycles alternately and its outputs carry a line at the beat
    frequency."""
    if loop_rate is None:
        return None
    n = loop_rate / rate
    if abs(n - round(n)) <= 1e-6 * n and round(n) >= 1:
        return None
    divisors = ", ".join(f"{loop_rate / k:.4g}" for k in range(1, 13) if loop_rate / k >= 20.0)
    if n < 1.0:
        return (f"{rate:g} Hz is faster than PX4's {loop_rate:g} Hz loop: PX4 uses one tick per "
                f"cycle and never sees the others; take a divisor of {loop_rate:g} Hz: "
                f"{divisors}")  # fmt: skip
    from fractions import Fraction

    lo = math.floor(n)
    # the hold pattern (⌊n⌋ and ⌈n⌉ cycles) repeats every q ticks, n = p / q in lowest terms
    pattern = rate / Fraction(n).limit_denominator(1000).denominator
    return (f"{rate:g} Hz beats with PX4's {loop_rate:g} Hz loop: a tick lasts {n:.3g} of its "
            f"cycles, so PX4 holds the ticks for {lo} and {lo + 1} cycles in turn (a pattern "
            f"repeating at {pattern:.4g} Hz in its outputs); take a divisor of {loop_rate:g} Hz: "
            f"{divisors}")  # fmt: skip


@dataclass(frozen=True)
class FlightConfig:
    """How to fly (times in s, distances in m, rate in Hz).

    connection        MAVSDK connection URL
    rate              setpoint stream rate, 20..250 Hz
    modes             setpoint modes flown one after another ("pvay", "pva", "pv", "p")
    takeoff_altitude  climb above the ground before offboard starts
    heading_deg       NED heading of the mission's +x axis; None = align the start yaw with the
                      vehicle's yaw (no yaw jump)
    hold              time holding the end point after each run (settling is measured there)
    prestream         setpoints streamed before switching to offboard (PX4 wants > 1 s)
    settle_tolerance  3-D position error below which the vehicle counts as settled
    link_timeout      no local position for this long = link lost
    stale_after       a tick whose estimate (or truth) is older than this is not counted as
                      tracking (see flightstack.mission.tracking)
    estimator_window  before arming, wait until the estimator's reported position accuracy
                      has not improved by more than ``estimator_tolerance`` (a fraction) over
                      this many seconds; 0 = do not wait for the estimator
    references        the missions' profiles flown (a named mission's legs: "smooth", or a
                      baseline of the same duration, see flightstack.mission.missions); with
                      several, every setpoint mode is flown with each, references outer
    runs              explicit (mode, reference) pairs flown in this order instead of every
                      mode with every reference; each mode and reference must be in
                      ``modes`` and ``references``; empty = the full product
    rates_rate        loop rate of the ``rates`` mode (body rates + thrust computed at every
                      tick from the estimate), 20..250 Hz; 125 divides PX4's 250 Hz loop
    rates_ramp        s over which a ``rates`` run's feedback is ramped in from the reference's
                      own rates and thrust (the handover: flightstack.mission.rates.RatesLaw)
    px4_loop_rate     Hz of PX4's loop the ticks are put on (hil: :data:`HIL_LOOP_RATE`, sitl:
                      :data:`SIH_LOOP_RATE`; None = unknown): with it, ticks go out on PX4's
                      clock (its stamps) at a fixed phase of its cycles, and a ``rates_rate``
                      that beats with it is refused (:func:`beat_reason`)
    clock             "px4": the ticks on PX4's boot clock (as its stamps map it, see
                      flightstack.offboard.telemetry.Px4Clock) once it is known, else this
                      process's; "local": this process's monotonic clock
    hover_thrust      PX4's normalised hover thrust for the ``rates`` mode's thrust; None = read
                      MPC_THR_HOVER from PX4 before the first ``rates`` run
    fence             the geofence around home (flightstack.mission.safety.Fence): checked
                      over every run before arming, uploaded to PX4 (GF_*), checked in
                      flight at every tick; None = no fence
    limit_margin      the fraction of PX4's speed and tilt limits (read from PX4) a mission
                      may use
    anchor_speed      the mission frame is anchored once the estimate's mean speed over
                      ``anchor_window`` s is at most this (m/s) and it moved at most
                      ``anchor_speed × anchor_window`` m in that window
    anchor_timeout    s to wait for that after the takeoff; then the flight is refused in
                      the air (and lands)
    late_after        ``rates``: a tick this much later than its time, or an estimate (position
                      or attitude) older than ``stale_after``, or the estimate outside the
                      geofence or the altitude band (from half ``min_altitude``), makes the
                      run fall back to a position hold at the reference point of that tick for
                      the rest of the run (stated in flight.json)
    """

    connection: str = DEFAULT_CONNECTION
    rate: float = 50.0
    modes: tuple[str, ...] = ("pvay",)
    takeoff_altitude: float = 2.5
    heading_deg: float | None = None
    hold: float = 5.0
    prestream: float = 1.5
    settle_tolerance: float = 0.15
    connect_timeout: float = 30.0
    ready_timeout: float = 180.0
    action_timeout: float = 15.0
    takeoff_timeout: float = 60.0
    land_timeout: float = 120.0
    link_timeout: float = 1.5
    stale_after: float = STALE_AFTER
    estimator_window: float = 5.0
    estimator_tolerance: float = 0.05
    limits: SafetyLimits = field(default_factory=SafetyLimits)
    references: tuple[str, ...] = ("smooth",)
    runs: tuple[tuple[str, str], ...] = ()
    rates_rate: float = 125.0
    rates_ramp: float = 0.5
    px4_loop_rate: float | None = None
    clock: str = "px4"
    hover_thrust: float | None = None
    late_after: float = 0.05
    fence: Fence | None = field(default_factory=Fence)
    limit_margin: float = LIMIT_MARGIN
    anchor_speed: float = 0.1
    anchor_window: float = 1.0
    anchor_timeout: float = 20.0

    def __post_init__(self):
        check_rate(self.rate)
        check_margin(self.limit_margin)
        check_rate(self.rates_rate)
        if not (isinstance(self.rates_ramp, int | float) and 0.0 <= self.rates_ramp <= 10.0):
            raise ValueError(f"rates_ramp must be in [0, 10] s, got {self.rates_ramp!r}")
        if self.clock not in ("px4", "local"):
            raise ValueError(f"clock must be 'px4' or 'local', got {self.clock!r}")
        if self.px4_loop_rate is not None:
            if not (isinstance(self.px4_loop_rate, int | float)
                    and 20.0 <= self.px4_loop_rate <= 10000.0):  # fmt: skip
                raise ValueError(
                    f"px4_loop_rate must be in [20, 10000] Hz or None, got {self.px4_loop_rate!r}"
                )
        if self.hover_thrust is not None and not (
            isinstance(self.hover_thrust, int | float) and 0.05 <= self.hover_thrust <= 0.95
        ):
            raise ValueError(
                f"hover_thrust must be in [0.05, 0.95] or None, got {self.hover_thrust!r}"
            )
        from cosim.trajectory.missions import REFERENCES

        if isinstance(self.references, str) or not self.references:
            raise ValueError(f"references must be a non-empty sequence, got {self.references!r}")
        for r in self.references:
            if r not in REFERENCES:
                raise ValueError(f"reference must be one of {', '.join(REFERENCES)}, got {r!r}")
        object.__setattr__(self, "references", tuple(self.references))
        if isinstance(self.modes, str) or not self.modes:
            raise ValueError(
                f"modes must be a non-empty sequence of setpoint modes, got {self.modes!r}"
            )
        object.__setattr__(self, "modes", tuple(check_mode(m) for m in self.modes))
        runs = tuple((str(m), str(r)) for m, r in self.runs)
        for m, r in runs:
            if m not in self.modes or r not in self.references:
                raise ValueError(
                    f"run {m}:{r}: its mode must be one of {self.modes} and its reference one "
                    f"of {self.references}"
                )
        object.__setattr__(self, "runs", runs)
        if "rates" in self.modes:
            why = beat_reason(self.rates_rate, self.px4_loop_rate)
            if why is not None:
                raise ValueError(f"rates_rate {why}")
        if not isinstance(self.connection, str) or "://" not in self.connection:
            raise ValueError(
                f"connection must be a MAVSDK URL like 'udpin://0.0.0.0:14540', got "
                f"{self.connection!r}"
            )
        for name in (
            "takeoff_altitude",
            "settle_tolerance",
            "connect_timeout",
            "ready_timeout",
            "action_timeout",
            "takeoff_timeout",
            "land_timeout",
            "link_timeout",
            "stale_after",
            "late_after",
            "anchor_speed",
            "anchor_window",
            "anchor_timeout",
        ):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        if not 0.0 < self.estimator_tolerance < 1.0:
            raise ValueError(
                f"estimator_tolerance must be in (0, 1), got {self.estimator_tolerance!r}"
            )
        for name in ("hold", "prestream", "estimator_window"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} (s) must be a finite number >= 0, got {value!r}")
        if self.heading_deg is not None and not math.isfinite(self.heading_deg):
            raise ValueError(
                f"heading_deg must be a finite number or None, got {self.heading_deg!r}"
            )


def stream_rate(config: FlightConfig, mode: str) -> float:
    """The tick rate (Hz) of a run of ``mode``."""
    return config.rates_rate if mode in CLOSED_LOOP_MODES else config.rate


def run_labels(modes) -> list[str]:
    """File labels: the mode, numbered (``pva1``, ``pva2``) when a mode is flown more than once."""
    modes = list(modes)
    seen: dict[str, int] = {}
    labels = []
    for m in modes:
        seen[m] = seen.get(m, 0) + 1
        labels.append(m if modes.count(m) == 1 else f"{m}{seen[m]}")
    return labels


def run_plan(config: FlightConfig) -> list[tuple[str, str, str]]:
    """The runs of a flight: (label, setpoint mode, reference), ``config.runs`` when given, else
    every mode with each reference (references outer); labels are the modes (``pva``, ``pva2``,
    ...) with one reference, else ``<mode>_<reference>``."""
    pairs = list(config.runs) or [(m, r) for r in config.references for m in config.modes]
    names = [m if len(config.references) == 1 else f"{m}_{r}" for m, r in pairs]
    return [(label, m, r) for label, (m, r) in zip(run_labels(names), pairs, strict=True)]
