"""Residual vibration of given modes: exact zeros at the least added duration, or a robust choice.

A mode of angular frequency ω driven by the profile keeps an oscillation given by the Laplace
transform of its acceleration at λ = −ζω + iω_d (cosim/trajectory/residual.py): the product of
the transforms of the Hann pulse (zeros at ω_d P = 2πk, k ≥ 2) and of the boxes (zeros at
ω_d w = 2πk, k ≥ 1). So a width that is a whole number of damped periods τ = 2π/ω_d cancels an
undamped mode exactly, and leaves about ζ of the rest with damping.

Each mode is a :class:`Mode`: ω, a damping ratio ζ, a relative band ±x of ω over which the
residual counts, and optionally a target for the worst residual over that band. The options
per mode are

- ``zero``: one width at m·τ (the other widths re-optimised jointly under all limits:
  ``traj_windows_with_fixed``, fmus/trajectory/suppress.c), m the nearby whole numbers;
- ``double`` / ``triple``: two or three widths at multiples of τ — a double or triple zero at ω
  (residual ∝ ε², ε³ in the frequency error ε, as ZVD is ∝ ε²);
- ``spread``: two or three widths with zeros spread over the band at the Chebyshev nodes
  ω(1 + x cos((2j − 1)π/2n)) (the worst case over ±x about x²/2 rather than x²);
- ``ZV``, ``ZVD``: the classical shapers for (ω, ζ) on the unsuppressed member
  (cosim/trajectory/shaping.py; +π/ω_d, +2π/ω_d), and ``zero + ZV``;
- ``none``: the member as it is (when it already meets the target).

Every option is scored by the worst residual over ω(1 ± x) (the band sampled at 16 points per
lobe of the residual's oscillation, the worst sample refined by zooming grids). The choice:
among the combinations that meet every mode's target, the shortest; for modes without a
target the least worst residual among options adding at most ZVD's time (2π/ω_d per mode),
then the shortest; a target no option meets is refused in one line. Several modes are combined
from each one's best options (shared widths must agree). With a target duration the best
options are stretched to it (:func:`_robust_with_duration`).

With the defaults (ζ = 0, no band, no target) this is the shortest exact cancellation, the
former behaviour: one width per frequency at a nearby multiple of 2π/ω (the 4 shortest per
frequency combined) or ZV; options are tried in the order of a lower bound on their duration
(:func:`lower_bound`) and skipped once they cannot win, which gives the same choice as trying
them all (tested).
"""

from __future__ import annotations

import functools
import itertools
import math
import numbers
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np

from cosim._native import ffi, lib

from .family import SmoothProfile
from .limits import Limits
from .profile import Profile
from .residual import amplitude, shaper_factor, window_transfer
from .shaping import ShapedProfile, Shaper, zv, zvd
from .windows import Windows

#: how many near-by multiples of τ are tried per width for a single zero
_MULTIPLES_BELOW, _MULTIPLES_ABOVE = 1, 2
#: options kept per mode for the joint search over several modes
_KEEP = 6
#: a residual at or below this fraction of |D| counts as an exact zero
ZERO_TOLERANCE = 1e-9
#: band samples per lobe of the residual (relative frequency period τ/T)
_SAMPLES_PER_LOBE = 16
#: the most band samples per mode
_MAX_SAMPLES = 4001


