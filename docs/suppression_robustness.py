"""Residual swing of the crane move against the frequency error and the damping: the planner's
exact and robust suppression beside ZV and ZVD (the table and figure of docs/planner.md,
"Robust suppression").

Run: ``python docs/suppression_robustness.py [figure.png]`` (default: the PNG beside this file;
a few seconds). The crane: a 2 m move under V 0.5 m/s, A 0.5 m/s², J 2 m/s³ with P = 0.1 s, the
pendulum ω0 = √(9.81 m/s² / 1 m). The residual is the swing amplitude √(x² + (x'/ω)²) [mm]
left in x'' + 2ζωx' + ω²x = −a(t) when the move ends (x = L·θ), from the closed form
(cosim/trajectory/residual.py); the last columns integrate that oscillator with an explicit
Runge–Kutta method (scipy's DOP853, rtol 1e-12, between the profile's breakpoints) and print
the largest difference, so the numbers rest on the physics, not on the formula alone.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from cosim.trajectory import Limits, plan
from cosim.trajectory.residual import _breaks, residual
from cosim.trajectory.shaping import ShapedProfile, zv, zvd
from cosim.trajectory.suppression import Mode

#: the crane move (the issue's case): m, m/s .. m/s³, s, rad/s
DISTANCE = 2.0
LIMITS = Limits(velocity=0.5, acceleration=0.5, jerk=2.0)
PERIOD = 0.1
OMEGA0 = math.sqrt(9.81)
#: relative band half-widths of the worst-case columns, and the damping of the damped columns
BANDS = (0.02, 0.05, 0.10)
ZETA = 0.05


def commands() -> dict[str, object]:
    """label -> profile."""
    base = plan(DISTANCE, LIMITS, period=PERIOD)

    def robust(**kw):
        return plan(DISTANCE, LIMITS, period=PERIOD, suppress=[Mode(OMEGA0, **kw)])

    return {
        "unsuppressed": base,
        "in-family exact zero (suppress=[ω0])": plan(
            DISTANCE, LIMITS, period=PERIOD, suppress=[OMEGA0]
        ),
        "robust: ±2 %, ≤ 1 mm": robust(band=0.02, residual=1e-3),
        "robust: ±5 %, ≤ 1 mm": robust(band=0.05, residual=1e-3),
        "robust: ±10 %, ≤ 1 mm": robust(band=0.10, residual=1e-3),
        "robust: ±2 %, least within ZVD's time": robust(band=0.02),
        "damped: ζ = 0.05": robust(zeta=ZETA),
        "damped: ζ = 0.05, ±5 %, ≤ 1 mm": robust(zeta=ZETA, band=0.05, residual=1e-3),
        "ZV (ζ = 0) on the unsuppressed": ShapedProfile(base, zv(OMEGA0)),
        "ZVD (ζ = 0) on the unsuppressed": ShapedProfile(base, zvd(OMEGA0)),
    }


def worst(profile, band: float, zeta: float = 0.0) -> float:
    """The worst residual over ω0(1 ± band): 4001 samples, then a finer grid about the worst."""
    e = np.linspace(-band, band, 4001)
    r = residual(profile, OMEGA0 * (1 + e), zeta)
    j = int(np.argmax(r))
    fine = np.linspace(e[max(j - 1, 0)], e[min(j + 1, e.size - 1)], 201)
    return float(max(r[j], np.max(residual(profile, OMEGA0 * (1 + fine), zeta))))


def integrated(profile, omega: float, zeta: float) -> float:
    """The residual by integrating the oscillator (DOP853) segment by segment."""
    from scipy.integrate import solve_ivp

    def rhs(t, y):
        a = profile.derivatives(np.array([t]))[2, 0]
        return [y[1], -a - 2 * zeta * omega * y[1] - omega**2 * y[0]]

    y = [0.0, 0.0]
    edges = _breaks(profile)
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        if hi > lo:
            y = solve_ivp(rhs, (lo, hi), y, method="DOP853", rtol=1e-12, atol=1e-15).y[:, -1]
    return math.hypot(y[0], y[1] / omega)


def label_of(profile) -> str:
    s = getattr(profile, "suppression", None)
    return "—" if s is None else "; ".join(s.options)


def main(out: Path) -> None:
    cmds = commands()
    base = cmds["unsuppressed"]
    print(
        "| command | option chosen | duration s | added s | ω0 | 0.98 ω0 | 1.02 ω0 | worst ±2 % "
        "| worst ±5 % | worst ±10 % | ω0, ζ 0.05 | 1.02 ω0, ζ 0.05 |"
    )
    print("|---" * 12 + "|")
    diff = 0.0
    for name, p in cmds.items():
        at = [residual(p, OMEGA0 * f) for f in (1.0, 0.98, 1.02)]
        bands = [worst(p, b) for b in BANDS]
        damped = [residual(p, OMEGA0 * f, ZETA) for f in (1.0, 1.02)]
        for f, z in ((1.02, 0.0), (1.0, ZETA)):
            diff = max(diff, abs(integrated(p, OMEGA0 * f, z) - residual(p, OMEGA0 * f, z)))
        cells = [f"{1e3 * v:.3g}" for v in (*at, *bands, *damped)]
        print(
            f"| {name} | {label_of(p)} | {p.duration:.4f} | {p.duration - base.duration:.4f} | "
            + " | ".join(cells)
            + " |"
        )
    print(
        f"\nResiduals in mm. Closed form against the integrated oscillator (1.02 ω0 with ζ = 0 "
        f"and ω0 with ζ = 0.05, every row): largest difference {1e3 * diff:.2g} mm."
    )
    figure(cmds, out)
    print(f"figure: {out}")


def figure(cmds: dict, out: Path) -> None:
    from cosim.paper.figures import pyplot

    plt = pyplot()
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.4))
    ratios = np.linspace(0.8, 1.2, 801)
    zetas = np.linspace(0.0, 0.2, 201)
    shown = (
        "unsuppressed",
        "in-family exact zero (suppress=[ω0])",
        "robust: ±2 %, ≤ 1 mm",
        "robust: ±10 %, ≤ 1 mm",
        "damped: ζ = 0.05",
        "ZV (ζ = 0) on the unsuppressed",
        "ZVD (ζ = 0) on the unsuppressed",
    )
    styles = (":", "-", "-", "-", "-.", "--", "--")
    for name, style in zip(shown, styles, strict=True):
        p = cmds[name]
        lab = f"{name} ({p.duration:.2f} s)"
        left.semilogy(ratios, 1e3 * residual(p, OMEGA0 * ratios), style, lw=1.2, label=lab)
        damped = [1e3 * residual(p, OMEGA0, z) for z in zetas]
        right.semilogy(zetas, np.maximum(damped, 1e-9), style, lw=1.2, label=lab)
    for ax in (left, right):
        ax.set_ylim(1e-4, 300)
        ax.grid(alpha=0.3, which="both")
        ax.set_ylabel("residual swing √(x² + (x′/ω)²) [mm]")
    left.set_xlabel("actual frequency / design ω0 [1]  (ζ = 0)")
    right.set_xlabel("damping ratio ζ [1]  (at ω0)")
    left.axvspan(0.98, 1.02, color="0.9", zorder=0)
    left.legend(fontsize=6.5, loc="lower left")
    fig.suptitle(
        f"Crane move {DISTANCE:g} m (V {LIMITS.velocity:g}, A {LIMITS.acceleration:g}, "
        f"J {LIMITS.jerk:g}, P {PERIOD:g} s), ω0 = √9.81 rad/s",
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(out, dpi=110)


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).with_suffix(".png"))
