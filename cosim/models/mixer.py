"""Control allocation: body thrust and torques <-> rotor speeds, with saturation handling.

For rotor i at ``(x_i, y_i)`` in the body frame (x forward, y left, z up along the thrust) with
spin ``s_i`` (+1 counter-clockwise seen from above, -1 clockwise), thrust ``k_T ω_i²`` along
body z and reaction torque ``-s_i k_Q ω_i²`` about body z:

    [T, τx, τy, τz]ᵀ = M · [ω_1², ..., ω_n²]ᵀ,
    M = [[k_T ...], [k_T y_i ...], [-k_T x_i ...], [-s_i k_Q ...]].

:meth:`Mixer.rotor_speeds` inverts it with the pseudo-inverse and, when a rotor would leave
``[omega_min, omega_max]``, gives priority to roll/pitch over collective thrust over yaw (the
usual multirotor choice: attitude keeps the vehicle flying, yaw can wait):

1. roll/pitch demand is scaled down only if its spread alone exceeds the available range;
2. collective thrust is shifted to bring roll/pitch inside the range;
3. yaw is scaled by the largest factor in [0, 1] that keeps every rotor inside the range.
"""

from __future__ import annotations

import math

import numpy as np


class Mixer:
    """Allocation for an :class:`~cosim.models.multirotor.Airframe`."""

    def __init__(self, airframe) -> None:
        self.airframe = airframe
        af = airframe
        pos = af.rotor_positions()
        self.n = af.n_rotors
        m = np.empty((4, self.n))
        m[0] = af.k_T
        m[1] = af.k_T * pos[:, 1]
        m[2] = -af.k_T * pos[:, 0]
        m[3] = -np.asarray(af.spin, dtype=float) * af.k_Q
        self.matrix = m
        self.pinv = np.linalg.pinv(m)
        self._pinv_rows = [tuple(float(v) for v in row) for row in self.pinv]
        self.w_min = af.omega_min**2
        self.w_max = af.omega_max**2
        #: True when the last call of :meth:`rotor_speeds` had to saturate
        self.saturated = False

    def wrench(self, omega) -> np.ndarray:
        """``[T, τx, τy, τz]`` of rotor speeds ``omega`` (shape (n, ...)); uses ``ω|ω|``."""
        w = np.asarray(omega, dtype=float)
        return np.tensordot(self.matrix, w * np.abs(w), axes=(1, 0))

    def speeds_squared(self, wrench) -> np.ndarray:
        """Unsaturated ``ω_i²`` for ``wrench = [T, τx, τy, τz]`` (shape (4, ...)), vectorised."""
        return np.tensordot(self.pinv, np.asarray(wrench, dtype=float), axes=(1, 0))

    def rotor_speeds(self, thrust: float, tx: float, ty: float, tz: float) -> list[float]:
        """Rotor speeds [rad/s] for the body thrust [N] and torques [N m], saturated with the
        priorities of the module docstring. Sets :attr:`saturated`."""
        rows = self._pinv_rows
        lo, hi = self.w_min, self.w_max
        wrp = [r1 * tx + r2 * ty for _, r1, r2, _ in rows]
        sat = False
        spread = max(wrp) - min(wrp)
        if spread > hi - lo:
            k = (hi - lo) / spread
            wrp = [k * v for v in wrp]
            sat = True
        base = [row[0] * thrust + v for row, v in zip(rows, wrp, strict=True)]
        bmin, bmax = min(base), max(base)
        if bmin < lo:
            c = lo - bmin
            base = [v + c for v in base]
            sat = True
        elif bmax > hi:
            c = hi - bmax
            base = [v + c for v in base]
            sat = True
        wy = [row[3] * tz for row in rows]
        kappa = 1.0
        for b, y in zip(base, wy, strict=True):
            if y > 0.0 and b + y > hi:
                kappa = min(kappa, max(0.0, (hi - b) / y))
            elif y < 0.0 and b + y < lo:
                kappa = min(kappa, max(0.0, (lo - b) / y))
        if kappa < 1.0:
            sat = True
        self.saturated = sat
        sqrt = math.sqrt
        return [sqrt(min(max(b + kappa * y, lo), hi)) for b, y in zip(base, wy, strict=True)]