@dataclass(frozen=True)
class Mode:
    """A lightly damped mode to leave at rest after the move.

    omega: natural angular frequency ω [rad/s], finite, > 0.
    zeta: damping ratio ζ [1], in [0, 1).
    band: relative half-width x of the frequency band [1], in [0, 0.5]: the residual counts
        over ω(1 − x) .. ω(1 + x) (0: at ω alone).
    residual: target for the worst residual amplitude over the band, in the units of the
        distance (m for a crane: the payload's swing, L·θ), ≥ 0; ``inf`` = no requirement;
        ``None`` (default) = as small as the options allow (exact zero when one exists).
    """

    omega: float
    zeta: float = 0.0
    band: float = 0.0
    residual: float | None = None

    def __post_init__(self):
        w = _number("omega (rad/s)", self.omega)
        if not (math.isfinite(w) and w > 0):
            raise ValueError(f"suppress: omega (rad/s) must be finite and > 0, got {self.omega!r}")
        z = _number("zeta", self.zeta)
        if not (math.isfinite(z) and 0.0 <= z < 1.0):
            raise ValueError(f"suppress: zeta (damping ratio) must be in [0, 1), got {self.zeta!r}")
        b = _number("band", self.band)
        if not (math.isfinite(b) and 0.0 <= b <= 0.5):
            raise ValueError(
                f"suppress: band (relative half-width of the frequency band) must be in "
                f"[0, 0.5], got {self.band!r}"
            )
        r = None if self.residual is None else _number("residual", self.residual)
        if r is not None and not (r >= 0.0):
            raise ValueError(
                f"suppress: residual (target, units of the distance) must be ≥ 0 or inf, "
                f"got {self.residual!r}"
            )
        for name, value in (("omega", w), ("zeta", z), ("band", b), ("residual", r)):
            object.__setattr__(self, name, value)

    @property
    def damped(self) -> float:
        """ω_d = ω √(1 − ζ²) [rad/s]."""
        return self.omega * math.sqrt(1.0 - self.zeta * self.zeta)

    @property
    def exact(self) -> bool:
        """The former behaviour: undamped, at ω alone, as small as possible."""
        return self.zeta == 0.0 and self.band == 0.0 and self.residual is None


def _number(name: str, value) -> float:
    if isinstance(value, bool):
        raise ValueError(f"suppress: {name} must be a number, got {value!r}")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ValueError(f"suppress: {name} must be a number, got {value!r}") from None


_MODE_KEYS = ("omega", "zeta", "band", "residual")


def modes(suppress) -> tuple[Mode, ...]:
    """``suppress`` as modes: None, a frequency (rad/s), a :class:`Mode`, a mapping with keys
    omega, zeta, band, residual, or a sequence of those. Repeated modes are kept once."""
    if suppress is None:
        return ()
    if isinstance(suppress, (numbers.Real, Mode, Mapping)) or not isinstance(suppress, Iterable):
        suppress = (suppress,)
    out = []
    for item in suppress:
        if isinstance(item, Mode):
            out.append(item)
        elif isinstance(item, Mapping):
            unknown = sorted(set(item) - set(_MODE_KEYS))
            if unknown or "omega" not in item:
                raise ValueError(
                    f"suppress: a mode takes the keys {', '.join(_MODE_KEYS)} (omega required), "
                    f"got {sorted(item)!r}"
                )
            out.append(Mode(**item))
        elif isinstance(item, bool) or not isinstance(item, numbers.Real):
            raise ValueError(
                f"suppress: each item must be a frequency (rad/s), a Mode or a mapping, "
                f"got {item!r}"
            )
        else:
            out.append(_plain_mode(float(item)))
    return tuple(dict.fromkeys(out))


@functools.lru_cache(maxsize=4096)
def _plain_mode(omega: float) -> Mode:
    """Mode(omega), made once per frequency (modes are immutable; planning in a loop over the
    same frequencies skips the checks)."""
    return Mode(omega)


@dataclass(frozen=True)
class Option:
    """One way of treating the modes: widths prescribed and shapers applied."""

    fixed: tuple[tuple[int, float], ...]  # (width index 1..k, seconds), sorted by index
    shapers: tuple[Shaper, ...] = ()
    label: str = "none"

    @property
    def shaper_duration(self) -> float:
        return sum(s.duration for s in self.shapers)


def _merge(options: Iterable[Option]) -> Option | None:
    """One option from several (None when two prescribe one width differently)."""
    fixed: dict[int, float] = {}
    shapers: list[Shaper] = []
    labels = []
    for o in options:
        for i, value in o.fixed:
            if i in fixed and not math.isclose(fixed[i], value, rel_tol=1e-12):
                return None
            fixed[i] = value
        shapers += [s for s in o.shapers if s not in shapers]
        labels.append(o.label)
    return Option(tuple(sorted(fixed.items())), tuple(shapers), "; ".join(labels))


