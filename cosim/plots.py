"""The PNG plots of a run, by the scenario's ``[summary]`` roles: reference vs flown path
(``trajectory.png``), tracking error, rotor speeds, currents, swing, attitude.

``figures(record)`` says which figures a run has and which columns each needs (plain data);
``draw(figure, t, columns, out_dir)`` draws one with matplotlib's object API (no pyplot, Agg);
``plot_all(record, out_dir)`` draws them all in this process (``cosim.results.write_run``
without a plotter).

``cosim run`` and ``cosim report`` draw them in a worker process (``PlotWorkers``), started
first, so that its interpreter and matplotlib are loaded while the run steps (the report: while
it reads the results); at the end it is handed the figures and only the columns they need, and
draws them in parallel shares (forked children of the loaded worker: no second start-up). The
worker reads its one job from its standard input and exits at end of file, so a run that ends
any other way (a failure, a signal, a kill) leaves no worker behind; figures the worker could
not draw are drawn in the calling process.

Each line is drawn from an envelope of its samples: per bucket of at most ``ceil(n / BUCKETS)``
consecutive samples, the smallest and the largest in time order (``envelope``), so every extreme
is kept; with ``BUCKETS`` = 2000, more than the PNG's width in pixels, the picture shows what
the full series shows. The 3-D path is drawn through every ``ceil(n / PATH_POINTS)``-th sample.
"""

from __future__ import annotations

import math
import os
import pickle
import subprocess
import sys
import threading
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

#: the buckets of a line's envelope (two samples each)
BUCKETS = 2000
#: at most this many points of the 3-D path
PATH_POINTS = 4000
DPI = 110
#: zlib level of the PNG files (``write_png``): 3 deflated the quad's trajectory.png in 12 ms,
#: 6 in 28 ms and 9 % smaller, 1 in 12 ms and 7 % larger
PNG_COMPRESSION = 3
#: s a run waits for its plot workers before drawing their figures itself
WORKER_TIMEOUT = 120.0


@dataclass(frozen=True)
class FigureSpec:
    """One PNG: its file name, what it shows (``kind``) and the columns it needs."""

    file: str
    kind: str  # "paths" (reference vs flown), "error" (|flown - reference|), "signals"
    columns: tuple[str, ...]
    ylabel: str = ""
    degrees: bool = False  # the columns are radians, drawn in degrees
    title: str = ""
    pairs: tuple[tuple[str, str], ...] = field(default_factory=tuple)  # (reference, flown)
    #: (time s, label) of the scenario events that fired: a vertical marker on time axes
    events: tuple[tuple[float, str], ...] = field(default_factory=tuple)

    @property
    def cost(self) -> float:
        """A drawing cost, to share figures between workers, in units of a one-axis figure:
        measured on the quad's five figures (CPU time per figure, in one process, fonts
        loaded): the 3-D view with its three panels 2.2, the rotor speeds and currents (four
        lines) 1.2, the attitude 1.0, the tracking error 1.0. Measured again after the PNG
        writer and the single layout (the least of 9 fresh processes): 2.4, 1.2, 1.2, 0.9
        (0.06 s), 1.0; the quad's shares the same, 0.23 and 0.23 s of CPU."""
        if self.kind == "paths":
            return 1.0 + 0.4 * len(self.pairs)
        if self.kind == "error":  # one line, whatever the pairs
            return 1.0
        return 1.0 + 0.05 * len(self.columns)


#: role -> (file name, y label) of the one-axis figures
SIGNAL_FIGURES = (
    ("rotor_speed", "rotor_speeds.png", "rotor speed [rad/s]"),
    ("current", "currents.png", "current [A]"),
    ("swing", "swing.png", "swing [deg]"),
    ("tilt", "attitude.png", "angle [deg]"),
)


