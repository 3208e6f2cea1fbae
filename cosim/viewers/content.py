"""What a run's MCAP file (and the live server, and the ROS 2 bag) holds, found from the run's
columns and ``run.json``; numpy only (no SDK here), so each writer maps the same arrays.

Frames: ``world`` is the project's world frame, ENU (x east, y north, z up: docs/physics.md,
fmus/sensors/sensors.c); ``body`` the vehicle's body frame, FLU (x forward, y left, z up);
quaternions body-to-world (Hamilton). Times: log time = simulation time, in ns
(``round(t * 1e9)``); each component message also carries ``t`` exactly (a float64).

- every column, by component: one message per row, the component's columns by variable name
  (:class:`Group`: ``/body`` carries ``t``, ``x``, ``y``, ...);
- the vehicle (:class:`Vehicle`): its position from the scenario's ``flown`` role, its
  attitude from the same component's ``qw, qx, qy, qz`` (a multirotor), world -> ``body``;
  a crane (a ``crane`` component): world -> ``trolley`` at the rail and cart position;
- poses: ``reference`` (the ``reference`` role, heading from the trajectory's ``psi`` when
  recorded), ``truth`` (the vehicle), ``estimate`` (an ``estimate`` role: a flight's);
- GPS: a ``sensors`` component's ``gps_lat``, ``gps_lon``, ``gps_alt`` (deg, deg, m);
- the 3D scene (:func:`vehicle_shapes`, :func:`crane_shapes`).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field

import numpy as np

#: the frame names (see the module docstring)
WORLD, BODY, TROLLEY = "world", "body", "trolley"
FRAMES_NOTE = (
    "world: ENU (x east, y north, z up), body: FLU (x forward, y left, z up), quaternions "
    "body-to-world; log time = simulation time"
)
#: simulation time (s) between two updates of the 3D scene (50 Hz)
SCENE_PERIOD = 0.02
#: simulation time (s) between two transforms, poses and tracking errors (100 Hz): the 3D
#: view's rate (every row is on the component topics; a 1 kHz run would spend most of its
#: file on them)
POSE_PERIOD = 0.01
#: x500 propeller diameter [m]: 10-inch (1045) propellers, PX4's x500 kit
PROP_DIAMETER = 0.254
#: the crane's suspension point above the ground [m]: the longest cable plus this margin
CRANE_MARGIN = 0.2


def split_column(name: str) -> tuple[str, str]:
    """``component.variable`` -> (component, variable): components never hold a dot."""
    comp, _, var = name.partition(".")
    return comp, var


def log_times(t: np.ndarray) -> np.ndarray:
    """Simulation times (s) as MCAP log times (ns since 0, int64)."""
    return np.rint(np.asarray(t, dtype=np.float64) * 1e9).astype(np.int64)


@dataclass(frozen=True)
class Group:
    """One component's columns: its topic (``/component``), variable names and their column
    indexes in a row (time at 0), and the key of the time in its messages (``t``, or ``t_``
    ... when a variable of the component is called ``t``)."""

    component: str
    topic: str
    names: tuple[str, ...]
    index: tuple[int, ...]
    time_key: str = "t"


def groups(columns: list[str]) -> list[Group]:
    """The columns by component, in the order components first appear."""
    by: dict[str, list[tuple[str, int]]] = {}
    for i, name in enumerate(columns):
        comp, var = split_column(name)
        by.setdefault(comp, []).append((var, i + 1))
    out = []
    for comp, items in by.items():
        names = tuple(v for v, _ in items)
        key = "t"
        while key in names:
            key += "_"
        out.append(Group(comp, "/" + comp, names, tuple(i for _, i in items), key))
    return out


@dataclass
class Vehicle:
    """Where the vehicle and its references are in a row (column indexes; -1: not recorded)."""

    kind: str  # "multirotor", "crane" or "point" (a position only)
    position: tuple[int, int, int]
    quaternion: tuple[int, int, int, int] | None = None  # qw, qx, qy, qz
    reference: tuple[int, int, int] | None = None
    heading: int = -1  # the reference's psi
    estimate: tuple[int, int, int] | None = None
    estimate_quaternion: tuple[int, int, int, int] | None = None
    gps: tuple[int, int, int] | None = None
    #: rotor positions in the body frame (n, 2) [m] and the current columns of their motors
    rotors: np.ndarray | None = None
    currents: tuple[int, ...] = ()
    rotor_diameter: float = PROP_DIAMETER
    #: a crane: payload x, y, z, the cable length, and the rails' extent (m)
    payload: tuple[int, int, int] | None = None
    extent: tuple[float, float, float, float] = (0.0, 1.0, 0.0, 1.0)
    height: float = 1.0
    notes: list[str] = field(default_factory=list)

    @property
    def child(self) -> str:
        return TROLLEY if self.kind == "crane" else BODY


def _index(columns: list[str]) -> dict[str, int]:
    return {name: i + 1 for i, name in enumerate(columns)}


def find_vehicle(columns: list[str], meta: dict) -> Vehicle | None:
    """The vehicle of a run from its ``summary_roles`` (``flown``, ``reference``,
    ``current``) and components (their kinds and parameters); None when nothing says where
    it is."""
    ix = _index(columns)
    roles = meta.get("summary_roles") or {}
    comps = meta.get("components") or {}

    def cols(names) -> list[int]:
        return [ix.get(n, -1) for n in names]

    flown = cols(roles.get("flown", []))
    crane = next((c for c, d in comps.items() if (d or {}).get("kind") == "crane"), None)
    if crane is not None:
        return _crane(columns, ix, crane, comps[crane], cols(roles.get("reference", [])))
    if len(flown) < 2 or min(flown) < 0:
        return None
    pos = (*flown[:3], -1) if len(flown) == 2 else tuple(flown[:3])
    body = split_column(roles["flown"][0])[0]
    quat = tuple(ix.get(f"{body}.{q}", -1) for q in ("qw", "qx", "qy", "qz"))
    v = Vehicle("point", pos[:3])  # type: ignore[arg-type]
    if min(quat) > 0:
        v.kind, v.quaternion = "multirotor", quat  # type: ignore[assignment]
        v.rotors, v.currents = (
            _rotors(comps.get(body) or {}),
            tuple(i for i in cols(roles.get("current", [])) if i > 0),
        )
        if v.rotors is not None and len(v.currents) != len(v.rotors):
            v.notes.append(f"{len(v.currents)} motor currents for {len(v.rotors)} rotors: "
                           "the rotors are drawn grey")  # fmt: skip
            v.currents = ()
    ref = cols(roles.get("reference", []))
    if len(ref) >= 2 and min(ref) > 0:
        v.reference = (*ref[:3], -1)[:3] if len(ref) == 2 else tuple(ref[:3])  # type: ignore[assignment]
        v.heading = ix.get(f"{split_column(roles['reference'][0])[0]}.psi", -1)
    est = cols(roles.get("estimate", []))
    if len(est) >= 3 and min(est[:3]) > 0:
        v.estimate = tuple(est[:3])  # type: ignore[assignment]
    gps_comp = next((c for c, d in comps.items() if (d or {}).get("kind") == "sensors"), None)
    if gps_comp is not None:
        g = tuple(ix.get(f"{gps_comp}.gps_{k}", -1) for k in ("lat", "lon", "alt"))
        if min(g) > 0:
            v.gps = g  # type: ignore[assignment]
    return v


def _rotors(body: dict) -> np.ndarray | None:
    """The body's rotor positions (n, 2) in its frame, from its layout and arm length (the
    airframe's defaults, cosim/models/multirotor.py, for what the parameters leave out)."""
    try:
        from cosim.models.multirotor import Airframe
    except ImportError:  # the C core not built
        return None
    params = body.get("parameters") or {}
    known = {k: params[k] for k in ("layout", "arm_length") if k in params}
    try:
        return np.asarray(Airframe(**known).rotor_positions(), dtype=np.float64)
    except (TypeError, ValueError):
        return None