@dataclass(frozen=True)
class Suppression:
    """The member chosen, the shapers applied to it and how each mode fares.

    ``worst[j]`` is mode j's worst residual over its band (units of the distance),
    ``options[j]`` the option that treats it (a label)."""

    windows: Windows
    shapers: tuple[Shaper, ...] = ()
    modes: tuple[Mode, ...] = ()
    computed_worst: tuple[float, ...] | None = None  # None: computed on first use
    options: tuple[str, ...] = ()
    distance: float = field(default=1.0, compare=False)

    @property
    def worst(self) -> tuple[float, ...]:
        """Each mode's worst residual over its band (units of the distance)."""
        if self.computed_worst is None:
            values = tuple(worst_residual(self.windows, self.shapers, self.distance, m)
                           for m in self.modes)  # fmt: skip
            object.__setattr__(self, "computed_worst", values)
        return self.computed_worst

    @property
    def duration(self) -> float:
        return self.windows.duration + sum(s.duration for s in self.shapers)

    @property
    def shaped(self) -> tuple[Shaper, ...]:
        """The shapers applied (empty when the member alone treats every mode)."""
        return self.shapers

    def profile(self, distance: float | None = None) -> Profile:
        """The planned profile: the member, convolved with each shaper in turn."""
        out: Profile = SmoothProfile(self.distance if distance is None else distance, self.windows)
        for s in self.shapers:
            out = ShapedProfile(out, s)
        return out

    def sensitivity(self, ratios=None, zeta: float | None = None):
        """The sensitivity curves: for each mode, the residual (units of the distance) at
        ``ratios`` × ω (default 0.5 .. 1.5, 201 points) and damping ``zeta`` (default the
        mode's). Returns ``(ratios, [residuals per mode])``."""
        from .residual import sensitivity

        profile = self.profile()
        curves = [
            sensitivity(profile, m.omega, m.zeta if zeta is None else zeta, ratios)
            for m in self.modes
        ]
        r = curves[0][0] if curves else np.asarray(ratios)
        return r, [c[1] for c in curves]


def is_cancelled(windows: Windows, omega: float, rtol: float = 1e-12) -> bool:
    """True if ω already lies on a zero of the profile's spectrum."""
    hann = omega * windows.period / (2 * math.pi)
    if hann >= 2 - rtol and abs(hann - round(hann)) <= rtol * hann:
        return True
    for w in windows.widths:
        k = omega * w / (2 * math.pi)
        if k >= 1 - rtol and abs(k - round(k)) <= rtol * k:
            return True
    return False


@functools.lru_cache(maxsize=4096)
def _zv(omega: float) -> Shaper:
    """zv(omega) (undamped), made once per frequency (shapers are immutable)."""
    return zv(omega)


#: the limits in the order of the C bounds array
_BOUND_NAMES = ("velocity", "acceleration", "jerk", "snap", "crackle", "pop")


def _bounds(limits: Limits):
    return ffi.new("double[6]", [limits.bound(n) for n in _BOUND_NAMES])


def with_fixed(
    distance: float, limits: Limits, period: float, fixed: Mapping[int, float], boxes: int = 4
) -> Windows | None:
    """The time-optimal member with the widths ``fixed`` (index 1..k -> s) prescribed, or None
    (``traj_windows_with_fixed``, fmus/trajectory/suppress.c: the operations of
    :func:`cosim.trajectory.windows.windows_with_fixed`, in C)."""
    f = ffi.new("double[4]", [float(fixed.get(j, 0.0)) for j in range(1, 5)])
    g, w = ffi.new("double *"), ffi.new("double[4]")
    if not lib.traj_windows_with_fixed(
        float(distance), _bounds(limits), float(period), int(boxes), f, g, w
    ):
        return None
    return Windows(float(period), g[0], tuple(w[j] for j in range(boxes)))