def figures(rd) -> list[FigureSpec]:
    """The figures of a run (a ``RunRecord``): by its summary roles, for the columns it has;
    none for a run of fewer than two rows."""
    if len(rd.rows) < 2:
        return []
    roles = rd.meta.get("summary_roles", {})
    have = set(rd.columns)

    def names(role):
        return tuple(n for n in roles.get(role, []) if n in have)

    out = []
    ref, flown = names("reference"), names("flown")
    scenario = rd.meta.get("scenario", "")
    if ref and len(ref) == len(flown):
        pairs = tuple(zip(ref, flown, strict=True))
        cols = (*ref, *flown)
        out.append(FigureSpec("trajectory.png", "paths", cols, pairs=pairs,
                              title=f"{scenario}: reference vs flown"))  # fmt: skip
        out.append(FigureSpec("tracking_error.png", "error", cols, pairs=pairs,
                              ylabel="|flown - reference| [mm]",
                              title="tracking error"))  # fmt: skip
    for role, fname, ylabel in SIGNAL_FIGURES:
        sigs = names(role)
        if sigs:
            out.append(FigureSpec(fname, "signals", sigs, ylabel=ylabel,
                                  degrees=role in ("swing", "tilt")))  # fmt: skip
    marks = tuple((float(e["time"]), str(e["event"])) for e in getattr(rd, "events", ()) or ())
    if marks:
        from dataclasses import replace

        out = [replace(f, events=marks) for f in out]
    return out


def _marks(ax, spec: FigureSpec) -> None:
    """The events that fired: a dotted vertical line each, labelled at the top."""
    for t, label in spec.events:
        ax.axvline(t, color="0.4", ls=":", lw=1)
        ax.annotate(label, (t, 1.0), xycoords=("data", "axes fraction"), fontsize=6,
                    rotation=90, va="top", ha="right", color="0.3")  # fmt: skip


def envelope(t: np.ndarray, y: np.ndarray, buckets: int = BUCKETS):
    """``(t, y)`` reduced to the smallest and the largest sample of each of ``buckets`` runs of
    consecutive samples, in time order (the first and the last sample always kept); the series
    itself when it has at most ``2 * buckets`` samples. NaN samples are kept as gaps."""
    n = len(y)
    if n <= 2 * buckets:
        return t, y
    size = math.ceil(n / buckets)
    m = n // size * size
    block = y[:m].reshape(-1, size)
    nan = np.isnan(block)
    lo = np.argmin(np.where(nan, np.inf, block), axis=1)  # an all-NaN bucket: its first sample
    hi = np.argmax(np.where(nan, -np.inf, block), axis=1)
    base = np.arange(len(block)) * size
    keep = [lo + base, hi + base, np.arange(m, n), np.array([0, n - 1])]
    gaps = np.flatnonzero(nan.any(axis=1))
    if len(gaps):  # a NaN inside a bucket stays a gap in the line
        keep.append(base[gaps] + np.argmax(nan[gaps], axis=1))
    idx = np.unique(np.concatenate(keep))
    return t[idx], y[idx]


def _stride(n: int, points: int = PATH_POINTS) -> np.ndarray:
    step = max(1, math.ceil(n / points))
    idx = np.arange(0, n, step)
    return idx if idx[-1] == n - 1 else np.append(idx, n - 1)


# --------------------------------------------------------------------------- drawing
def draw(spec: FigureSpec, t: np.ndarray, cols: dict[str, np.ndarray], out_dir: Path) -> Path:
    """Draw one figure into ``out_dir / spec.file``; ``WriteFailure`` naming the file when it
    cannot be written."""
    import matplotlib

    from cosim.runfolder import WriteFailure

    fig = render(spec, t, cols)
    path = Path(out_dir) / spec.file
    pixels = _pixels(fig)
    try:
        write_png(path, pixels, DPI, {"Software": f"Matplotlib version{matplotlib.__version__}, "
                                                  "https://matplotlib.org/"})  # fmt: skip
    except OSError as exc:
        raise WriteFailure(path, exc) from None
    return path


def _pixels(fig) -> np.ndarray:
    """The figure drawn on its Agg canvas: its pixels, height x width x 3 (RGB) when it is
    opaque (every figure of the default style: its face is white), else x 4 (RGBA, straight
    alpha, as ``savefig`` wrote them). A view of the canvas's buffer."""
    fig.canvas.draw()
    rgba = np.asarray(fig.canvas.buffer_rgba())
    return rgba[..., :3] if rgba[..., 3].min() == 255 else rgba