def _crane(columns, ix, crane: str, desc: dict, ref: list[int]) -> Vehicle:
    def col(var):
        return ix.get(f"{crane}.{var}", -1)

    v = Vehicle("crane", (col("x_rail"), col("y_cart"), -1))
    v.payload = (col("payload_x"), col("payload_y"), col("payload_z"))
    if len(ref) >= 2 and min(ref[:2]) > 0:
        v.reference = (ref[0], ref[1], -1)
    params = (desc or {}).get("parameters") or {}
    length = float(params.get("length0", 0.5) or 0.5)
    v.height = length + CRANE_MARGIN
    return v


def with_extent(v: Vehicle, rows: np.ndarray) -> None:
    """A crane's rails around every rail and cart position of ``rows`` (and the reference's),
    with a margin of 0.1 m; the suspension height above the longest cable recorded."""
    if v.kind != "crane" or not len(rows):
        return
    xs = [rows[:, v.position[0]]] if v.position[0] > 0 else []
    ys = [rows[:, v.position[1]]] if v.position[1] > 0 else []
    if v.reference is not None:
        xs.append(rows[:, v.reference[0]])
        ys.append(rows[:, v.reference[1]])
    x = np.concatenate(xs) if xs else np.zeros(1)
    y = np.concatenate(ys) if ys else np.zeros(1)
    x, y = x[np.isfinite(x)], y[np.isfinite(y)]
    if len(x) and len(y):
        v.extent = (float(x.min()) - 0.1, float(x.max()) + 0.1,
                    float(y.min()) - 0.1, float(y.max()) + 0.1)  # fmt: skip
    if v.payload is not None and v.payload[2] > 0:
        z = rows[:, v.payload[2]]
        z = z[np.isfinite(z)]
        if len(z):
            v.height = max(v.height, float(-z.min()) + CRANE_MARGIN)