def _solve(distance: float, limits: Limits, base: Windows, options: list[Option]):
    """For each option: its member's (duration, gain, widths), or None where infeasible; the
    options without prescribed widths get the base member. One C loop."""
    k = base.boxes
    n = len(options)
    if n == 0:
        return []
    fixed = np.zeros((n, k))
    for r, o in enumerate(options):
        for i, value in o.fixed:
            fixed[r, i - 1] = value
    ok = np.zeros(n, dtype=np.intc)
    gain = np.zeros(n)
    widths = np.zeros((n, k))
    lib.traj_windows_with_fixed_many(
        n,
        float(distance),
        _bounds(limits),
        base.period,
        k,
        ffi.from_buffer("double[]", fixed),
        ffi.from_buffer("int[]", ok),
        ffi.from_buffer("double[]", gain),
        ffi.from_buffer("double[]", widths),
    )
    rows = widths.tolist()
    gains = gain.tolist()
    out = []
    for r, o in enumerate(options):
        if not o.fixed:
            out.append((base.duration, base.gain, base.widths))
        elif ok[r]:
            w = tuple(rows[r])
            out.append((base.period + sum(w), gains[r], w))  # as Windows.duration
        else:
            out.append(None)
    return out


def _members(distance: float, limits: Limits, base: Windows, options: list[Option]):
    """The member of each option (None where infeasible)."""
    return [
        None if row is None else base if not o.fixed else Windows(base.period, row[1], row[2])
        for o, row in zip(options, _solve(distance, limits, base, options), strict=True)
    ]


def _multiples(width: float, tau: float, below: int, above: int) -> list[int]:
    k0 = width / tau
    return [m for m in range(math.floor(k0) - below, math.ceil(k0) + above + 1) if m >= 1]


def single_zeros(base: Windows, mode: Mode) -> list[Option]:
    """One width at each nearby multiple of τ = 2π/ω_d."""
    tau = 2.0 * math.pi / mode.damped
    out = []
    for i in range(1, base.boxes + 1):
        for m in _multiples(base.widths[i - 1], tau, _MULTIPLES_BELOW, _MULTIPLES_ABOVE):
            out.append(Option(((i, m * tau),), (), f"zero: w{i} = {m}·τ"))
    return out


def mode_options(base: Windows, mode: Mode) -> list[Option]:
    """Every option for one mode (module docstring), before feasibility."""
    k = base.boxes
    tau = 2.0 * math.pi / mode.damped
    singles = single_zeros(base, mode)
    out = [Option(()), *singles]
    for r in range(2, min(3, k - 1) + 1):
        nodes = [math.cos((2 * j - 1) * math.pi / (2 * r)) for j in range(1, r + 1)]
        spreads = [nodes, nodes[::-1]] if mode.band > 0 else []
        for idx in itertools.combinations(range(1, k + 1), r):
            ranges = [_multiples(base.widths[i - 1], tau, 0, 1) for i in idx]
            widths = ", ".join(f"w{i}" for i in idx)
            name = ("double" if r == 2 else "triple") + ": " + widths
            for ms in itertools.product(*ranges):
                fixed = tuple((i, m * tau) for i, m in zip(idx, ms, strict=True))
                out.append(Option(fixed, (), f"{name} = {', '.join(str(m) for m in ms)}·τ"))
                for c in spreads:
                    taus = [tau / (1.0 + mode.band * cj) for cj in c]
                    fixed = tuple((i, m * t) for i, m, t in zip(idx, ms, taus, strict=True))
                    zeros = ", ".join(f"{1 + mode.band * cj:.4g}" for cj in c)
                    out.append(Option(fixed, (), f"spread: {widths} zeros at ω × ({zeros})"))
    z, zd = zv(mode.omega, mode.zeta), zvd(mode.omega, mode.zeta)
    out += [Option((), (z,), "ZV"), Option((), (zd,), "ZVD")]
    out += [Option(o.fixed, (z,), o.label + " + ZV") for o in singles]
    return out


def _band(mode: Mode, duration: float) -> np.ndarray:
    """Relative frequency offsets sampling the band (16 per lobe of the residual)."""
    if mode.band == 0.0:
        return np.zeros(1)
    lobes = 2.0 * mode.band * duration * mode.omega / (2.0 * math.pi)
    n = int(min(_MAX_SAMPLES, max(33, math.ceil(_SAMPLES_PER_LOBE * lobes) + 1)))
    return np.linspace(-mode.band, mode.band, n)


