"""Independent checks of planned profiles: a numerical optimiser of the family's geometric
programme, and an exactly integrated undamped oscillator."""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import minimize

from cosim.trajectory.limits import Limits

LIMIT_NAMES = ("velocity", "acceleration", "jerk", "snap", "crackle", "pop")


ORDER = ("displacement", "velocity", "acceleration", "jerk", "snap", "crackle", "pop")


def numeric_optimum(
    distance: float,
    limits: Limits,
    period: float,
    fixed=None,
    starts=40,
    successes=3,
    boxes: int = 4,
):
    """Shortest duration of the family found by SLSQP over (G·P, w1..wk) in log space.

    Constraints written from the peak table of docs/planner.md (k boxes: order k peaks at G·P, order
    k+1 at 2G, order k+1+j at G (2π/P)^j, orders below k at G·P·w1···), independently of the
    planner.
    """
    fixed = fixed or {}
    rng = np.random.default_rng(12345)
    p, d = period, abs(distance)
    inf = math.inf
    omega = 2 * math.pi / p
    # bounds on y0 = G·P from every order ≥ k, then on the prefix products (orders k-1 .. 1)
    y0_cap = inf
    for order in range(boxes, 7):
        lim = getattr(limits, ORDER[order])
        if lim is None:
            continue
        factor = (
            1.0
            if order == boxes
            else (2 / p if order == boxes + 1 else omega ** (order - boxes - 1) / p)
        )
        y0_cap = min(y0_cap, lim / factor)
    caps = [y0_cap] + [getattr(limits, ORDER[boxes - j]) or inf for j in range(1, boxes)]
    n = boxes + 1
    free = [j for j in range(n) if j not in fixed]

    def unpack(z):
        y = [0.0] * n
        for j, v in fixed.items():
            y[j] = math.log(v)
        for i, j in enumerate(free):
            y[j] = float(np.clip(z[i], -700, 600))
        return y  # logs

    cons = []
    for k in range(boxes):
        if math.isfinite(caps[k]):
            cons.append(
                {"type": "ineq", "fun": lambda z, k=k: math.log(caps[k]) - sum(unpack(z)[: k + 1])}
            )
    for k in range(1, n):
        cons.append(
            {
                "type": "ineq",
                "fun": lambda z, k=k: (
                    (math.exp(unpack(z)[k]) - p - sum(math.exp(v) for v in unpack(z)[1:k])) / p
                ),
            }
        )
    cons.append({"type": "eq", "fun": lambda z: sum(unpack(z)) - math.log(d)})
    best, found = None, 0
    for _ in range(starts):
        if found >= successes:
            break
        z0 = []
        for j in free:
            if j == 0:
                minimal = d / (2 ** (boxes * (boxes - 1) // 2) * p**boxes)
                z0.append(math.log(min(caps[0], minimal)) + rng.uniform(-2, 0))
            else:
                z0.append(math.log(2 ** (j - 1) * p) + rng.uniform(0, 2))
        r = minimize(
            lambda z: sum(math.exp(v) for v in unpack(z)[1:]),
            np.array(z0),
            constraints=cons,
            method="SLSQP",
            options={"maxiter": 500, "ftol": 1e-14},
        )
        ok = all(c["fun"](r.x) > -1e-7 for c in cons[:-1]) and abs(cons[-1]["fun"](r.x)) < 1e-8
        if r.success and ok:
            found += 1
            best = r.fun if best is None else min(best, r.fun)
    return None if best is None else best + p


def residual_amplitude(profile, omega: float, panels: int = 4000, nodes: int = 10) -> float:
    """Residual oscillation amplitude of an undamped oscillator y'' + ω² y = -a(t) after the move.

    (y: the swing of a mode whose base follows the profile, e.g. a crane payload.) Integrated
    exactly by Duhamel's integral, y(T) = -∫ sin(ω(T-τ))/ω a(τ) dτ, with composite
    Gauss-Legendre quadrature of the closed-form acceleration.
    """
    x, wts = np.polynomial.legendre.leggauss(nodes)
    edges = np.linspace(0.0, profile.duration, panels + 1)
    half = np.diff(edges) / 2
    mid = (edges[1:] + edges[:-1]) / 2
    tau = (mid[:, None] + half[:, None] * x[None, :]).ravel()
    w = (half[:, None] * wts[None, :]).ravel()
    a = profile.derivatives(tau)[2]
    end = profile.duration
    y = -np.sum(w * np.sin(omega * (end - tau)) / omega * a)
    yd = -np.sum(w * np.cos(omega * (end - tau)) * a)
    return float(math.hypot(y, yd / omega))


def gap_maxima(profile) -> dict[int, float]:
    """Sampled in every gap between pulses: per order that must be exactly 0
    there, its largest |value| (key: the order), and for the order that must be exactly the
    constant ±G·P·w_1…w_m, the largest deviation from it (key: −1 − order). In the gap after
    pulse j, order k − m is 0 while bit m of j is 1, the first order whose bit is 0 is that
    constant (fmus/trajectory/cascade.c, exact_after), every order above the pulse is 0."""
    profile.evaluate(0.0)
    pr, k = profile._p, profile.windows.boxes
    sign = 1.0 if profile.distance >= 0 else -1.0
    worst: dict[int, float] = {}

    def keep(key: int, values) -> None:
        worst[key] = max(worst.get(key, 0.0), float(np.abs(values).max()))

    for i in range(1, pr.n_seg - 1, 2):  # the gap after pulse j = i // 2
        a, b = pr.seg_start[i], pr.seg_start[i + 1]
        if b <= a:
            continue
        t = np.linspace(a, b, 203)
        t = t[(t >= a) & (t < b)]  # the gap is [a, b): b starts the next pulse
        d = profile.derivatives(t)
        j, m, level = i // 2, 0, profile.gain * profile.period
        while (j >> m) & 1:
            keep(k - m, d[k - m])
            m += 1
            level *= profile.widths[m - 1]
        constant = -level if bin(j >> m).count("1") % 2 else level
        keep(-1 - (k - m), d[k - m] - sign * constant)
        for order in range(k + 1, 7):
            keep(order, d[order])
    return worst
