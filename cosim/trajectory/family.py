"""Closed-form evaluation of a member of the smooth family (sinusoidal pop, smooth crackle).

Crackle is a train of 16 non-overlapping pulses ±G(1 - cos 2πτ/P), τ ∈ [0, P], starting at the
subset sums of the widths (w1, w2, w3, w4) with sign (-1)^(subset size) (DESIGN.md). Between
pulses crackle is zero and snap constant. The state (position .. snap) is carried exactly from
pulse to pulse, and any time is evaluated from the state at the start of its pulse with the
pulse's integrals H_m (polynomial + one sine/cosine term): no numerical integration, no
cancellation between distant copies.
"""

from __future__ import annotations

import math

import numpy as np

from .profile import Profile
from .windows import Windows

#: times are evaluated in chunks of this many samples (keeps the temporaries in cache)
_CHUNK = 16384


def pulse_starts(widths) -> tuple[np.ndarray, np.ndarray]:
    """Start times (ascending) and signs of the 16 crackle pulses."""
    starts, signs = [], []
    for bits in range(16):  # with nested widths, binary order is time order
        s, n = 0.0, 0
        for k in range(4):
            if bits >> k & 1:
                s += widths[k]
                n += 1
        starts.append(s)
        signs.append(-1.0 if n % 2 else 1.0)
    return np.array(starts), np.array(signs)


def pulse_integrals(tau: float, gain: float, period: float) -> tuple[float, ...]:
    """H1..H5(τ): the 1- to 5-fold integrals of G(1 - cos ωτ) from 0 (τ ≤ P)."""
    w = 2.0 * math.pi / period
    c, s = math.cos(w * tau), math.sin(w * tau)
    g = gain
    return (
        g * (tau - s / w),
        g * (tau**2 / 2 - (1 - c) / w**2),
        g * (tau**3 / 6 - tau / w**2 + s / w**3),
        g * (tau**4 / 24 - tau**2 / (2 * w**2) + (1 - c) / w**4),
        g * (tau**5 / 120 - tau**3 / (6 * w**2) + tau / w**4 - s / w**5),
    )


class SmoothProfile(Profile):
    """A rest-to-rest profile of the family, for a signed ``distance``.

    ``windows`` holds P, G and the widths (for |distance|); the profile is mirrored for a
    negative distance.
    """

    def __init__(self, distance: float, windows: Windows):
        self.distance = float(distance)
        self.windows = windows
        self.period = windows.period
        self.gain = windows.gain
        self.widths = tuple(windows.widths)
        self.duration = windows.duration
        self.direction = 1.0 if distance >= 0 else -1.0
        self._tables = None  # pulse starts, signs and carried states, built on first use

    def _pulse_tables(self):
        if self._tables is None:
            starts, signs = pulse_starts(self.widths)
            self._tables = (starts, signs, self._carry_states(starts, signs))
        return self._tables

    def _carry_states(self, starts: np.ndarray, signs: np.ndarray) -> np.ndarray:
        """(position, velocity, acceleration, jerk, snap) at each pulse start, carried exactly."""
        p, g = self.period, self.gain
        h1, h2, h3, h4, h5 = pulse_integrals(p, g, p)
        states = np.zeros((16, 5))
        x = [0.0] * 5  # position, velocity, acceleration, jerk, snap
        for i in range(16):
            states[i] = x
            sg = signs[i]
            # through the pulse (length P)
            x = taylor(x, p)
            x = [x[0] + sg * h5, x[1] + sg * h4, x[2] + sg * h3, x[3] + sg * h2, x[4] + sg * h1]
            if i < 15:  # through the gap to the next pulse (constant snap)
                x = taylor(x, starts[i + 1] - starts[i] - p)
        return states

    def peaks(self, samples: int = 0) -> dict[str, float]:
        """The exact maxima of |derivative| (closed form; ``samples`` is ignored)."""
        return self.windows.peaks()

    def derivatives(self, t) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        flat = t.reshape(-1)
        out = np.empty((7, flat.size))
        for i in range(0, flat.size, _CHUNK):
            out[:, i : i + _CHUNK] = self._evaluate(flat[i : i + _CHUNK])
        return out.reshape((7,) + t.shape)

    def _evaluate(self, t: np.ndarray) -> np.ndarray:
        p, g = self.period, self.gain
        w = 2.0 * math.pi / p
        starts, signs, states = self._pulse_tables()
        idx = np.searchsorted(starts, t, side="right") - 1
        np.clip(idx, 0, 15, out=idx)
        tau = t - starts[idx]
        tc = np.clip(tau, 0.0, p)  # time inside the pulse
        gap = tau - tc  # time after it (constant snap)
        sg = signs[idx] * g
        st = states[idx]
        c = np.cos(w * tc)
        s = np.sin(w * tc)
        omc = 1.0 - c
        w2, w3, w4, w5 = w * w, w**3, w**4, w**5
        t2 = tc * tc
        # values at the end of the in-pulse part: Taylor of the start state + pulse integrals
        sn = st[:, 4] + sg * (tc - s / w)
        jk = st[:, 3] + tc * st[:, 4] + sg * (t2 / 2 - omc / w2)
        ac = st[:, 2] + tc * (st[:, 3] + tc * st[:, 4] / 2) + sg * (tc * (t2 / 6 - 1 / w2) + s / w3)
        ve = (
            st[:, 1]
            + tc * (st[:, 2] + tc * (st[:, 3] / 2 + tc * st[:, 4] / 6))
            + sg * (t2 * (t2 / 24 - 1 / (2 * w2)) + omc / w4)
        )
        po = (
            st[:, 0]
            + tc * (st[:, 1] + tc * (st[:, 2] / 2 + tc * (st[:, 3] / 6 + tc * st[:, 4] / 24)))
            + sg * (tc * (t2 * (t2 / 120 - 1 / (6 * w2)) + 1 / w4) - s / w5)
        )
        inside = tau < p
        out = np.empty((7, t.size))
        # through the gap: constant snap
        out[0] = po + gap * (ve + gap * (ac / 2 + gap * (jk / 6 + gap * sn / 24)))
        out[1] = ve + gap * (ac + gap * (jk / 2 + gap * sn / 6))
        out[2] = ac + gap * (jk + gap * sn / 2)
        out[3] = jk + gap * sn
        out[4] = sn
        out[5] = np.where(inside, sg * omc, 0.0)
        out[6] = np.where(inside, sg * w * s, 0.0)
        # at rest outside [0, duration]
        before = t < 0.0
        after = t >= self.duration
        if before.any() or after.any():
            out[:, before] = 0.0
            out[:, after] = 0.0
            out[0, after] = abs(self.distance)
        if self.direction < 0:
            out *= -1.0
        return out


def taylor(x: list[float], h: float) -> list[float]:
    """Advance (position, velocity, acceleration, jerk, snap) by ``h`` at constant snap."""
    p, v, a, j, s = x
    return [
        p + h * (v + h * (a / 2 + h * (j / 6 + h * s / 24))),
        v + h * (a + h * (j / 2 + h * s / 6)),
        a + h * (j + h * s / 2),
        j + h * s,
        s,
    ]