def take(rows: np.ndarray, index, fill: float = 0.0) -> np.ndarray:
    """Columns ``index`` of ``rows`` (n, len(index)); an index of -1 gives ``fill``."""
    out = np.full((len(rows), len(index)), fill)
    for j, i in enumerate(index):
        if i > 0:
            out[:, j] = rows[:, i]
    return out


def poses(v: Vehicle, rows: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """``name -> (position (n, 3), quaternion (n, 4) as x, y, z, w)`` in ``world`` for the
    block ``rows``: ``truth``, and ``reference`` and ``estimate`` where recorded. A crane's
    truth and reference are at the suspension height."""
    n = len(rows)
    ident = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
    z0 = v.height if v.kind == "crane" else 0.0
    out = {}
    truth = take(rows, v.position, z0)
    if v.quaternion is not None:
        q = take(rows, v.quaternion)
        out["truth"] = (truth, q[:, [1, 2, 3, 0]])
    else:
        out["truth"] = (truth, ident)
    if v.reference is not None:
        ref = take(rows, v.reference, z0)
        if v.heading > 0:
            half = 0.5 * rows[:, v.heading]
            q = np.column_stack([np.zeros(n), np.zeros(n), np.sin(half), np.cos(half)])
        else:
            q = ident
        out["reference"] = (ref, q)
    if v.estimate is not None:
        est = take(rows, v.estimate)
        q = take(rows, v.estimate_quaternion)[:, [1, 2, 3, 0]] if v.estimate_quaternion else ident
        out["estimate"] = (est, q)
    return out


def scene_rows(times: np.ndarray, last: float, period: float) -> tuple[np.ndarray, float]:
    """The rows of a block picked every ``period`` s of simulation time after ``last`` (the
    time of the previous pick; the first row when ``last`` is -inf), and the time of the
    last one picked (:data:`SCENE_PERIOD`, :data:`POSE_PERIOD`): a row is picked when its
    time is at least ``last + period - 1e-12``. Times in order (a run's) are searched by
    bisection, one step per pick; others row by row, the same rule."""
    tl = np.asarray(times, dtype=np.float64).tolist()
    picks: list[int] = []
    if tl and period > 1e-12 and all(map(math.isfinite, tl)) and tl == sorted(tl):
        k = 0
        if not math.isfinite(last):
            picks.append(0)
            last, k = tl[0], 1
        n = len(tl)
        while True:
            k = bisect.bisect_left(tl, last + period - 1e-12, k)  # first time >= the bound
            if k >= n:
                break
            picks.append(k)
            last = tl[k]
            k += 1
        return np.asarray(picks, dtype=np.int64), last
    for k, t in enumerate(tl):
        if not math.isfinite(last) or t >= last + period - 1e-12:
            picks.append(k)
            last = t
    return np.asarray(picks, dtype=np.int64), last


def current_colour(current: float, scale: float) -> tuple[float, float, float, float]:
    """Blue (no current) to red (``scale`` A or more), as r, g, b, a in 0..1."""
    if not (math.isfinite(current) and scale > 0):
        return (0.5, 0.5, 0.5, 1.0)
    f = min(1.0, abs(current) / scale)
    return (f, 0.2, 1.0 - f, 1.0)


@dataclass(frozen=True)
class Shapes:
    """Primitives of one scene entity, in its frame: line lists (pairs of points), boxes,
    cylinders (axis z) and spheres as (centre, size, colour)."""

    lines: list[tuple[list[tuple[float, float, float]], tuple[float, ...], float]]
    boxes: list[tuple[tuple[float, float, float], tuple[float, float, float], tuple]]
    cylinders: list[tuple[tuple[float, float, float], tuple[float, float, float], tuple]]
    spheres: list[tuple[tuple[float, float, float], tuple[float, float, float], tuple]]


GREY = (0.6, 0.6, 0.6, 1.0)
DARK = (0.2, 0.2, 0.25, 1.0)


def vehicle_shapes(v: Vehicle, row: np.ndarray, scale: float) -> Shapes:
    """The multirotor in its body frame: arms from the centre to each rotor, a central box,
    one disc per rotor (the propeller's diameter) coloured by its motor's current."""
    rotors = v.rotors if v.rotors is not None else np.zeros((0, 2))
    arms = []
    for x, y in rotors.tolist():
        arms += [(0.0, 0.0, 0.0), (x, y, 0.0)]
    d = v.rotor_diameter
    cyl = []
    for k, (x, y) in enumerate(rotors.tolist()):
        colour = current_colour(float(row[v.currents[k]]), scale) if v.currents else GREY
        cyl.append(((x, y, 0.03), (d, d, 0.01), colour))
    return Shapes(lines=[(arms, DARK, 0.02)] if arms else [],
                  boxes=[((0.0, 0.0, 0.0), (0.12, 0.12, 0.05), DARK)], cylinders=cyl,
                  spheres=[])  # fmt: skip


def crane_shapes(v: Vehicle, row: np.ndarray) -> Shapes:
    """The crane in the world frame: two rails along x, the bridge along y at the rail
    position, the trolley on it, the cable down to the payload, the payload."""
    x0, x1, y0, y1 = v.extent
    h = v.height
    x = float(row[v.position[0]]) if v.position[0] > 0 else 0.0
    y = float(row[v.position[1]]) if v.position[1] > 0 else 0.0
    lines = [([(x0, y0, h), (x1, y0, h), (x0, y1, h), (x1, y1, h)], GREY, 0.02),
             ([(x, y0, h), (x, y1, h)], DARK, 0.03)]  # fmt: skip
    spheres = []
    if v.payload is not None and min(v.payload) > 0:
        px, py, pz = (float(row[i]) for i in v.payload)
        lines.append(([(x, y, h), (px, py, h + pz)], DARK, 0.005))
        spheres.append(((px, py, h + pz), (0.05, 0.05, 0.05), (0.9, 0.5, 0.1, 1.0)))
    boxes = [((x, y, h), (0.08, 0.08, 0.04), (0.1, 0.4, 0.8, 1.0))]
    return Shapes(lines=lines, boxes=boxes, cylinders=[], spheres=spheres)


def current_scale(v: Vehicle, first: np.ndarray) -> float:
    """The current shown full red: twice the largest motor current of the first row (the
    hover current, for a run that starts in hover), at least 1 A."""
    if not v.currents:
        return 1.0
    vals = [abs(float(first[i])) for i in v.currents]
    finite = [c for c in vals if math.isfinite(c)]
    return max(1.0, 2.0 * max(finite)) if finite else 1.0


def infer_meta(columns: list[str]) -> dict:
    """run.json's roles and component kinds guessed from the signal names alone (the live
    bus carries no run.json): a component with ``x, y, z, qw, qx, qy, qz`` is the multirotor
    (``flown``), one with ``x, y, z, psi`` the reference (the first, ``trajectory`` when
    there), ``motor_<k>.current`` the rotor currents in k's order (4: quad X, 6: hexa X), a
    component with ``x_rail, y_cart`` a crane, one with ``gps_lat, gps_lon, gps_alt`` the
    sensors."""
    by: dict[str, set[str]] = {}
    for name in columns:
        comp, var = split_column(name)
        by.setdefault(comp, set()).add(var)
    roles: dict[str, list[str]] = {}
    comps: dict[str, dict] = {}
    refs = [c for c, v in by.items() if {"x", "y", "z", "psi"} <= v]
    refs.sort(key=lambda c: c != "trajectory")
    body = next((c for c, v in by.items() if {"x", "y", "z", "qw", "qx", "qy", "qz"} <= v), None)
    crane = next((c for c, v in by.items() if {"x_rail", "y_cart"} <= v), None)
    motors = sorted((c for c, v in by.items() if c.startswith("motor_") and "current" in v),
                    key=lambda c: (len(c), c))  # fmt: skip
    if refs:
        roles["reference"] = [f"{refs[0]}.{a}" for a in ("x", "y", "z")]
    if crane is not None:
        comps[crane] = {"kind": "crane", "parameters": {}}
        roles["flown"] = [f"{crane}.x_rail", f"{crane}.y_cart"]
        if "reference" in roles:
            roles["reference"] = roles["reference"][:2]
    elif body is not None:
        layout = {6: "hexa_x"}.get(len(motors), "quad_x")
        comps[body] = {"kind": "multirotor_body", "parameters": {"layout": layout}}
        roles["flown"] = [f"{body}.{a}" for a in ("x", "y", "z")]
        if motors:
            roles["current"] = [f"{m}.current" for m in motors]
    for c, v in by.items():
        if {"gps_lat", "gps_lon", "gps_alt"} <= v:
            comps[c] = {"kind": "sensors", "parameters": {}}
            break
    return {"summary_roles": roles, "components": comps}
