"""Closed-form evaluation of a member of the smooth family (sinusoidal pop, smooth crackle).

A binding of the C evaluator ``fmus/trajectory/cascade.c``, where the window cascade is
written once: derivative k + 1 (crackle for the paper's four boxes) is a train of 2^k
non-overlapping pulses ±G(1 - cos 2πτ/P) starting at the subset sums of the widths with sign
(-1)^(subset size); the state (position .. derivative k) is carried exactly from segment to
segment by the nested windows, and any time is evaluated from the state at the start of its
segment with the pulse's integrals (a polynomial plus one sine/cosine term): no numerical
integration, no end-position error. The same C code serves the trajectory FMU, the planner's
array evaluation and the multi-axis missions (:mod:`cosim.trajectory.multiaxis`).
"""

from __future__ import annotations

import threading
from functools import cached_property

import numpy as np

from cosim._native import ffi, lib

from .profile import Profile
from .windows import Windows


def pulse_starts(widths) -> tuple[np.ndarray, np.ndarray]:
    """Start times (ascending) and signs of the 2^k pulses (16 crackle pulses for k = 4)."""
    k = len(widths)
    starts, signs = ffi.new("double[16]"), ffi.new("double[16]")
    lib.traj_pulse_starts([float(w) for w in widths], k, starts, signs)
    return np.array(ffi.unpack(starts, 2**k)), np.array(ffi.unpack(signs, 2**k))


def nested_state(gain: float, period: float, widths, t: float) -> list[float]:
    """Orders 0..k of the position at ``t`` through the nested windows (the exact
    segment-start states of the evaluator; ``traj_nested_state``)."""
    k = len(widths)
    out = ffi.new("double[5]")
    lib.traj_nested_state(gain, period, [float(w) for w in widths], k, float(t), out)
    return ffi.unpack(out, k + 1)


#: serialises the first-use build of the C profiles (a profile's C struct is made once, so
#: the segments of multi-axis trajectories that point at it stay valid)
_BUILD = threading.Lock()


def check_member(distance: float, windows: Windows) -> None:
    """Raise ``ValueError`` (one line) unless ``windows`` is a member of the family moving
    ``|distance|``: the nesting and ``|D| = G·P·Πw`` to a relative 1e-9
    (``traj_check_member``, fmus/trajectory/cascade.c)."""
    if not isinstance(windows, Windows):
        raise ValueError(f"windows must be a Windows instance, got {type(windows).__name__}")
    w = windows.widths
    args = (float(distance), windows.period, windows.gain, w, len(w))
    if lib.traj_check_member(*args, ffi.NULL, 0):
        msg = ffi.new("char[256]")
        lib.traj_check_member(*args, msg, 256)
        raise ValueError(ffi.string(msg).decode())


class SmoothProfile(Profile):
    """A rest-to-rest profile of the family, for a signed ``distance``.

    ``windows`` holds P, G and the widths (for |distance|; checked: the nesting and
    ``|distance| = G·P·Πw``); the profile is mirrored for a negative distance. The C profile
    (segment starts and exact segment-start states) is built on first use. Evaluation is safe
    from any number of threads (every call returns its own values).
    """

    def __init__(self, distance: float, windows: Windows):
        check_member(distance, windows)
        self.distance = float(distance)
        self.windows = windows
        self.period = windows.period
        self.gain = windows.gain
        self.widths = tuple(windows.widths)
        self.duration = windows.duration
        self.direction = 1.0 if distance >= 0 else -1.0
        self._p = None

    @classmethod
    def _planned(
        cls, distance: float, period: float, gain: float, widths: tuple, duration: float
    ) -> SmoothProfile:
        """A profile of a member that ``traj_plan_member`` (fmus/trajectory/windows.c) has just
        planned and checked: the same fields as ``SmoothProfile(distance, windows)`` (its
        ``duration`` summed there as Windows.duration), without checking again; ``windows``
        is made on first use."""
        self = object.__new__(cls)
        self.distance = distance
        self.period = period
        self.gain = gain
        self.widths = widths
        self.duration = duration
        self.direction = 1.0 if distance >= 0 else -1.0
        self._p = None
        return self

    @cached_property
    def windows(self) -> Windows:
        """P, G and the widths (set by the constructor; made on first use for a profile of
        :meth:`_planned`)."""
        return Windows._checked(self.period, self.gain, self.widths)

    def __getstate__(self) -> dict:
        """Pickled without the C profile (built again on first use), so a profile travels to
        other processes (the workers of ``cosim.sweep.engine``)."""
        state = dict(self.__dict__)
        state["_p"] = None
        return state

    def _profile(self):
        """The C ``traj_profile`` (built once, on first use)."""
        with _BUILD:
            if self._p is None:
                p = ffi.new("traj_profile *")
                msg = ffi.new("char[256]")
                widths = [float(w) for w in self.widths]
                if lib.traj_profile_init(p, self.distance, self.period, self.gain, widths,
                                         len(widths), msg, 256):  # fmt: skip
                    raise ValueError(ffi.string(msg).decode())
                self._p = p
        return self._p

    def evaluate(self, t: float) -> tuple[float, float, float, float, float, float, float]:
        """Position .. pop at one time ``t`` [s] as plain floats (``traj_profile_eval``; equal
        to :meth:`derivatives` to a few ulp). The values come back by value from C
        (``traj_profile_state``), so concurrent calls from several threads never share them."""
        return tuple(lib.traj_profile_state(self._p or self._profile(), float(t)).v)

    def peaks(self, samples: int = 0) -> dict[str, float]:
        """The exact maxima of |derivative| (closed form; ``samples`` is ignored)."""
        return self.windows.peaks()

    def derivatives(self, t) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        flat = np.ascontiguousarray(t.reshape(-1))
        out = np.empty((7, flat.size))
        lib.traj_profile_eval_many(
            self._p or self._profile(), ffi.from_buffer("double[]", flat), flat.size,
            ffi.from_buffer("double[]", out), flat.size,
        )  # fmt: skip
        return out.reshape((7,) + t.shape)