def write_png(path: Path, pixels: np.ndarray, dpi: float, text: dict[str, str]) -> None:
    """``pixels`` (height x width x 3 or 4, uint8: RGB or RGBA) as a PNG file (the PNG
    specification, ISO/IEC 15948): every row unfiltered (filter type 0), deflated at zlib
    level ``PNG_COMPRESSION`` in one IDAT chunk, the resolution (pHYs, pixels per metre from
    ``dpi``) and ``text`` (tEXt, Latin-1) with it.

    Why not PIL, which ``savefig`` uses: PIL filters every row with each of the five PNG
    filters to keep the one that sums smallest, then deflates; on plots, large areas of one
    colour and thin lines, the unfiltered rows deflate as small or smaller (the quad's
    trajectory.png 148 KB against 154 KB, its one-axis figures 2-4 % larger) in half the time
    or less (12 ms against 24-52 ms for trajectory.png, 4 ms against 9-14 ms for
    currents.png)."""
    import struct
    import zlib

    height, width, channels = pixels.shape
    rows = np.empty((height, width * channels + 1), np.uint8)
    rows[:, 0] = 0  # each row's filter type: None
    each = rows[:, 1:].reshape(height, width, channels)
    for k in range(channels):  # a channel at a time: long strided runs (a pixel at a time,
        each[..., k] = pixels[..., k]  # of RGB out of the RGBA buffer, was 4x slower)

    def chunk(kind: bytes, data: bytes) -> bytes:
        crc = zlib.crc32(data, zlib.crc32(kind))
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", crc)

    per_metre = round(dpi / 0.0254)
    colour_type = {3: 2, 4: 6}[channels]  # truecolour, truecolour with alpha
    parts = [
        b"\x89PNG\r\n\x1a\n",
        chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, colour_type, 0, 0, 0)),
        chunk(b"pHYs", struct.pack(">IIB", per_metre, per_metre, 1)),  # unit: the metre
        *(chunk(b"tEXt", key.encode("latin-1") + b"\0" + value.encode("latin-1"))
          for key, value in text.items()),
        chunk(b"IDAT", zlib.compress(rows, PNG_COMPRESSION)),
        chunk(b"IEND", b""),
    ]  # fmt: skip
    with open(path, "wb") as f:
        f.write(b"".join(parts))