def _residuals(distance, members, shapers_per, mode: Mode, offsets: np.ndarray) -> np.ndarray:
    """Residual (rows: members, columns: ω(1 + offsets)); members share the period."""
    omegas = mode.omega * (1.0 + offsets)
    widths = np.array([m.widths for m in members])
    z = window_transfer(distance, members[0].period, widths[:, None, :], omegas, mode.zeta)
    for r, shapers in enumerate(shapers_per):
        for s in shapers:
            z[r] = z[r] * shaper_factor(s, omegas, mode.zeta)
    return amplitude(z, omegas, mode.zeta)


def worst_residual(profile_windows: Windows, shapers, distance: float, mode: Mode) -> float:
    """The worst residual over the mode's band (sampled, then refined by three zooming grids
    about the worst sample)."""
    duration = profile_windows.duration + sum(s.duration for s in shapers)
    offsets = _band(mode, duration)
    values = _residuals(distance, [profile_windows], [shapers], mode, offsets)[0]
    j = int(np.argmax(values))
    best = float(values[j])
    if offsets.size < 3:
        return best
    lo = offsets[max(j - 1, 0)]
    hi = offsets[min(j + 1, offsets.size - 1)]
    for _ in range(3):  # zoom: each round shrinks the bracket 16-fold
        grid = np.linspace(lo, hi, 33)
        values = _residuals(distance, [profile_windows], [shapers], mode, grid)[0]
        j = int(np.argmax(values))
        best = max(best, float(values[j]))
        lo, hi = grid[max(j - 1, 0)], grid[min(j + 1, grid.size - 1)]
    return best


@dataclass
class _Scored:
    option: Option
    windows: Windows
    worst: list[float]

    @property
    def duration(self) -> float:
        return self.windows.duration + self.option.shaper_duration


def _score(distance, limits, base, options: list[Option], ms: tuple[Mode, ...]) -> list[_Scored]:
    members = _members(distance, limits, base, options)
    kept = [(o, w) for o, w in zip(options, members, strict=True) if w is not None]
    if not kept:
        return []
    longest = max(w.duration + o.shaper_duration for o, w in kept)
    worst = []
    for mode in ms:
        values = _residuals(
            distance, [w for _, w in kept], [o.shapers for o, _ in kept], mode, _band(mode, longest)
        )
        worst.append(values.max(axis=1))
    return [_Scored(o, w, [float(v[r]) for v in worst]) for r, (o, w) in enumerate(kept)]


def _key(s: _Scored, ms: tuple[Mode, ...], tol: float, cap: float):
    """Sort key: (excess over the targets, beyond ``cap`` for the modes without a target,
    their worst residual, duration)."""
    excess, objective = 0.0, 0.0
    for m, r in zip(ms, s.worst, strict=True):
        if m.residual is not None:
            excess = max(excess, r - max(m.residual, tol))
        elif r > tol:
            objective = max(objective, r)
    beyond = objective > 0.0 and s.duration > cap
    return (excess, beyond, objective, s.duration)


def _cap(base: Windows, ms: tuple[Mode, ...]) -> float:
    """The longest duration considered for the modes without a target: the member plus a ZVD
    shaper (2π/ω_d) for each of them."""
    return base.duration * (1 + 1e-12) + sum(
        2 * math.pi / m.damped for m in ms if m.residual is None
    )


def choose(distance: float, limits: Limits, base: Windows, ms: tuple[Mode, ...]) -> Suppression:
    """The choice for the modes ``ms`` (module docstring), or ValueError when a target cannot
    be met."""
    tol = ZERO_TOLERANCE * abs(distance)
    cap = _cap(base, ms)
    per_mode = []
    for mode in ms:
        scored = _score(distance, limits, base, mode_options(base, mode), (mode,))
        scored.sort(key=lambda s: _key(s, (mode,), tol, _cap(base, (mode,))))
        per_mode.append([s.option for s in scored[:_KEEP]])
    if len(ms) == 1:
        combos = per_mode[0]
    else:
        combos = [c for c in (_merge(p) for p in itertools.product(*per_mode)) if c is not None]
    scored = _score(distance, limits, base, combos, ms)
    # refine the sampled worst case of the leaders; re-rank until the leader stays the leader
    scored.sort(key=lambda s: _key(s, ms, tol, cap))
    for _ in range(len(scored)):
        lead = scored[0]
        refined = [worst_residual(lead.windows, lead.option.shapers, distance, m) for m in ms]
        if refined == lead.worst:
            break
        lead.worst = refined
        scored.sort(key=lambda s: _key(s, ms, tol, cap))
        if scored[0] is lead:
            break
    best = scored[0]
    if _key(best, ms, tol, cap)[0] > 0.0:
        bad = [
            (j, m, r)
            for j, (m, r) in enumerate(zip(ms, best.worst, strict=True))
            if m.residual is not None and r > max(m.residual, tol)
        ]
        j, m, r = bad[0]
        raise ValueError(
            f"suppress: mode {j + 1} (omega {m.omega:.6g} rad/s, zeta {m.zeta:.3g}, band "
            f"±{100 * m.band:.3g} %): residual target {m.residual:.6g} cannot be met by the "
            f"family, ZV or ZVD; the least worst residual found is {r:.6g} ({best.option.label})"
        )
    labels = best.option.label.split("; ") if len(ms) > 1 else [best.option.label]
    return Suppression(
        best.windows, best.option.shapers, ms, tuple(best.worst), tuple(labels), distance
    )


def suppress(distance: float, limits: Limits, base: Windows, omegas) -> Suppression:
    """The choice for ``omegas`` (frequencies in rad/s, :class:`Mode` or mappings: see
    :func:`modes`); without damping, band or target the shortest exact cancellation."""
    ms = modes(omegas)
    if all(m.exact for m in ms):
        todo = tuple(m for m in ms if not is_cancelled(base, m.omega))
        if not todo:
            return Suppression(base, (), ms, None, ("none",) * len(ms), distance)
        return _exact(distance, limits, base, todo, ms)
    return choose(distance, limits, base, ms)


def lower_bound(period: float, boxes: int, fixed: Mapping[int, float]) -> float:
    """A lower bound on the duration of every member with the widths ``fixed`` prescribed
    (inf when the nesting rules them out): with S_j = P + w_1 + … + w_j, nesting gives
    w_j ≥ S_{j−1}, so S_j ≥ 2 S_{j−1} for a free width and S_{j−1} + w_j for a prescribed one,
    from S_0 = P (duration = S_k); ``traj_duration_lower_bound``."""
    f = ffi.new("double[4]", [float(fixed.get(j, 0.0)) for j in range(1, 5)])
    return lib.traj_duration_lower_bound(float(period), int(boxes), f)


def _exact(distance, limits, base: Windows, todo: tuple[Mode, ...], ms) -> Suppression:
    """The shortest exact cancellation of the undamped modes ``todo``: one width at a nearby
    multiple of 2π/ω per mode (the 4 shortest per mode combined, shared widths agreeing), or
    a ZV shaper (``traj_suppress_exact``, fmus/trajectory/suppress.c: options tried in the
    order of :func:`lower_bound`, skipped once they cannot win — the same choice as trying
    them all)."""
    n, k = len(todo), base.boxes
    if n > lib.TRAJ_SUP_MAX_MODES:
        raise ValueError(
            f"suppress: at most {lib.TRAJ_SUP_MAX_MODES} undamped frequencies without band or "
            f"target at once, got {n}"
        )
    g, w = ffi.new("double *"), ffi.new("double[4]")
    choice, multiple = ffi.new("int[4]"), ffi.new("int[4]")
    ok = lib.traj_suppress_exact(float(distance), _bounds(limits), base.period, k, base.gain,
                                 list(base.widths), [m.omega for m in todo], n, g, w, choice,
                                 multiple)  # fmt: skip
    assert ok  # the all-ZV combination is always feasible
    shapers, labels = [], {m: "none (already a zero)" for m in ms}
    for j, mode in enumerate(todo):
        if choice[j] == 0:
            shapers.append(_zv(mode.omega))
            labels[mode] = "ZV"
        else:
            labels[mode] = f"zero: w{choice[j]} = {multiple[j]}·τ"
    fixed = any(choice[j] for j in range(n))
    windows = Windows(base.period, g[0], tuple(w[j] for j in range(k))) if fixed else base
    return Suppression(windows, tuple(shapers), ms, None, tuple(labels[m] for m in ms), distance)