def render(spec: FigureSpec, t: np.ndarray, cols: dict[str, np.ndarray]):
    """The figure of ``spec`` on an Agg canvas, laid out (what :func:`draw` saves).

    The figure is made at the PNG's resolution (``DPI``), so that the layout is measured at
    the resolution it is drawn at and the draw finds its texts' sizes measured already; the
    tight layout is computed once (``TightLayoutEngine.execute``) and leaves no layout engine
    on the figure: ``Figure.tight_layout`` left a placeholder one, for which ``savefig`` made a
    whole draw of the figure without rendering before the real one."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.layout_engine import TightLayoutEngine

    fig = _figure(spec, t, cols)
    if not isinstance(fig.canvas, FigureCanvasAgg):  # (the 3-D view has it already)
        FigureCanvasAgg(fig)
    if not getattr(fig, "fixed_layout", False):
        TightLayoutEngine().execute(fig)
    return fig


def _figure(spec: FigureSpec, t: np.ndarray, cols: dict[str, np.ndarray]):
    """The matplotlib ``Figure`` of ``spec`` (not yet drawn)."""
    from matplotlib.figure import Figure

    if spec.kind == "paths":
        fig = _paths(Figure, spec, t, cols)
    else:
        size = (9, 3.5) if spec.kind == "error" else (9, 4)
        fig = Figure(figsize=size, dpi=DPI)
        ax = fig.add_subplot()
        if spec.kind == "error":
            err = np.sqrt(sum((cols[f] - cols[r]) ** 2 for r, f in spec.pairs))
            ax.plot(*envelope(t, err * 1e3), lw=1)
            ax.set_title(spec.title)
        else:
            for s in spec.columns:
                y = np.degrees(cols[s]) if spec.degrees else cols[s]
                ax.plot(*envelope(t, y), lw=1, label=s)
            ax.legend(fontsize=7)
        ax.set_xlabel("time [s]")
        ax.set_ylabel(spec.ylabel)
        ax.grid(alpha=0.3)
        _marks(ax, spec)
    return fig


#: the unit of the ``reference`` and ``flown`` roles: positions (cosim/results.py's
#: tracking-error metrics are in metres)
POSITION_UNIT = "m"


def position_label(column: str) -> str:
    """The axis label of a position column: its variable and unit (``trajectory.x`` ->
    ``x [m]``)."""
    return f"{column.split('.', 1)[-1]} [{POSITION_UNIT}]"


def _pad3d(axis, pad: float) -> float:
    """The label pad (points) of a 3-D axis: ``pad`` clears tick labels up to 20 points wide
    (the quad's: 0 .. 60 m), 2 points more and 0.4 of the excess for wider ones (mplot3d puts
    the label at a fixed distance from the axis, whatever its tick labels' width: "-11.8" sat
    on "y [m]"); tests/test_plots.py checks labels up to 7 characters."""
    renderer = axis.figure.canvas.get_renderer()
    lo, hi = sorted(axis.get_view_interval())
    locs = [x for x in axis.get_major_locator()() if lo <= x <= hi]
    prop = axis.get_major_ticks()[0].label1.get_fontproperties()
    width = max((renderer.get_text_width_height_descent(text, prop, False)[0]
                 for text in axis.get_major_formatter().format_ticks(locs)), default=0.0)
    width *= 72.0 / axis.figure.dpi  # pixels -> points
    return pad if width <= 20.0 else pad + 2.0 + 0.4 * (width - 20.0)


def _paths(Figure, spec: FigureSpec, t, cols):
    """Reference vs flown: with three axes a 3-D view (left) beside one panel per axis
    (right, sharing the time axis); else the panels alone. Every axis labelled with its
    quantity and unit; the layout is fixed (no tight_layout: it cannot place a 3-D axes), with
    room between the 3-D view's labels and the panels (checked by tests/test_plots.py)."""
    ref = [r for r, _ in spec.pairs]
    flown = [f for _, f in spec.pairs]
    n = len(ref)
    if n >= 3:
        import mpl_toolkits.mplot3d  # noqa: F401 - registers the 3-D projection
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        fig = Figure(figsize=(13, 7), dpi=DPI)
        grid = fig.add_gridspec(n, 2, width_ratios=(1.2, 1.0), left=0.01, right=0.98,
                                bottom=0.08, top=0.91, wspace=0.22, hspace=0.12)  # fmt: skip
        ax3 = fig.add_subplot(grid[:, 0], projection="3d")
        idx = _stride(len(t))
        ax3.plot(*(cols[r][idx] for r in ref[:3]), "k--", lw=1, label="reference")
        ax3.plot(*(cols[f][idx] for f in flown[:3]), "C0", lw=1.2, label="flown")
        ax3.set_box_aspect(None, zoom=0.82)  # the z label inside the 3-D view's own area
        FigureCanvasAgg(fig)  # (render's canvas: the tick labels measured at the PNG's dpi)
        ax3.set_xlabel(position_label(ref[0]), labelpad=_pad3d(ax3.xaxis, 14))
        ax3.set_ylabel(position_label(ref[1]), labelpad=_pad3d(ax3.yaxis, 14))
        ax3.set_zlabel(position_label(ref[2]), labelpad=_pad3d(ax3.zaxis, 8))
        ax3.legend(loc="upper left")
        axes = [fig.add_subplot(grid[0, 1])]
        axes += [fig.add_subplot(grid[i, 1], sharex=axes[0]) for i in range(1, n)]
        fig.fixed_layout = True
    else:
        fig = Figure(figsize=(9, 2.5 * n + 1), dpi=DPI)
        axes = [fig.add_subplot(n, 1, 1)]
        axes += [fig.add_subplot(n, 1, i + 1, sharex=axes[0]) for i in range(1, n)]
    for ax, r, f in zip(axes, ref, flown, strict=True):
        ax.plot(*envelope(t, cols[r]), "k--", lw=1, label=r)
        ax.plot(*envelope(t, cols[f]), "C0", lw=1, label=f)
        ax.set_ylabel(position_label(r))
        ax.legend(fontsize=7, loc="best")
        ax.grid(alpha=0.3)
        _marks(ax, spec)
    for ax in axes[:-1]:
        ax.tick_params(labelbottom=False)  # one time axis, at the bottom
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(spec.title)
    return fig


def _columns(rd, spec: FigureSpec, made: dict | None = None) -> dict[str, np.ndarray]:
    """The columns ``spec`` draws, each a contiguous copy; with ``made``, one copy a column
    for all the figures (pickled once: the trajectory's and the tracking error's columns)."""
    made = {} if made is None else made
    for c in spec.columns:
        if c not in made:
            made[c] = np.ascontiguousarray(rd.column(c))
    return {c: made[c] for c in spec.columns}


def plot_all(rd, out_dir: Path) -> list[Path]:
    """Every figure of ``rd`` (a ``RunRecord``) drawn in this process."""
    t = rd.rows[:, 0]
    return [draw(spec, t, _columns(rd, spec), Path(out_dir)) for spec in figures(rd)]


# --------------------------------------------------------------------------- the workers
def _warm_up() -> None:
    """Load what drawing needs (matplotlib's figure, the Agg canvas, the 3-D axes, the default
    font's file) before the job comes; the forked children of the worker inherit it. (Drawing
    a tiny figure of each kind as well was measured: it cost more CPU time than it saved on the
    figures after it; so did rendering the glyphs of labels and numbers at the three sizes the
    figures use, 46 million instructions for none saved on the quad's figures, callgrind.)"""
    import matplotlib.backends.backend_agg  # noqa: F401
    import matplotlib.figure  # noqa: F401
    import mpl_toolkits.mplot3d  # noqa: F401
    from matplotlib.font_manager import FontProperties, findfont, get_font

    get_font(findfont(FontProperties()))


def shares(specs: list[FigureSpec], n: int) -> list[list[FigureSpec]]:
    """``specs`` in ``n`` shares of about equal drawing cost (the costliest first, each to the
    least loaded share); empty shares dropped."""
    out: list[list[FigureSpec]] = [[] for _ in range(max(1, n))]
    loads = [0.0] * len(out)
    for spec in sorted(specs, key=lambda s: -s.cost):
        i = loads.index(min(loads))
        out[i].append(spec)
        loads[i] += spec.cost
    return [share for share in out if share]


def _draw_share(out_dir: Path, t, items) -> list[tuple]:
    """``[("ok", path) | ("write", path, errno, strerror) | ("error", text)]`` per figure."""
    from cosim.runfolder import WriteFailure

    answers = []
    for spec, cols in items:
        try:
            answers.append(("ok", str(draw(spec, t, cols, out_dir))))
        except WriteFailure as exc:
            answers.append(("write", exc.filename, exc.errno, exc.strerror))
        except Exception as exc:  # noqa: BLE001 - the run draws it itself then
            answers.append(("error", f"{type(exc).__name__}: {exc}"))
    return answers


#: ``PlotWorkers``' default: a worker of its own
_NEW = object()


def serve() -> int:
    """The plot worker: warm up, read one pickled job ``(out_dir, t, [[(spec, columns), ...],
    ...])`` (one list per share) from stdin; draw the first share here and each other one in a
    child forked now (it inherits the loaded and warmed matplotlib: no second start-up); answer
    the list of ``_draw_share`` answers of all, pickled, on stdout. At end of file without a
    job, exit."""
    import gc
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the run's process decides; EOF ends us
    # no garbage collection in this short-lived process (it ends with os._exit after one
    # job): a collection walked every object of matplotlib (2 % of the drawing's CPU time),
    # and in a forked child it wrote to the pages it shares with its parent (copied then)
    gc.disable()
    _warm_up()
    try:
        out_dir, t, parts = pickle.load(sys.stdin.buffer)
    except EOFError:
        return 0
    out_dir = Path(out_dir)
    children = []
    for items in parts[1:] if hasattr(os, "fork") else []:
        r, w = os.pipe()
        pid = os.fork()
        if pid == 0:  # the child: draw this share, hand the answers over, end
            os.close(r)
            try:
                with os.fdopen(w, "wb") as f:
                    pickle.dump(_draw_share(out_dir, t, items), f)
            finally:
                os._exit(0)
        os.close(w)
        children.append((pid, r, items))
    answers = _draw_share(out_dir, t, parts[0])
    if not children:  # no fork here: the other shares one after the other
        for items in parts[1:]:
            answers += _draw_share(out_dir, t, items)
    for _pid, r, _items in children:
        with os.fdopen(r, "rb") as f:
            try:
                answers += pickle.load(f)
            except Exception:  # noqa: BLE001 - a child that died: the run draws its share
                pass
    pickle.dump(answers, sys.stdout.buffer)
    sys.stdout.flush()
    for pid, _r, _items in children:  # after the answer: the run does not wait for their exit
        os.waitpid(pid, 0)
    return 0  # (the worker's code ends the process with it: PlotWorkers)