def _limit_fit(solve, hi: float, target: float) -> Windows | None:
    """Bisect one limit so that ``solve(value)`` lasts ``target`` (None if it cannot)."""
    hi_w = solve(hi)
    if hi_w is None or hi_w.duration > target * (1 + 1e-12):
        return None
    lo = hi
    for _ in range(200):
        lo /= 2.0
        w = solve(lo)
        if w is None:
            return None  # the prescribed widths pin this quantity: another limit must give
        if w.duration > target:
            break
    else:
        return None
    for _ in range(200):
        mid = math.sqrt(lo * hi)
        if not lo < mid < hi:
            break
        w = solve(mid)
        if w is not None and w.duration > target:
            lo = mid
        else:
            hi = mid
    best = solve(hi)
    if best is None or not math.isclose(best.duration, target, rel_tol=1e-9):
        return None
    return best


#: the limits lowered, in this order, to stretch a suppressed profile to a target duration
_STRETCH = ("velocity", "acceleration", "jerk", "snap")


def _stretch(distance: float, limits: Limits, period: float, fixed, target: float, boxes: int = 4):
    """The member with the ``fixed`` widths lasting ``target``: one limit lowered until it does."""
    fastest = with_fixed(distance, limits, period, fixed, boxes)
    if fastest is None or fastest.duration > target * (1 + 1e-12):
        return None
    for name in _STRETCH:
        values = limits.as_dict()

        def solve(v, name=name, values=values):
            values[name] = v
            return with_fixed(distance, Limits(**values), period, fixed, boxes)

        w = _limit_fit(solve, fastest.peaks()[name], target)
        if w is not None:
            return w
    return None


def suppress_with_duration(
    distance: float, limits: Limits, period: float, target: float, omegas, fit
) -> Suppression:
    """Cancel every (undamped, exact) mode in a profile lasting exactly ``target`` seconds.

    In-family choices first (a width set to a multiple of 2π/ω, then one limit — velocity,
    else acceleration, jerk, snap — lowered until the duration is the target); the gentlest
    (lowest velocity peak) wins. Otherwise ZV shapers on a base fitted to ``target`` minus their
    π/ω. ``fit(target)`` fits the unsuppressed base to a duration (ValueError below the minimum).
    Modes with damping, a band or a target: :func:`_robust_with_duration`.
    """
    ms = modes(omegas)
    if not all(m.exact for m in ms):
        return _robust_with_duration(distance, limits, period, target, ms, fit)
    todo = [m.omega for m in ms]
    base = fit(target)
    if all(is_cancelled(base, w) for w in todo):
        return Suppression(base, (), ms, None, ("none",) * len(ms), distance)
    per_frequency = []
    for omega in todo:
        tau = 2 * math.pi / omega
        opts = []
        for i in range(1, base.boxes + 1):
            k0 = base.widths[i - 1] / tau
            opts += [{i: k * tau} for k in range(math.floor(k0) - 1, math.ceil(k0) + 2) if k >= 1]
        per_frequency.append(opts)
    found: list[Suppression] = []
    for combo in itertools.product(*per_frequency):
        fixed: dict[int, float] = {}
        clash = False
        for choice in combo:
            ((i, value),) = choice.items()
            if i in fixed and not math.isclose(fixed[i], value, rel_tol=1e-12):
                clash = True
            fixed[i] = value
        if clash:
            continue
        w = _stretch(distance, limits, period, fixed, target, base.boxes)
        if w is not None:
            labels = tuple(
                f"zero: w{i} = {round(v * m.omega / (2 * math.pi))}·τ (stretched)"
                for m, (i, v) in zip(ms, [next(iter(c.items())) for c in combo], strict=True)
            )
            found.append(Suppression(w, (), ms, None, labels, distance))
    if found:
        return min(found, key=lambda s: s.windows.peaks()["velocity"])
    shaped_time = sum(math.pi / w for w in todo)
    try:
        shaped_base = fit(target - shaped_time)
    except ValueError:
        raise ValueError(
            f"duration {target!r} s is too short to cancel the frequencies {todo} rad/s with "
            f"these limits; a longer duration is needed"
        ) from None
    return Suppression(
        shaped_base,
        tuple(zv(w) for w in todo),
        ms,
        None,
        ("ZV",) * len(ms),
        distance,
    )