class PlotWorkers:
    """The plot worker, started now to draw a run's figures at its end (see the module
    docstring): one process that loads matplotlib and warms it up while the run goes, then
    draws its ``n`` shares of the figures in parallel (``n`` - 1 forked children; default: up
    to two, one per core). ``plot(record, out_dir)`` hands the job over and waits; ``close()``
    ends a worker that got none (end of file). ``PlotWorkers.started()``: the one
    ``cosim._plotworker.prestart`` started (``cosim run`` first thing), else a new one."""

    @classmethod
    def started(cls) -> PlotWorkers:
        from cosim._plotworker import take

        return cls(proc=take())

    def __init__(self, n: int | None = None, proc=_NEW):
        from cosim._plotworker import spawn

        self.n = max(1, n if n is not None else min(2, os.cpu_count() or 1))
        # None: no process to spare, the figures are drawn in this process
        self.proc: subprocess.Popen | None = spawn() if proc is _NEW else proc

    def plot(self, rd, out_dir: Path) -> list[Path]:
        """Draw every figure of ``rd`` into ``out_dir`` (in the worker; any it could not draw
        drawn here); ``WriteFailure`` naming the file that could not be written."""
        from cosim.runfolder import WriteFailure

        specs = figures(rd)
        t = np.ascontiguousarray(rd.rows[:, 0])
        box: list = []
        if self.proc is not None and specs:
            made: dict = {}
            job = (str(out_dir), t, [[(s, _columns(rd, s, made)) for s in share]
                                     for share in shares(specs, self.n)])  # fmt: skip
            th = threading.Thread(target=self._exchange, args=(self.proc, job, box), daemon=True)
            th.start()
            th.join(WORKER_TIMEOUT)
            if th.is_alive():  # a worker that hangs: the figures are drawn here
                self.proc.kill()
        self.close()
        done: dict[str, Path] = {}
        for answer in box[0] if box else []:
            if answer[0] == "ok":
                done[Path(answer[1]).name] = Path(answer[1])
            elif answer[0] == "write":
                raise WriteFailure(answer[1], OSError(answer[2], answer[3]))
        paths = []
        for spec in specs:
            path = done.get(spec.file)
            paths.append(path if path is not None else draw(spec, t, _columns(rd, spec),
                                                              Path(out_dir)))  # fmt: skip
        return paths

    @staticmethod
    def _exchange(proc: subprocess.Popen, job, box: list) -> None:
        """Send ``job`` to the worker and put its answer into ``box`` (nothing if it died).
        A worker that answered ends by itself at once (``os._exit``): its exit, the freeing of
        its memory, 10-20 ms, is not waited for here (``__exit__`` does; a run's process that
        ends first leaves it to the system); one that did not answer is waited for, then
        killed."""
        try:
            pickle.dump(job, proc.stdin, protocol=pickle.HIGHEST_PROTOCOL)
            proc.stdin.close()
            box.append(pickle.load(proc.stdout))
        except Exception:  # noqa: BLE001 - a dead worker answers nothing: drawn here
            pass
        if not box:
            try:
                proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                proc.kill()

    def close(self) -> None:
        """End of file on the worker's standard input: a worker without a job exits."""
        proc = self.proc
        if proc is not None and proc.stdin is not None and not proc.stdin.closed:
            try:
                proc.stdin.close()
            except OSError:
                pass

    def __enter__(self) -> PlotWorkers:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
        if self.proc is not None:
            try:
                self.proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