def option_classes(
    distance: float, limits: Limits, base: Windows, mode: Mode
) -> list[tuple[str, float, float]]:
    """The best option of each kind for one mode, as ``(label, duration [s], worst residual
    over the band)``: for each kind (none, zero, double, triple, spread, ZV, ZVD, zero + ZV)
    the shortest meeting the mode's target, else the least worst residual (refined). For
    tables of what the choice weighed (docs/suppression_robustness.py)."""
    tol = ZERO_TOLERANCE * abs(distance)
    scored = _score(distance, limits, base, mode_options(base, mode), (mode,))
    kinds: dict[str, list[_Scored]] = {}
    for s in scored:
        label = s.option.label
        kind = label.split(":")[0] if ":" in label else label
        kind = kind + " + ZV" if label.endswith(" + ZV") and kind != "ZV" else kind
        kinds.setdefault(kind, []).append(s)
    out = []
    for group in kinds.values():
        group.sort(key=lambda s: _key(s, (mode,), tol, math.inf))
        best = group[0]
        worst = worst_residual(best.windows, best.option.shapers, distance, mode)
        out.append((best.option.label, best.duration, worst))
    return out


#: options per mode stretched to a target duration (the best at their fastest member)
_KEEP_STRETCHED = 12


def _robust_with_duration(distance, limits, period, target, ms, fit) -> Suppression:
    """The robust choice (module docstring) among members lasting exactly ``target``.

    Each option's fastest member must fit in ``target`` minus its shapers' delay; the options
    are ranked at their fastest, the best few per mode (and their combinations for several
    modes) stretched to the target — prescribed widths by lowering one limit (velocity, else
    acceleration, jerk, snap), shapers on the unsuppressed member fitted to the rest — and
    chosen by (excess over the targets, worst residual of the modes without one, velocity
    peak: the gentlest)."""
    tol = ZERO_TOLERANCE * abs(distance)
    base = fit(target)
    slack = target * (1 + 1e-12)

    def stretched(option: Option) -> Windows | None:
        rest = target - option.shaper_duration
        if not option.fixed:
            try:
                return fit(rest)
            except ValueError:
                return None
        return _stretch(distance, limits, period, dict(option.fixed), rest, base.boxes)

    per_mode = []
    for mode in ms:
        scored = [
            s
            for s in _score(distance, limits, base, mode_options(base, mode), (mode,))
            if s.option.fixed == () or s.duration <= slack
        ]
        scored.sort(key=lambda s: _key(s, (mode,), tol, math.inf)[:3])
        keep = _KEEP_STRETCHED if len(ms) == 1 else 4
        per_mode.append([s.option for s in scored[:keep]])
    combos = [c for c in (_merge(p) for p in itertools.product(*per_mode)) if c is not None]
    found = []
    for option in combos:
        w = stretched(option)
        if w is None:
            continue
        worst = [worst_residual(w, option.shapers, distance, m) for m in ms]
        found.append(_Scored(option, w, worst))
    if not found:
        raise ValueError(
            f"suppress: no option treats the modes within the duration {target!r} s; "
            f"a longer duration is needed"
        )

    def key(s: _Scored):
        return (*_key(s, ms, tol, math.inf)[:3], s.windows.peaks()["velocity"])

    best = min(found, key=key)
    if key(best)[0] > 0.0:
        j, m, r = next(
            (j, m, r)
            for j, (m, r) in enumerate(zip(ms, best.worst, strict=True))
            if m.residual is not None and r > max(m.residual, tol)
        )
        raise ValueError(
            f"suppress: mode {j + 1} (omega {m.omega:.6g} rad/s): residual target "
            f"{m.residual:.6g} cannot be met in {target!r} s; the least worst residual found "
            f"is {r:.6g} ({best.option.label})"
        )
    labels = best.option.label.split("; ") if len(ms) > 1 else [best.option.label]
    return Suppression(
        best.windows, best.option.shapers, ms, tuple(best.worst), tuple(labels), distance
    )
